"""``lsdp run``: execute a model file on a robot (or the simulated one) over UDP."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import UserError, err, read_model


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``run`` sub-command to ``sub``."""
    p = sub.add_parser(
        "run",
        help="execute a model file on a robot over UDP: approach, stream at 500 Hz, hold; Ctrl-C stops",
        description="Check MODEL against the robot's limits and for collisions, wait (at most 2 s) for the "
                    "robot's first joint state at --to, approach the primitive's start from the measured "
                    "pose with a jerk-limited move within the velocity and acceleration limits (ruckig), "
                    "stream the primitive as 500 Hz setpoint packets {t, q, qd, qdd, names, seq} "
                    "time-scaled by --speed, then hold its end pose. Ctrl-C: a jerk-limited stop to "
                    "rest, exit 130. A robot that stops answering mid-motion: stop, exit 1, the record "
                    "kept. Nothing moves when a check fails (exit 1).",
        epilog="Example: lsdp sim-robot &  lsdp run serve14.json --to udp://127.0.0.1:9880 --speed 0.5 "
               "--record serve14.run.csv",
    )
    p.add_argument("model", metavar="MODEL", help="model file (JSON) written by lsdp train or the dashboard")
    p.add_argument("--to", required=True, metavar="udp://HOST:PORT",
                   help="the robot bridge or lsdp sim-robot (e.g. udp://127.0.0.1:9880)")
    p.add_argument("--speed", type=float, default=1.0, metavar="S",
                   help="time scaling in (0, 1]: 0.5 takes twice as long with a quarter of the accelerations "
                        "(default 1)")
    p.add_argument("--record", metavar="FILE.csv",
                   help="write t,phase,<joint>_cmd...,<joint>... one row per command (measured joints as received)")
    p.add_argument("--demo", type=int, default=0, metavar="K", help="cLSDP models: which demonstration (default 0)")
    p.add_argument("--robot", default="wam7", metavar="NAME", help="the robot's limits and joints (default wam7)")
    p.add_argument("--mount", default=None,
                   help="robot mount (the WAM: lab or upright; default: the robot's default_mount)")
    p.add_argument("--no-collision", action="store_true", help="check the joint limits only")
    p.add_argument("--realtime", action="store_true",
                   help="ask for real-time scheduling (SCHED_FIFO; needs the permission) for steadier 2 ms ticks")
    p.add_argument("--quiet", action="store_true", help="no status lines")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp run``: prepare (every refusal before motion), then stream."""
    from app.cli.common import robot_named
    from app.execute.service import parse_target
    from app.execute.stream import RunOptions, RunRefused, prepare_run

    try:
        host, port = parse_target(args.to)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    prim = read_model(args.model)
    robot = robot_named(args.robot, args.mount)
    if robot is None:
        raise UserError("--robot none: lsdp run needs the robot's limits")
    opts = RunOptions(speed=args.speed, demo=args.demo, record=Path(args.record) if args.record else None,
                      collisions=not args.no_collision, realtime=args.realtime)
    try:
        prepared = prepare_run(prim, robot, host, port, opts)
    except RunRefused as exc:
        raise UserError(f"{args.model}: {exc}") from None
    plan = prepared.plan
    if not args.quiet:
        print(f"{args.model}: {prim.method} on {robot.name} at {args.to}, speed {opts.speed:g}: approach "
              f"{plan.t[plan.part('approach')].size / opts.rate_hz:.2f} s, primitive "
              f"{plan.t[plan.part('primitive')].size / opts.rate_hz:.2f} s; Ctrl-C stops", flush=True)
    result = prepared.execute()
    kept = f"; record {args.record}" if args.record else ""
    if result.status == "lost":
        err(f"{args.model}: {result.message}{kept}")
    elif not args.quiet:
        refused = f", {sum(result.refused.values())} state packet(s) refused" if result.refused else ""
        print(f"{result.message}: {result.t.size} setpoints in {result.wall_s:.2f} s{refused}{kept}", flush=True)
    return result.exit_code
