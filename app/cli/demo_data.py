"""``lsdp demo-data``: write the built-in teach-in session to a file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import UserError
from app.data.formats import write_recording


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``demo-data`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "demo-data",
        help="write the built-in teach-in session (60 s, 500 Hz, 8 serves) to a file",
        description="Write the built-in synthetic teach-in session of the 7-DoF WAM (60 s at "
                    "500 Hz with 8 serve-like movements) to OUT; the format follows the "
                    "extension: .npz, .csv (header t,<joint names>) or .txt (SL dump, %.4e).",
        epilog="Example: lsdp demo-data session.npz",
    )
    p.add_argument("out", metavar="OUT", help="output file: .npz, .csv or .txt")
    p.add_argument("--seed", type=int, default=0, help="seed of the session (default 0)")
    p.add_argument("--robot", default="wam7", metavar="NAME",
                   help="wam7 (default): the WAM teach-in session; another robot of the registry: movements "
                        "generated inside its joint and velocity limits, named with its joints")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp demo-data``: write the built-in teach-in session to a file."""
    from app.data.synthetic import SESSION_MOVES, teach_in_session

    out = Path(args.out)
    if out.suffix.lower() not in (".npz", ".csv", ".txt", ".dat"):
        raise UserError(f"{out}: unknown output format {out.suffix or '(no extension)'!r}; "
                        "expected .npz, .csv or .txt")
    from app.io import check_output

    check_output(out, what="the recording")
    if args.robot != "wam7":
        from app.data.limits_session import limits_session
        from app.robots import get_robot

        robot = get_robot(args.robot, load_meshes=False)
        rec = limits_session(robot.joint_names, robot.home, robot.lower, robot.upper, robot.velocity_limits,
                             seed=args.seed)
        write_recording(out, rec)
        print(f"wrote {rec.n_samples} samples x {rec.n_joints} joints ({rec.duration:g} s at {rec.sample_rate:g} Hz, "
              f"movements generated inside {robot.name}'s limits) to {out}")
        return 0
    rec = teach_in_session(seed=args.seed)
    write_recording(out, rec)
    starts = ", ".join(f"{m.start:g}" for m in SESSION_MOVES)
    print(f"wrote {rec.n_samples} samples x {rec.n_joints} joints ({rec.duration + 1 / rec.sample_rate:g} s at "
          f"{rec.sample_rate:g} Hz, {len(SESSION_MOVES)} serves starting at {starts} s) to {out}")
    return 0
