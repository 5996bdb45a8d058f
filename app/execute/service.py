"""Service functions the CLI and the dashboard call: start a simulated robot, parse targets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.execute.server import WATCHDOG_S, SimRobotServer
from app.execute.sim import SimRobot

__all__ = ["SimRobotOptions", "start_sim_robot", "parse_target", "parse_home"]


@dataclass(frozen=True)
class SimRobotOptions:
    """What ``lsdp sim-robot`` / ``lsdp serve --sim-robot`` simulate and where.

    Attributes
    ----------
    robot, mount : str
        Registry robot and mount.
    host : str
        Bind address; port 0 takes a free one.
    port : int
    send : tuple of str
        ``HOST:PORT`` addresses that get every state.
    plant : {"pd", "ideal"}
    latency_s : float, s
    noise_std : float, rad
    home : str or None
        A posture name or comma-separated angles (rad); the robot's home when None.
    rate_hz : float
    watchdog_s : float, s
    """

    robot: str = "wam7"
    mount: str | None = None  # None: the robot's default_mount
    host: str = "127.0.0.1"
    port: int = 9880
    send: tuple[str, ...] = ()
    plant: str = "pd"
    latency_s: float = 0.0
    noise_std: float = 0.0
    home: str | None = None
    rate_hz: float = 500.0
    watchdog_s: float = WATCHDOG_S


def parse_target(text: str, what: str = "--to") -> tuple[str, int]:
    """``udp://HOST:PORT`` or ``HOST:PORT`` → (host, port); ValueError naming ``what`` otherwise."""
    from app.live.sources import LiveSourceError, parse_hostport

    try:
        host, port = parse_hostport(text)
    except LiveSourceError as exc:
        raise ValueError(f"{what} {exc}") from None
    if "://" in text and not text.startswith("udp://"):
        raise ValueError(f"{what} {text}: expected udp://HOST:PORT")
    return host, port


def parse_home(spec: str | None, robot: object) -> np.ndarray | None:
    """A start pose from a posture name or ``q1,...,qn`` (rad); None for the robot's home.

    Raises
    ------
    ValueError
        For an unknown posture, the wrong count, or a pose outside the limits.
    """
    if spec is None:
        return None
    postures = getattr(robot, "postures", {})
    names = tuple(getattr(robot, "joint_names", ()))
    if spec in postures:
        q = np.asarray(postures[spec], dtype=np.float64)
    else:
        try:
            q = np.array([float(x) for x in spec.split(",")], dtype=np.float64)
        except ValueError:
            known = ", ".join(sorted(postures)) or "none"
            raise ValueError(f"--home {spec!r}: not a posture ({known}) nor {len(names)} comma-separated "
                             "angles (rad)") from None
    if q.shape != (len(names),) or not np.isfinite(q).all():
        raise ValueError(f"--home {spec!r}: {q.size} values; expected {len(names)} joint angles (rad)")
    lower, upper = np.asarray(getattr(robot, "lower")), np.asarray(getattr(robot, "upper"))
    bad = np.flatnonzero((q < lower) | (q > upper))
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"--home: {names[j]} = {q[j]:g} rad is outside its limits "
                         f"[{lower[j]:g}, {upper[j]:g}]")
    return q


def start_sim_robot(opts: SimRobotOptions) -> SimRobotServer:
    """Build the simulated robot and bind its port (not yet serving: call ``serve()`` or ``start()``).

    Raises
    ------
    ValueError
        Bad options (robot, home, addresses), or the port cannot be bound.
    """
    from app.robots import get_robot

    if not 0 <= int(opts.port) <= 65535:
        raise ValueError(f"--port {opts.port}: expected 0-65535 (0 = any free port)")
    robot = get_robot(opts.robot, mount=opts.mount, load_meshes=False)
    home = parse_home(opts.home, robot)
    send = [parse_target(s, "--send") for s in opts.send]
    sim = SimRobot(robot, plant=opts.plant, noise_std=opts.noise_std, latency_s=opts.latency_s,  # type: ignore[arg-type]
                   rate_hz=opts.rate_hz, home=home)
    try:
        return SimRobotServer(sim, host=opts.host, port=opts.port, send=send, watchdog_s=opts.watchdog_s)
    except OSError as exc:
        raise ValueError(str(exc.strerror or exc)) from None
