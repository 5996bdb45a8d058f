"""``lsdp robot add | list | show``: bring any arm's URDF into the registry, list and show the robots."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from app.cli.common import UserError, positive_int, warn


def _names(text: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected comma-separated joint names, got {text!r}")
    return items


def _numbers(text: str) -> list[float]:
    try:
        values = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite comma-separated numbers, got {text!r}")
    return values


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``robot`` sub-command (add / list / show) to ``sub``."""
    p = sub.add_parser(
        "robot",
        help="add a robot from its URDF (lsdp robot add), list the robots, show one",
        description="The robot registry: robots/ and every directory of LSDP_ROBOTS_DIR.",
    )
    rs = p.add_subparsers(dest="robot_command", metavar="ACTION", required=True)
    a = rs.add_parser(
        "add", help="copy a URDF and its meshes into the registry and write its robot.json",
        description="Copy URDF and every mesh it references (package://, file://, relative paths) into "
                    "DIR/NAME/, rewrite the mesh paths, and write robot.json: joints in order, position, "
                    "velocity and effort limits from the URDF, acceleration limits (missing unless "
                    "--acc-limits), home, trace frame, mount, and the allowed-collision matrix (adjacent "
                    "links, pairs in contact at the given home, pairs in contact in nearly every sampled "
                    "posture; each with its reason).",
        epilog="Example: lsdp robot add panda.urdf --name panda --joints panda_joint1,...,panda_joint7 "
               "--home 0,-0.785,0,-2.356,0,1.571,0.785",
    )
    a.add_argument("urdf", metavar="URDF", help="the robot's URDF file")
    a.add_argument("--name", required=True, help="the robot's name (its folder; --robot NAME later)")
    a.add_argument("--joints", type=_names, metavar="A,B,...",
                   help="URDF joints that are the data's columns, in column order (default: every actuated "
                        "joint, mimic joints left out; leave a gripper's finger out here)")
    a.add_argument("--home", type=_numbers, metavar="Q1,...",
                   help="rest posture, rad, one per joint (default: zeros clipped into the limits)")
    a.add_argument("--acc-limits", type=_numbers, metavar="A1,...",
                   help="|acceleration| limits, rad/s^2: one per joint, or one for all (default: missing, "
                        "named as not checked)")
    a.add_argument("--trace-frame", metavar="LINK",
                   help="link whose path the dashboard draws (default: the deepest link after the last joint)")
    a.add_argument("--end-effector", default="end effector", metavar="TEXT",
                   help="what texts call the tool (default 'end effector'; e.g. racket, gripper)")
    a.add_argument("--to", metavar="DIR", help="directory the robot's folder goes into (default robots/)")
    a.add_argument("--samples", type=positive_int, default=2000, metavar="N",
                   help="sampled postures for the allowed-collision matrix (default 2000)")
    a.add_argument("--force", action="store_true", help="replace an existing robot of that name")
    a.add_argument("--json", action="store_true", help="print the written robot.json")
    ls = rs.add_parser("list", help="the robots found (robots/ and LSDP_ROBOTS_DIR)")
    ls.add_argument("--json", action="store_true", help="print JSON")
    sh = rs.add_parser("show", help="one robot: joints, limits, home, mounts, collision matrix")
    sh.add_argument("name", metavar="NAME")
    sh.add_argument("--json", action="store_true", help="print its robot.json")
    return p


def run(args: argparse.Namespace) -> int:
    """Dispatch ``lsdp robot ACTION``."""
    return {"add": _add, "list": _list, "show": _show}[args.robot_command](args)


def _acm(robot: Any, samples: int, home_given: bool) -> tuple[list[dict[str, str]], list[str]]:
    from app.export.acm import collision_matrix

    matrix = collision_matrix(robot, samples=samples, home_given=home_given)
    notes = []
    checked = [(a, b) for a, b in matrix.home_contacts if matrix.reason(a, b) is None]
    if checked and not home_given:
        pairs = ", ".join(f"{a} - {b}" for a, b in checked)
        notes.append(f"in the guessed home (zeros clipped into the limits) {pairs} touch; they stay checked, "
                     "so a movement through that posture reports them: give the arm's rest posture with --home")
    return matrix.to_json(), notes


def _add(args: argparse.Namespace) -> int:
    from app.robots.add import AddOptions, add_robot

    acc = args.acc_limits
    opts = AddOptions(urdf=Path(args.urdf), name=args.name, joints=args.joints, home=args.home,
                      to=Path(args.to) if args.to else None,
                      acceleration_limits=acc[0] if acc is not None and len(acc) == 1 else acc,
                      trace_frame=args.trace_frame, end_effector=args.end_effector, samples=args.samples,
                      overwrite=args.force)
    result = add_robot(opts, collision_matrix=_acm)
    meta = result.meta
    if args.json:
        print(json.dumps(meta, indent=1))
    else:
        print(f"added robot {meta['name']} in {result.folder}: {len(meta['joint_names'])} joints "
              f"({', '.join(meta['joint_names'])}), {len(result.copied)} mesh file(s) copied")
        for line in _matrix_lines(meta):
            print(f"  {line}")
    for note in result.notes:
        warn(note)
    return 0


def _list(args: argparse.Namespace) -> int:
    from app.robots.meta import available_robots, read_robot_meta, robot_dirs

    rows = []
    for name in available_robots():
        try:
            path, meta = read_robot_meta(name)
            rows.append({"name": name, "joints": len(meta["joint_names"]), "mounts": list(meta["urdf"]),
                         "default_mount": meta.get("default_mount"), "folder": str(path.parent),
                         "description": meta.get("description", "")})
        except ValueError as err:
            rows.append({"name": name, "error": str(err)})
    if args.json:
        print(json.dumps({"dirs": [str(d) for d in robot_dirs()], "robots": rows}, indent=1))
        return 0
    print(f"robots in {', '.join(str(d) for d in robot_dirs())}:")
    if not rows:
        print("  none (add one with: lsdp robot add URDF --name NAME)")
    for r in rows:
        if "error" in r:
            print(f"  {r['name']}: BROKEN: {r['error']}")
        else:
            print(f"  {r['name']}: {r['joints']} joints, mounts {', '.join(r['mounts'])} "
                  f"(default {r['default_mount'] or r['mounts'][0]}), {r['folder']}")
    return 0


def _matrix_lines(meta: dict[str, Any]) -> list[str]:
    matrix = meta.get("collision_matrix")
    if matrix is None:
        return ["collision matrix: none (computed when checked; no <collision> geometry fails the check)"]
    groups: dict[str, list[str]] = {}
    for p in matrix:
        groups.setdefault(p["reason"], []).append(f"{p['a']} - {p['b']}")
    out = [f"self-collision pairs not checked: {len(matrix)} (every other pair is checked)"]
    out += [f"  {reason}: {', '.join(pairs)}" for reason, pairs in groups.items()]
    return out


def _show(args: argparse.Namespace) -> int:
    from app.robots.meta import default_mount, read_robot_meta

    try:
        path, meta = read_robot_meta(args.name)
    except ValueError as err:
        raise UserError(str(err)) from None
    if args.json:
        print(json.dumps(meta, indent=1))
        return 0
    names = meta["joint_names"]
    print(f"{meta.get('name', args.name)}: {meta.get('description', '')}")
    print(f"  folder {path.parent}; mounts {', '.join(meta['urdf'])} (default {default_mount(meta)})")
    print(f"  trace frame {meta['trace_frame']}; end effector: {meta.get('end_effector', 'end effector')}")

    def fmt(v: Any) -> str:
        return "-" if v is None else f"{float(v):g}"

    lower, upper = meta.get("lower", [None] * len(names)), meta.get("upper", [None] * len(names))
    print("  joint                      lower    upper    home   |vel|   |acc|")
    for i, n in enumerate(names):
        acc = meta["acceleration_limits"]
        acc_i = acc[i] if isinstance(acc, list) else acc
        vel = meta["velocity_limits"]
        vel_i = vel[i] if isinstance(vel, list) else vel
        print(f"  {n:<24} {fmt(lower[i]):>8} {fmt(upper[i]):>8} {fmt(meta['home'][i]):>7} {fmt(vel_i):>7} "
              f"{fmt(acc_i):>7}")
    if "acceleration_limits_source" in meta:
        print(f"  acceleration limits: {meta['acceleration_limits_source']}")
    for line in _matrix_lines(meta):
        print(f"  {line}")
    return 0
