"""The setpoint and state packets between ``lsdp run`` (or the dashboard) and a robot bridge.

Both are one JSON object per UDP datagram, in the live capture's packet
format (:mod:`app.live.packets`), one sample each:

setpoint (studio → robot)::

    {"t": 1.234, "q": [...], "qd": [...], "qdd": [...], "names": [...], "seq": 617}

``t`` the sender's clock, s; ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s² (the
feed-forward; 0 when absent), ``names`` optional (any order of the robot's
joints), ``seq`` +1 per setpoint.

state (robot → studio and every listener)::

    {"t": 8.002, "q": [...], "names": [...], "seq": 4001, "qd": [...], "effort": [...]}

``t`` the robot's clock, s; ``q`` measured, rad; ``names`` and ``seq`` as in
the live format (so ``lsdp serve --listen`` records it as it is); ``qd``
(rad/s) and ``effort`` (N·m) optional. A state packet is a valid live packet.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.live.packets import PacketValidator, Reject

__all__ = ["Setpoint", "SetpointParser", "State", "StateParser", "encode_setpoint", "encode_state", "Reject"]

FloatArray = NDArray[np.float64]


def _floats(values: FloatArray | Sequence[float]) -> list[float]:
    return np.asarray(values, dtype=np.float64).ravel().tolist()  # type: ignore[no-any-return]


def encode_setpoint(t: float, q: FloatArray | Sequence[float], qd: FloatArray | Sequence[float] | None = None,
                    qdd: FloatArray | Sequence[float] | None = None, *, names: Sequence[str] | None = None,
                    seq: int | None = None) -> bytes:
    """One setpoint packet as UTF-8 JSON bytes (read by :class:`SetpointParser`).

    Parameters
    ----------
    t : float
        Sender's time, s.
    q, qd, qdd : array (n,)
        Position rad, velocity rad/s, acceleration rad/s² (qd, qdd optional).
    names : sequence of str, optional
    seq : int, optional
    """
    obj: dict[str, object] = {"t": float(t), "q": _floats(q)}
    if qd is not None:
        obj["qd"] = _floats(qd)
    if qdd is not None:
        obj["qdd"] = _floats(qdd)
    if names is not None:
        obj["names"] = list(names)
    if seq is not None:
        obj["seq"] = int(seq)
    return json.dumps(obj, separators=(",", ":")).encode()


def encode_state(t: float, q: FloatArray | Sequence[float], *, names: Sequence[str], seq: int,
                 qd: FloatArray | Sequence[float] | None = None,
                 effort: FloatArray | Sequence[float] | None = None) -> bytes:
    """One state packet as UTF-8 JSON bytes (a live packet with ``names``, ``seq``, ``qd``, ``effort``)."""
    obj: dict[str, object] = {"t": float(t), "q": _floats(q), "names": list(names), "seq": int(seq)}
    if qd is not None:
        obj["qd"] = _floats(qd)
    if effort is not None:
        obj["effort"] = _floats(effort)
    return json.dumps(obj, separators=(",", ":")).encode()


@dataclass(frozen=True)
class Setpoint:
    """One parsed setpoint, in the robot's joint order: t s, q rad, qd rad/s, qdd rad/s², seq or None."""

    t: float
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    seq: int | None


def _vector(obj: dict, key: str, n: int, required: bool) -> FloatArray | None:
    raw = obj.get(key)
    if raw is None:
        if required:
            raise Reject("malformed", f"no field {key!r}; expected {n} numbers")
        return None
    if not isinstance(raw, list) or len(raw) != n:
        got = f"{len(raw)} values" if isinstance(raw, list) else type(raw).__name__
        raise Reject("wrong_joints" if isinstance(raw, list) else "malformed",
                     f"{key!r} has {got}; expected {n} numbers")
    if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in raw):
        raise Reject("malformed", f"{key!r} must hold numbers only")
    arr = np.array(raw, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise Reject("malformed", f"NaN or inf in {key!r}")
    return arr


class _Order:
    """Maps a packet's ``names`` onto the robot's joint order (cached)."""

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(joint_names)
        self._cache: tuple[tuple[str, ...], NDArray[np.intp]] | None = None

    def index(self, names: object) -> NDArray[np.intp] | None:
        if names is None:
            return None
        if not (isinstance(names, list) and all(isinstance(x, str) for x in names)):
            raise Reject("malformed", "'names' must be a list of strings")
        key = tuple(names)
        if key == self.joint_names:
            return None
        if self._cache is None or self._cache[0] != key:
            if sorted(key) != sorted(self.joint_names):
                raise Reject("wrong_joints", f"names {list(key)} are not the robot's {list(self.joint_names)}")
            self._cache = (key, np.array([key.index(x) for x in self.joint_names], dtype=np.intp))
        return self._cache[1]


class SetpointParser:
    """Validates setpoint packets for a robot with ``joint_names``; never raises but :class:`Reject`."""

    def __init__(self, joint_names: Sequence[str]) -> None:
        self._order = _Order(joint_names)
        self.n = len(self._order.joint_names)

    def parse(self, data: bytes | str) -> Setpoint:
        """One setpoint from a datagram; :class:`Reject` (reason ``malformed`` / ``wrong_joints``) if invalid."""
        try:
            obj = json.loads(data)
        except (ValueError, UnicodeDecodeError, RecursionError):
            raise Reject("malformed", "not JSON") from None
        if not isinstance(obj, dict):
            raise Reject("malformed", "expected a JSON object with 't' and 'q'")
        t = obj.get("t")
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
            raise Reject("malformed", "'t' must be a finite number (s)")
        seq = obj.get("seq")
        if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int)):
            raise Reject("malformed", "'seq' must be an integer")
        order = self._order.index(obj.get("names"))
        q = _vector(obj, "q", self.n, True)
        assert q is not None
        qd = _vector(obj, "qd", self.n, False)
        qdd = _vector(obj, "qdd", self.n, False)
        qd = np.zeros(self.n) if qd is None else qd
        qdd = np.zeros(self.n) if qdd is None else qdd
        if order is not None:
            q, qd, qdd = q[order], qd[order], qdd[order]
        return Setpoint(float(t), q, qd, qdd, seq)


@dataclass(frozen=True)
class State:
    """One parsed state: t s (robot clock), q rad, qd rad/s or None, effort N·m or None, in the robot's order."""

    t: float
    q: FloatArray
    qd: FloatArray | None
    effort: FloatArray | None
    names: tuple[str, ...] | None


class StateParser:
    """Validates state packets (the live validator for t, q, names, seq; then qd and effort).

    Attributes
    ----------
    counts : dict of str to int
        Packets refused by reason (``malformed``, ``wrong_joints``, ``out_of_order``,
        ``duplicate``) and samples ``dropped`` by ``seq``.
    last_reject : str
        Reason and detail of the last packet refused ("" before any).
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self._live = PacketValidator(joint_names)
        self._order = _Order(joint_names)
        self.n = len(self._order.joint_names)
        self.counts: dict[str, int] = {}
        self.last_reject: str = ""

    def parse(self, data: bytes) -> State | None:
        """The newest sample of a state packet, or None (counted) when it is refused."""
        try:
            samples, extra = self._live.parse(data)
            obj = json.loads(data)
            order = self._order.index(obj.get("names"))
            qd = _vector(obj, "qd", self.n, False)
            effort = _vector(obj, "effort", self.n, False)
        except Reject as rej:
            self.counts[rej.reason] = self.counts.get(rej.reason, 0) + 1
            self.last_reject = f"{rej.reason}: {rej.detail}"
            return None
        for key, value in extra.items():
            self.counts[key] = self.counts.get(key, 0) + value
        if samples is None:
            return None
        if order is not None:
            qd = None if qd is None else qd[order]
            effort = None if effort is None else effort[order]
        names = obj.get("names")
        return State(float(samples.t[-1]), samples.q[-1].copy(), qd, effort,
                     tuple(names) if isinstance(names, list) else None)
