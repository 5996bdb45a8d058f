"""``lsdp export``: check a model file against a robot's limits, optionally write it."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import UserError, positive_int, robot_named, warn


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``export`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "export",
        help="check a model file against a robot's limits (and write it for the controller)",
        description="Load a model file, evaluate the primitive (positions, velocities, "
                    "accelerations, analytically) over its time domain and check it against the "
                    "robot's joint position, velocity and acceleration limits. Prints PASS or the "
                    "violations; exits 1 on a violation unless --force. With -o, writes the "
                    "validated model there (not on a violation, unless --force).",
        epilog="Example: lsdp export serve14.json --robot wam7 -o serve14.export.json",
    )
    p.add_argument("model", metavar="MODEL", help="model file (JSON) written by lsdp train or the dashboard")
    p.add_argument("--robot", default="wam7", metavar="NAME", help="robot to check against (default wam7)")
    p.add_argument("--mount", default="lab", choices=("lab", "upright"), help="robot mount (default lab)")
    p.add_argument("--urdf", metavar="PATH",
                   help="check against this URDF's arm instead of --robot (position and velocity "
                        "limits from the URDF; no acceleration limit)")
    p.add_argument("--joint-map", metavar="MAP",
                   help="with --urdf: model joint names -> URDF joints, e.g. 'J1=shoulder,J2=elbow' "
                        "(or a list 'shoulder,elbow', or a JSON file)")
    p.add_argument("-o", "--output", metavar="OUT", help="write the checked model file here")
    p.add_argument("--force", action="store_true", help="export even when limits are violated (exit 0)")
    p.add_argument("--samples", type=positive_int, default=1001, metavar="N",
                   help="time samples of the check (default 1001)")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp export``: check a model file against a robot's limits, optionally write it."""
    from app.core.metrics import check_limits
    from app.core.primitive import MAX_MODEL_BYTES, Primitive
    from app.io import atomic_write, check_output, read_regular_text

    path = Path(args.model)
    out = check_output(args.output, what="the exported model") if args.output else None
    text = read_regular_text(path, what="a JSON model file", max_bytes=MAX_MODEL_BYTES)
    try:
        prim = Primitive.from_json(text)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None
    if args.urdf:
        from app.robots import load_robot, parse_joint_map

        robot = load_robot(args.urdf, parse_joint_map(args.joint_map), load_meshes=False)
    elif args.joint_map:
        raise UserError("--joint-map goes with --urdf")
    else:
        robot = robot_named(args.robot, args.mount)
    if robot is None:
        raise UserError("--robot none: export needs a robot to check against")
    robot.check_joint_count(prim.n_joints, str(path))
    names, limits, by_name = robot.limits_for(prim.joint_names, str(path))
    if not by_name:
        warn(f"{path}: joint names {list(prim.joint_names)} are not {robot.name}'s; assuming the robot's order")
    reports = [check_limits(prim, None, **limits, joint_names=names, demo=j, n_samples=args.samples)
               for j in range(max(1, prim.n_demos))]
    ok = all(r.ok for r in reports)
    checked = ", ".join(reports[0].checked) if reports[0].checked else "no limits"
    print(f"{path}: {prim.method} primitive, {prim.n_joints} joints, {prim.t_start:g}-{prim.t_end:g} s; "
          f"robot {robot.name} ({robot.mount or ('URDF' if args.urdf else args.mount)}): checked {checked} at {args.samples} samples")
    for j, r in enumerate(reports):
        tag = f"demo {j}: " if len(reports) > 1 else ""
        if r.ok:
            print(f"  {tag}PASS")
        else:
            for v in r.violations:
                print(f"  {tag}VIOLATION {v}")
    if not ok and not args.force:
        n_v = sum(len(r.violations) for r in reports)
        raise UserError(f"{path}: {n_v} limit violation(s) for robot {robot.name}; not exported "
                        "(--force to export anyway)")
    if out is not None:
        if not ok:
            prim.notes = [*prim.notes, f"exported with --force despite limit violations on {robot.name}"]
        atomic_write(out, prim.to_json(indent=2) + "\n")
        print(f"wrote {out}")
    return 0
