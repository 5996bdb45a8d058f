"""``lsdp replay``: play a recording over UDP at its own sample rate, as if it were the robot."""

from __future__ import annotations

import argparse
import socket
import time
from typing import Any

import numpy as np

from app.cli.common import (
    UserError, add_bag_options, add_time_unit_option, positive_float, positive_int, read_files, robot_joints,
)
from app.live.packets import encode_packet
from app.live.sources import LiveSourceError, parse_hostport


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``replay`` sub-command to ``sub``."""
    p = sub.add_parser(
        "replay",
        help="play a recording to a live source over UDP (try live capture without a robot)",
        description="Send FILE (SL dump, CSV, NPZ or ROS bag) sample by sample as JSON datagrams "
                    '{"t": ..., "q": [...], "names": [...], "seq": k} to udp://HOST:PORT at the '
                    "recording's own sample rate: what a robot-side bridge sends to `lsdp serve`. "
                    "t is the recording's time (plus the loop's offset with --loop).",
        epilog="Example: lsdp serve &  lsdp replay session.npz --to udp://127.0.0.1:9870",
    )
    p.add_argument("file", metavar="FILE", help="the recording to play")
    p.add_argument("--to", required=True, metavar="udp://HOST:PORT", help="where to send (e.g. udp://127.0.0.1:9870)")
    p.add_argument("--speed", type=positive_float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until interrupted")
    p.add_argument("--batch", type=positive_int, default=1, metavar="M",
                   help="samples per datagram (default 1; a batch is {\"t\": [...], \"q\": [[...], ...]})")
    p.add_argument("--no-names", action="store_true", help="leave out the joint names")
    p.add_argument("--rate", type=positive_float, metavar="HZ",
                   help="sample rate for files whose time stamps are unusable (SL dumps; default 500)")
    p.add_argument("--robot", default="none", metavar="NAME",
                   help="robot whose joints the file must match; its joint names are sent in the file's "
                        "column order (default none: send the file's own names; names that only number the "
                        "columns, q1…qn, are matched by position by `lsdp serve`)")
    add_bag_options(p)
    add_time_unit_option(p)  # harden: every command that reads recordings
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp replay``: send the samples, paced by the recording's clock."""
    if not args.to.startswith("udp://"):
        raise UserError(f"--to {args.to}: expected udp://HOST:PORT")
    try:
        host, port = parse_hostport(args.to)
    except LiveSourceError as exc:
        raise UserError(str(exc)) from None
    rec = read_files([args.file], args.rate, args.robot, topic=args.topic, joint_map=args.joint_map,
                     time_unit=args.time_unit)[0]
    robot_names = robot_joints(args.robot)
    names = None if args.no_names else list(robot_names if robot_names is not None else rec.joint_names)
    try:
        addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
    except socket.gaierror as exc:
        raise UserError(f"--to {args.to}: unknown host ({exc.strerror})") from None
    period = float(rec.t[-1] - rec.t[0]) + 1.0 / rec.sample_rate  # one loop, s
    sent = 0
    with socket.socket(addr[0], socket.SOCK_DGRAM) as sock:
        start = time.monotonic()
        loop = 0
        while True:
            sent += _play_once(sock, addr[4], rec.t, rec.q, names, args.batch, args.speed,
                               start + loop * period / args.speed, loop * period, sent)
            if not args.quiet:
                print(f"sent {sent} samples of {rec.source} to {args.to}" + (f" (loop {loop + 1})" if args.loop
                                                                              else ""), flush=True)
            if not args.loop:
                return 0
            loop += 1


def _play_once(sock: socket.socket, addr: Any, t: np.ndarray, q: np.ndarray, names: list[str] | None,
               batch: int, speed: float, t_start: float, offset: float, seq0: int) -> int:
    """Send one pass; sample k leaves at ``t_start + (t[k] - t[0]) / speed`` (monotonic clock)."""
    n = t.shape[0]
    due = t_start + (t - t[0]) / speed
    for k in range(0, n, batch):
        wait = due[k] - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        j = min(n, k + batch)
        tk = t[k] + offset if batch == 1 else t[k:j] + offset
        qk = q[k] if batch == 1 else q[k:j]
        try:
            sock.sendto(encode_packet(tk, qk, names=names, seq=seq0 + k), addr)
        except OSError as exc:
            raise UserError(f"cannot send to {addr}: {exc.strerror or exc}") from None
    return n
