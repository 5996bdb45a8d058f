"""``lsdp export``: check a model file against a robot's limits and for collisions, optionally write it
(the JSON model file, or a C++17 header for the controller)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from app.cli.common import UserError, positive_int, robot_named, warn


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``export`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "export",
        help="check a model file against a robot's limits and for collisions (and write it for the controller)",
        description="Load a model file, evaluate the primitive (positions, velocities, "
                    "accelerations, analytically) over its time domain and check it against the "
                    "robot's joint position, velocity and acceleration limits (a limit the robot lacks is "
                    "named as not checked), and its arm and end effector (the URDF's collision geometry) "
                    "against the mount, the floor / workspace box, the table of the WAM's lab mount or a "
                    "robot's scene file, and itself (every pair left out is listed with its reason), "
                    "sampled so finely that nothing passes between two samples. A check that cannot run "
                    "(no <collision> geometry) fails unless --no-collision. Prints PASS or the violations and the first contact "
                    "(time, bodies, penetration) with the minimum clearance; exits 1 on a violation "
                    "or a collision unless --force. With -o, writes the validated model there as JSON "
                    "or as a C++17 header (--format cpp).",
        epilog="Examples: lsdp export serve14.json --robot wam7 -o serve14.export.json; "
               "lsdp export serve14.json --format cpp -o serve14.hpp --namespace serve14",
    )
    p.add_argument("model", metavar="MODEL", help="model file (JSON) written by lsdp train or the dashboard")
    add_robot_options(p, "check against")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="write the checked model here: the JSON model file, or with --format cpp a C++17 header")
    p.add_argument("--format", choices=("json", "cpp"), default=None,
                   help="what -o writes: json (the model file, default) or cpp (a self-contained C++17 "
                        "header for the controller; default when OUT ends in .hpp/.h)")
    p.add_argument("--namespace", metavar="NAME",
                   help="with --format cpp: the C++ namespace (default: from the output file's stem)")
    p.add_argument("--force", action="store_true",
                   help="export even when limits are violated or the arm collides (exit 0)")
    p.add_argument("--samples", type=positive_int, default=None, metavar="N",
                   help="time samples of the limit check (default: 1 kHz over the primitive's duration, "
                        "as the dashboard's Safety tab checks; the collision check sets its own grid from "
                        "the arm's top speed)")
    add_scene_option(p)
    p.add_argument("--no-collision", action="store_true", help="check the joint limits only")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp export``: check a model file against a robot's limits, optionally write it."""
    from app.core.model.primitive import Primitive
    from app.export.check import check_export

    from app.core.model.primitive import MAX_MODEL_BYTES
    from app.io import read_regular_text

    path = Path(args.model)
    text = read_regular_text(path, what="a JSON model file", max_bytes=MAX_MODEL_BYTES)  # never blocks on a FIFO
    try:
        prim = Primitive.from_json(text)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None
    robot = robot_from_args(args, "export")
    robot.check_joint_count(prim.n_joints, str(path))
    _, limits, by_name = robot.limits_for(prim.joint_names, str(path))
    if not by_name:
        warn(f"{path}: joint names {list(prim.joint_names)} are not {robot.name}'s; assuming the robot's order")
    fmt = args.format or ("cpp" if args.output and Path(args.output).suffix.lower() in (".hpp", ".h", ".hh")
                          else "json")
    if fmt == "cpp" and not args.output:
        raise UserError("--format cpp needs -o OUT.hpp")
    scene = scene_from_file(args.scene, robot)
    result = check_export(prim, robot, scene, samples=args.samples, collisions=not args.no_collision)
    checked = ", ".join(result.limits[0].checked) if result.limits[0].checked else "no limits"
    col = "" if result.collision_skipped else "; collisions"
    print(f"{path}: {prim.method} primitive, {prim.n_joints} joints, {prim.t_start:g}-{prim.t_end:g} s; "
          f"robot {robot.name} ({robot.mount or 'URDF'}): checked {checked} "
          f"at {result.limits[0].n_samples} samples{col}")
    for line in result.lines():
        print(line)
    if result.collision_error:  # asked for and cannot run: never a silent pass, --force does not cover it
        raise UserError(f"{path}: the collision check cannot run for robot {robot.name}: "
                        f"{result.collision_error}; not exported (fix the URDF's <collision> geometry, or "
                        "pass --no-collision to export with the limits checked only)")
    if not result.ok and not args.force:
        n_lim = sum(len(r.violations) for r in result.limits)
        n_col = sum(len(r.contacts) for r in result.collisions)
        what = " and ".join(x for x in (f"{n_lim} limit violation(s)" if n_lim else "",
                                        f"{n_col} collision(s)" if n_col else "") if x)
        raise UserError(f"{path}: {what} for robot {robot.name}; not exported (--force to export anyway)")
    if args.output:
        out = Path(args.output)
        if not result.ok:
            prim.notes = [*prim.notes, f"exported with --force despite {result.summary()} on {robot.name}"]
        if args.no_collision:
            prim.notes = [*prim.notes, f"collisions not checked (--no-collision) on {robot.name}"]
        if result.missing_limits:
            prim.notes = [*prim.notes, f"not checked on {robot.name}, which has no "
                                       f"{', '.join(result.missing_limits)} limit"]
        if fmt == "cpp":
            from app.export.cpp import cpp_header, namespace_from

            try:
                text = cpp_header(prim, namespace=args.namespace or namespace_from(out), check=result,
                                  limits={k: list(v) for k, v in limits.items()}, source=str(path))
            except ValueError as err:
                raise UserError(str(err)) from None
        else:
            text = prim.to_json(indent=2) + "\n"
        from app.io import atomic_write

        atomic_write(out, text)  # temp file, fsync, rename: a failed write keeps the previous file
        print(f"wrote {out}")
    return 0


def add_robot_options(p: argparse.ArgumentParser, verb: str) -> None:
    """--robot / --mount / --urdf / --joint-map (shared with ``lsdp publish``)."""
    from app.cli.common import robot_help

    p.add_argument("--robot", default="wam7", metavar="NAME", help=robot_help(f"robot to {verb}"))
    p.add_argument("--mount", default=None,
                   help="the robot's mount, a key of its robot.json 'urdf' (the WAM: lab or upright; "
                        "default: the robot's default_mount)")
    p.add_argument("--urdf", metavar="PATH",
                   help=f"{verb} this URDF's arm instead of --robot (position and velocity limits and the "
                        "collision geometry from the URDF; no acceleration limit; for repeated use, "
                        "lsdp robot add)")
    p.add_argument("--joint-map", metavar="MAP",
                   help="with --urdf: the model's joint names -> URDF joints, 'J1=shoulder,J2=elbow', or the "
                        "URDF joints in the model's column order 'shoulder,elbow', or a JSON file with either")


def add_scene_option(p: argparse.ArgumentParser) -> None:
    """--scene FILE (shared with ``lsdp publish``)."""
    p.add_argument("--scene", metavar="FILE",
                   help="obstacles of the collision check as JSON: {\"table\": {...Table fields} | null, "
                        "\"obstacles\": [{\"name\", \"shape\": box|cylinder|sphere, \"size\", \"xyz\", \"rpy\"}], "
                        "\"workspace\": {\"lower\": [x,y,z], \"upper\": [x,y,z]} | null, \"allowed_pairs\", "
                        "\"margin\"}; keys left out keep the robot's default scene")


def robot_from_args(args: argparse.Namespace, command: str, *, load_meshes: bool = False) -> Any:
    """The robot of --robot/--mount or --urdf/--joint-map (UserError on a bad combination)."""
    if args.urdf:
        from app.robots import load_robot, parse_joint_map

        return load_robot(args.urdf, parse_joint_map(args.joint_map), load_meshes=load_meshes)
    if args.joint_map:
        raise UserError("--joint-map goes with --urdf")
    if args.robot is None or args.robot.lower() == "none":
        raise UserError(f"--robot none: {command} needs a robot to check against")
    if not load_meshes:
        return robot_named(args.robot, args.mount)
    from app.robots import get_robot

    return get_robot(args.robot, mount=args.mount, load_meshes=True)


def scene_from_file(path: str | None, robot: Any) -> Any:
    """The robot's default obstacles, overridden by the keys of a ``--scene`` JSON file."""
    from app.export.obstacles import CollisionScene, SceneError, default_scene

    scene = default_scene(robot)
    if path is None:
        return scene
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"--scene {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"--scene {path}: cannot read ({err})") from None
    except json.JSONDecodeError as err:
        raise UserError(f"--scene {path}: not valid JSON (line {err.lineno}: {err.msg})") from None
    try:
        return CollisionScene.from_dict(data, base=scene)
    except SceneError as err:
        raise UserError(f"--scene {path}: {err}") from None
