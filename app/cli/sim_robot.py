"""``lsdp sim-robot``: a simulated robot (MuJoCo) behind a UDP port, for ``lsdp run`` and the dashboard."""

from __future__ import annotations

import argparse
from typing import Any

from app.cli.common import UserError, nonneg_float, positive_float


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``sim-robot`` sub-command to ``sub``."""
    p = sub.add_parser(
        "sim-robot",
        help="a simulated robot (MuJoCo, 500 Hz PD + feed-forward) that takes setpoints over UDP",
        description="Simulate the robot's arm from its URDF (rigid-body dynamics with MuJoCo, joint-space "
                    "PD with inverse-dynamics feed-forward within the effort limits, 500 Hz). It takes "
                    'setpoint packets {"t", "q", "qd", "qdd", "names", "seq"} on UDP --port and sends '
                    'joint-state packets {"t", "q", "names", "seq", "qd", "effort"} every tick to the '
                    "sender of the latest setpoint and to every --send address. Watchdog: no setpoint "
                    "for 100 ms -> it decelerates to rest within the acceleration limits and holds, "
                    "still sending states. Runs until Ctrl-C.",
        epilog="Example: lsdp sim-robot &  lsdp run serve14.json --to udp://127.0.0.1:9880",
    )
    p.add_argument("--port", type=int, default=9880, help="UDP port for setpoints (default 9880; 0 = any free)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--send", action="append", default=[], metavar="HOST:PORT",
                   help="also send every state here (repeatable), e.g. lsdp serve's --listen port")
    p.add_argument("--plant", choices=("pd", "ideal"), default="pd",
                   help="pd: rigid-body dynamics under PD (default); ideal: tracks every setpoint exactly")
    p.add_argument("--latency-ms", type=nonneg_float, default=0.0, metavar="MS",
                   help="delay between a setpoint's arrival and its effect (default 0)")
    p.add_argument("--noise", type=nonneg_float, default=0.0, metavar="RAD",
                   help="standard deviation of the measured positions' noise, rad (default 0)")
    p.add_argument("--home", metavar="POSTURE|Q1,...,QN",
                   help="start pose: a posture name of robot.json or n comma-separated angles, rad "
                        "(default: the robot's home)")
    p.add_argument("--robot", default="wam7", metavar="NAME", help="robot to simulate (default wam7)")
    p.add_argument("--mount", default=None,
                   help="robot mount (the WAM: lab or upright; default: the robot's default_mount)")
    p.add_argument("--rate", type=positive_float, default=500.0, metavar="HZ", help="control rate (default 500)")
    p.add_argument("--realtime", action="store_true",
                   help="ask for real-time scheduling (SCHED_FIFO; needs the permission) for steadier ticks")
    p.add_argument("--quiet", action="store_true", help="no status lines")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp sim-robot``: serve until Ctrl-C (exit 130)."""
    from app.execute.service import SimRobotOptions, start_sim_robot

    try:
        opts = SimRobotOptions(robot=args.robot, mount=args.mount, host=args.host, port=args.port,
                               send=tuple(args.send), plant=args.plant, latency_s=args.latency_ms / 1000.0,
                               noise_std=args.noise, home=args.home, rate_hz=args.rate)
        server = start_sim_robot(opts)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    host, port = server.address
    if not args.quiet:
        print(f"sim-robot {server.sim.robot.name} ({args.plant}) on udp://{host}:{port}, "
              f"{args.rate:g} Hz; states to the latest sender"
              + (f" and {', '.join(args.send)}" if args.send else "") + "; Ctrl-C to stop", flush=True)
    try:
        server.serve(realtime=args.realtime)
    except KeyboardInterrupt:
        if not args.quiet:
            c = server.counts
            print(f"\nsim-robot: {c.setpoints} setpoints, {c.states} states sent, {c.watchdog_stops} "
                  f"watchdog stop(s), refused {dict(c.refused) or 0}", flush=True)
        return 130
    finally:
        server.close()
    return 0
