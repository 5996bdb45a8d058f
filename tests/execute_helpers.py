"""Shared pieces of the execute tests: a short WAM primitive, a fake robot on a UDP port."""

from __future__ import annotations

import dataclasses
import socket
import threading

import numpy as np

from app.core import LSDP
from app.execute.protocol import encode_state


def short_primitive(robot, seconds: float = 0.3, amp: float = 0.15, rate: float = 500.0):
    """An LSDP primitive of a min-jerk stroke (``seconds`` long) from the robot's home, robot joint names."""
    t = np.arange(int(seconds * rate) + 1) / rate
    s = t / t[-1]
    stroke = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * amp * np.linspace(1.0, -1.0, robot.n_joints)
    q = np.asarray(robot.home) + 0.05 + stroke
    prim = LSDP(max_iter=5).fit(t, q).primitive_
    return dataclasses.replace(prim, joint_names=tuple(robot.joint_names))


class FakeRobot:
    """A robot that answers every datagram with one state packet it is given (or garbage)."""

    def __init__(self, q, names, *, garbage_every: int = 0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()
        self.q, self.names, self.garbage_every = np.asarray(q, float), list(names), garbage_every
        self.received: list[bytes] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        seq = 0
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except OSError:
                continue
            self.received.append(data)
            seq += 1
            if self.garbage_every and seq % self.garbage_every == 0:
                self.sock.sendto(b"{not json", addr)
            self.sock.sendto(encode_state(seq * 0.002, self.q, names=self.names, seq=seq), addr)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()
