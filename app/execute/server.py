"""The simulated robot on the network: setpoints in over UDP, joint states out, a watchdog.

Each tick (``rate_hz``, default 500 Hz) the server

1. reads every datagram waiting on its port; the newest valid setpoint is
   the command and its sender the one to answer (invalid ones are counted);
   a ``{"hello": true}`` packet makes its sender the one to answer
   without commanding anything (how ``lsdp run`` asks for the first state);
2. steps the :class:`~app.execute.sim.SimRobot` under the command (held
   between setpoints);
3. sends a state packet to the sender of the latest setpoint and to every
   ``send`` address.

A setpoint farther from the measured pose than the velocity limit × 0.1 s
(1 rad on the WAM) is refused and counted as ``jump``: the sender must
approach from the pose it measured (``lsdp run`` does).

**Watchdog:** when no setpoint has come for ``watchdog_s`` (100 ms), the
command decelerates to rest from the last commanded state, jerk-limited
within the acceleration limits (ruckig), and then holds that pose; states go
on being sent. Before any setpoint the robot holds its start pose.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from app.execute.motion import MotionLimits, Segment, motion_limits, plan_stop
from app.execute.protocol import Reject, SetpointParser, encode_state
from app.execute.sim import SimRobot
from app.execute.ticker import REALTIME_SPIN_S, Ticker, request_realtime

__all__ = ["SimRobotServer", "ServerCounts", "WATCHDOG_S"]

FloatArray = NDArray[np.float64]

#: no setpoint for this long → decelerate to rest and hold, s
WATCHDOG_S = 0.1
#: a setpoint farther from the measured pose than the velocity limit times this is refused ("jump"), s
JUMP_S = 0.1


@dataclass
class ServerCounts:
    """What the server has seen: setpoints taken, packets refused by reason, watchdog stops, states sent."""

    setpoints: int = 0
    refused: dict[str, int] = field(default_factory=dict)
    watchdog_stops: int = 0
    states: int = 0


class SimRobotServer:
    """A :class:`SimRobot` behind a UDP port.

    Parameters
    ----------
    sim : SimRobot
    host : str
        Address to bind (127.0.0.1: this machine only).
    port : int
        UDP port for setpoints (0: an ephemeral one, see :attr:`address`).
    send : sequence of (host, port)
        Addresses that get every state packet as well (e.g. ``lsdp serve --listen``).
    watchdog_s : float
        Setpoint timeout, s.
    limits : MotionLimits, optional
        Bounds of the watchdog's stop (the robot's by default).

    Raises
    ------
    OSError
        When the port cannot be bound (in use), with the address in the message.
    """

    def __init__(self, sim: SimRobot, *, host: str = "127.0.0.1", port: int = 9880,
                 send: Sequence[tuple[str, int]] = (), watchdog_s: float = WATCHDOG_S,
                 limits: MotionLimits | None = None) -> None:
        self.sim = sim
        self.names = tuple(sim.joint_names)
        self.watchdog_s = float(watchdog_s)
        self.limits = limits if limits is not None else motion_limits(sim.robot)
        self.send = [(h, int(p)) for h, p in send]
        self._max_jump = self.limits.velocity * JUMP_S
        self.counts = ServerCounts()
        self._parser = SetpointParser(self.names)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, int(port)))
        except OSError as err:
            self._sock.close()
            raise OSError(err.errno, f"cannot listen on udp://{host}:{port}: {err.strerror}"
                          + (" (port in use: another sim-robot? choose --port)" if err.errno == 98 else "")) from None
        self._sock.setblocking(False)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.watchdog_active = False

    # ---------------------------------------------------------------- lifecycle
    def start(self) -> SimRobotServer:
        """Run :meth:`serve` in a daemon thread; returns self."""
        self._thread = threading.Thread(target=self.serve, name="sim-robot", daemon=True)
        self._thread.start()
        return self

    def close(self, timeout: float = 2.0) -> None:
        """Stop the loop and release the port."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self._sock.close()

    def __enter__(self) -> SimRobotServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------------------- loop
    def serve(self, max_ticks: int | None = None, *, realtime: bool = False) -> None:
        """The 500 Hz loop until :meth:`close` (or ``max_ticks``); ``realtime`` asks for SCHED_FIFO."""
        sim = self.sim
        n = len(self.names)
        ticker = Ticker(sim.rate_hz, spin_s=REALTIME_SPIN_S) if realtime and request_realtime() else Ticker(sim.rate_hz)
        cmd = (sim.q.copy(), np.zeros(n), np.zeros(n))
        reply: tuple[str, int] | None = None
        last_rx: float | None = None
        braking: Segment | None = None
        brake_k = 0
        seq = 0
        ticks = 0
        while not self._stop.is_set() and (max_ticks is None or ticks < max_ticks):
            now = ticker.wait()
            fresh = False
            while True:
                try:
                    data, addr = self._sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    if self._stop.is_set():
                        return
                    break
                if data.startswith(b'{"hello"'):  # a client asking for states, commanding nothing
                    reply = addr[:2]
                    continue
                try:
                    sp = self._parser.parse(data)
                except Reject as rej:
                    self.counts.refused[rej.reason] = self.counts.refused.get(rej.reason, 0) + 1
                    continue
                if (np.abs(sp.q - sim.q) > self._max_jump).any():  # never jump: the sender must approach
                    self.counts.refused["jump"] = self.counts.refused.get("jump", 0) + 1
                    reply = addr[:2]
                    continue
                cmd, reply, fresh = (sp.q, sp.qd, sp.qdd), addr[:2], True
                self.counts.setpoints += 1
            if fresh:
                last_rx, braking, self.watchdog_active = now, None, False
            elif last_rx is not None and now - last_rx > self.watchdog_s:
                if braking is None and not self.watchdog_active:
                    braking, brake_k = plan_stop(*cmd, self.limits, rate_hz=sim.rate_hz), 0
                    self.watchdog_active = True
                    self.counts.watchdog_stops += 1
                if braking is not None:
                    k = min(brake_k, braking.t.size - 1)
                    cmd = (braking.q[k], braking.qd[k], braking.qdd[k])
                    brake_k += 1
                    if brake_k >= braking.t.size:
                        cmd = (braking.q[-1], np.zeros(n), np.zeros(n))
                        braking = None  # at rest: hold here
            q, qd, effort = sim.step(*cmd)
            packet = encode_state(sim.time, q, names=self.names, seq=seq, qd=qd, effort=effort)
            seq += 1
            ticks += 1
            for target in ([reply] if reply is not None else []) + self.send:
                try:
                    self._sock.sendto(packet, target)
                    self.counts.states += 1
                except OSError:  # a listener that went away: keep serving the others
                    pass
