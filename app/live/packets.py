"""The live packet format and its validation.

A packet is one JSON object (one UDP datagram, or one ZeroMQ message):

``{"t": 12.002, "q": [q1, ..., qn]}``
    one sample: ``t`` the robot's clock in seconds, ``q`` the joint angles in
    radians;
``{"t": [t1, ..., tm], "q": [[...], ..., [...]]}``
    a batch of ``m`` samples for senders that group them (``m`` ≥ 1);
``"names": [...]`` (optional)
    the joint names of the columns of ``q``; they are matched to the robot's
    joints (any order), so a sender may publish its own order;
``"seq": k`` (optional)
    an integer sequence number of the (first) sample in the packet; every
    sample counts one, so the next packet carries ``k + m``. A jump forward
    counts the samples lost in between ("dropped"); a packet whose ``seq`` is
    behind counts as out of order.

Names that only number the columns (``q1 … qn``, ``j0 … jn-1``, ``joint_1 …``:
one prefix, consecutive numbers from 0 or 1, in order) are matched by
position, as the file readers match a CSV's columns.

**A new stream.** A stream is what one sender sends with one clock and one
numbering. A new stream starts (the time and sequence history is forgotten,
:attr:`PacketValidator.streams` counts it, :attr:`PacketValidator.last_restart`
says why) when

- a packet comes from another sender (UDP address) than the last one taken;
- ``seq`` goes back while ``t`` goes on (the bridge restarted, the robot's
  clock did not): a packet the network delayed has both behind;
- a packet that would be refused as behind (time or ``seq``) arrives after
  :data:`RESTART_GAP_S` s without any sample taken: a sender restarted on the
  same address, or a replay started again. Within that gap a packet behind is
  a delayed or repeated one and is refused as before.

``t`` is kept as sent: the studio never replaces it by its receive time. A
packet is taken or refused as a whole, except that samples of a batch whose
time is not after the last sample taken are left out one by one (a resent or
overlapping batch). What is refused is counted by reason and never reaches
the recording: not JSON, not an object, a missing or mistyped field, the wrong
joint count or unknown names, NaN/inf, time not increasing inside a batch,
time going backwards ("out of order"), a repeated time ("duplicate").
:class:`PacketValidator` never raises on any input.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Reject", "Samples", "PacketValidator", "encode_packet", "positional_names", "MAX_BATCH",
           "RESTART_GAP_S"]

FloatArray = NDArray[np.float64]

#: most samples one packet may carry (a UDP datagram holds ~64 kB)
MAX_BATCH = 10_000
#: seconds (receive clock) without a sample taken after which another sender, or a packet behind the
#: last one, starts a new stream instead of being refused: far longer than a packet is delayed on a
#: network (milliseconds) or than a sender's period, far shorter than restarting a bridge or a replay
RESTART_GAP_S = 0.2

_NUMBERED = re.compile(r"^(.*?)(\d+)$")


def positional_names(names: Sequence[str]) -> bool:
    """Whether ``names`` only number the columns: one prefix (``q``, ``j``, ``joint_``, …) followed by
    consecutive numbers from 0 or 1, in order (``q1 … qn``, ``j0 … jn-1``)."""
    if not names:
        return False
    parts = [_NUMBERED.match(x) for x in names]
    if any(m is None for m in parts):
        return False
    prefixes = {m.group(1) for m in parts if m is not None}
    numbers = [int(m.group(2)) for m in parts if m is not None]
    return len(prefixes) == 1 and numbers[0] in (0, 1) and numbers == list(range(numbers[0], numbers[0] + len(numbers)))


class Reject(Exception):
    """A packet that cannot enter the recording; ``reason`` is the counter it goes to."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Samples:
    """Samples accepted from one packet.

    Attributes
    ----------
    t : ndarray, shape (m,)
        The robot's time stamps, s, strictly increasing.
    q : ndarray, shape (m, n)
        Joint angles, rad, in the robot's joint order.
    """

    t: FloatArray
    q: FloatArray
    new_stream: bool = False


class PacketValidator:
    """Turns packets into samples for one robot; keeps the state that ordering needs.

    Parameters
    ----------
    joint_names : sequence of str, optional
        The robot's joints. Packets with ``names`` are re-ordered to them;
        packets without must have this many columns. When None, the first
        valid packet fixes the joint count (and its names, if it has them).

    Attributes
    ----------
    last_t : float or None
        Time stamp of the last sample taken, s.
    next_seq : int or None
        The ``seq`` expected next.
    streams : int
        Streams seen (the first one and every new stream, see the module docstring).
    last_restart : str
        Why the last new stream started ("" before the second one).
    sender : hashable or None
        Who sent the last packet taken (a UDP address).
    """

    def __init__(self, joint_names: Sequence[str] | None = None) -> None:
        self.joint_names: tuple[str, ...] | None = tuple(joint_names) if joint_names is not None else None
        self.n_joints: int | None = len(self.joint_names) if self.joint_names is not None else None
        self.last_t: float | None = None
        self.next_seq: int | None = None
        self.last_seq: int | None = None
        self._order_cache: tuple[tuple[str, ...], NDArray[np.intp]] | None = None
        self.streams = 0
        self.last_restart = ""
        self.sender: Hashable | None = None
        self._last_taken: float | None = None  # receive clock (s) of the last packet taken

    def reset(self) -> None:
        """Forget the time and sequence history (a new sender, a restarted robot)."""
        self.last_t = None
        self.next_seq = None
        self.last_seq = None

    def _new_stream(self, why: str) -> None:
        self.reset()
        self.last_restart = why

    def parse(self, data: bytes | str, sender: Hashable | None = None,
              now: float | None = None) -> tuple[Samples | None, dict[str, int]]:
        """Validate one packet.

        Parameters
        ----------
        data : bytes or str
            The datagram / message, UTF-8 JSON.
        sender : hashable, optional
            Who sent it (a UDP source's ``(host, port)``); a packet from
            another sender than the last one taken starts a new stream.
        now : float, optional
            Receive time, s (default ``time.monotonic()``).

        Returns
        -------
        samples : Samples or None
            The samples taken (None when none were).
        counts : dict of str to int
            Samples counted apart: ``"dropped"`` (missing by ``seq``),
            ``"out_of_order"`` and ``"duplicate"`` (samples of a batch left out).

        Raises
        ------
        Reject
            For a packet refused as a whole; its ``reason`` is ``"malformed"``,
            ``"wrong_joints"``, ``"out_of_order"``, ``"duplicate"`` or
            ``"other_sender"`` (a second sender while the first streams).
        """
        try:
            obj = json.loads(data)
        except (ValueError, UnicodeDecodeError, RecursionError):
            raise Reject("malformed", "not JSON") from None
        if not isinstance(obj, dict):
            raise Reject("malformed", f"a JSON {type(obj).__name__}, expected an object with 't' and 'q'")
        if "t" not in obj or "q" not in obj:
            missing = [k for k in ("t", "q") if k not in obj]
            raise Reject("malformed", f"no field {missing[0]!r}; expected 't' (s) and 'q' (rad)")
        t, q = _arrays(obj["t"], obj["q"])
        q = self._columns(q, obj.get("names"))
        if not (np.isfinite(t).all() and np.isfinite(q).all()):
            raise Reject("malformed", "NaN or inf in 't' or 'q'; expected finite numbers")
        if t.size > 1 and not (np.diff(t) > 0).all():
            raise Reject("malformed", "times inside the batch are not strictly increasing")
        seq = obj.get("seq")
        if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int)):
            raise Reject("malformed", f"'seq' is {type(seq).__name__}; expected an integer")
        now = time.monotonic() if now is None else float(now)
        fresh = self.last_t is None
        gap = None if self._last_taken is None else now - self._last_taken
        if self.last_t is not None and sender is not None and self.sender is not None and sender != self.sender:
            if gap is not None and gap < RESTART_GAP_S:
                raise Reject("other_sender", f"{_who(sender)} sends while {_who(self.sender)} streams; one sender "
                             f"at a time (the other is taken after {RESTART_GAP_S:g} s of silence)")
            self._new_stream(f"a new sender {_who(sender)} (was {_who(self.sender)})")
        elif seq is not None and self.next_seq is not None and seq < self.next_seq and self.last_t is not None \
                and t[0] > self.last_t:
            self._new_stream(f"seq went back to {seq} (expected {self.next_seq}) while the time went on")
        try:
            counts = self._order(t, seq)
        except Reject:
            if gap is None or gap < RESTART_GAP_S:
                raise
            self._new_stream(f"time {t[0]:.6f} s / seq {seq} behind the last stream after {gap:.1f} s without "
                             "data: a restarted sender")
            counts = self._order(t, seq)
        keep = counts.pop("_keep", None)
        if keep is not None:
            t, q = t[keep], q[keep]
        new = fresh or self.last_t is None
        if new:
            self.streams += 1
        if seq is not None:
            self.last_seq = int(seq)
            self.next_seq = int(seq) + (len(obj["t"]) if isinstance(obj["t"], list) else 1)
        self.last_t = float(t[-1])
        self.sender = sender if sender is not None else self.sender
        self._last_taken = now
        return Samples(t=t, q=q, new_stream=new), counts

    def _order(self, t: FloatArray, seq: int | None) -> dict[str, Any]:
        """Check ``t`` and ``seq`` against the stream so far (no state changed); Reject when behind.

        Returns the counts of samples left out and, under ``"_keep"``, the mask of samples kept.
        """
        counts: dict[str, Any] = {}
        if seq is not None and self.next_seq is not None:
            if seq < self.next_seq:
                if seq == self.last_seq:
                    raise Reject("duplicate", f"seq {seq} received twice")
                raise Reject("out_of_order", f"seq {seq} behind the expected {self.next_seq}")
            if seq > self.next_seq:
                counts["dropped"] = seq - self.next_seq
        if self.last_t is not None:
            keep = t > self.last_t
            if not keep.all():
                dup = int(np.count_nonzero(t == self.last_t))
                back = int(t.size - np.count_nonzero(keep) - dup)
                if not keep.any():
                    raise Reject("duplicate" if back == 0 else "out_of_order",
                                 f"time {t[-1]:.6f} s not after the last sample's {self.last_t:.6f} s")
                if dup:
                    counts["duplicate"] = dup
                if back:
                    counts["out_of_order"] = back
                counts["_keep"] = keep
        return counts

    def _columns(self, q: FloatArray, names: object) -> FloatArray:
        """``q`` in the robot's joint order; checks the joint count and names."""
        n = q.shape[1]
        if names is not None:
            if not (isinstance(names, list) and all(isinstance(x, str) for x in names)):
                raise Reject("malformed", "'names' must be a list of strings")
            key = tuple(names)
            if len(key) != n:
                raise Reject("wrong_joints", f"{len(key)} names for {n} joint values")
            if self.joint_names is None:
                if len(set(key)) != n:
                    raise Reject("malformed", "joint names repeat")
                self.joint_names, self.n_joints = key, n
            if key == self.joint_names:
                return q
            if self._order_cache is None or self._order_cache[0] != key:
                unknown = [x for x in self.joint_names if x not in key]
                if unknown and n == self.n_joints and positional_names(key):
                    self._order_cache = (key, np.arange(n, dtype=np.intp))  # q1 … qn: by position
                    return q
                if unknown or len(set(key)) != n or n != self.n_joints:
                    raise Reject("wrong_joints", f"names {list(key)} do not match the robot's "
                                 f"{list(self.joint_names)} (names that only number the columns, q1 … qn, "
                                 "are taken by position)")
                self._order_cache = (key, np.array([key.index(x) for x in self.joint_names], dtype=np.intp))
            return q[:, self._order_cache[1]]
        if self.n_joints is None:
            self.n_joints = n
        if n != self.n_joints:
            raise Reject("wrong_joints", f"{n} joint values; expected {self.n_joints}")
        return q


def _who(sender: Hashable) -> str:
    if isinstance(sender, tuple) and len(sender) >= 2:
        return f"{sender[0]}:{sender[1]}"
    return str(sender)


def _arrays(t_raw: object, q_raw: object) -> tuple[FloatArray, FloatArray]:
    """(t (m,), q (m, n)) from the JSON fields; Reject on a wrong shape or type."""
    if isinstance(t_raw, bool) or not isinstance(t_raw, int | float | list):
        raise Reject("malformed", f"'t' is {type(t_raw).__name__}; expected a number (s) or a list of numbers")
    if not isinstance(q_raw, list) or not q_raw:
        raise Reject("malformed", "'q' must be a non-empty list of joint angles (rad)")
    batch = isinstance(t_raw, list)
    if batch and not 1 <= len(t_raw) <= MAX_BATCH:  # type: ignore[arg-type]
        raise Reject("malformed", f"a batch of {len(t_raw)} samples; expected 1 to {MAX_BATCH}")  # type: ignore[arg-type]
    try:
        t = np.array(t_raw if batch else [t_raw], dtype=float)
        q = np.array(q_raw if batch else [q_raw], dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise Reject("malformed", "'t' and 'q' must hold numbers only; expected q as "
                     + ("[[...], ...] one row per time" if batch else "[q1, ..., qn]")) from None
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0] or q.shape[1] == 0:
        raise Reject("malformed", f"'q' has shape {q.shape} for {t.shape[0]} time(s); expected one row of "
                     "joint angles per time")
    return t, q


def encode_packet(t: float | Sequence[float] | FloatArray, q: Sequence[float] | FloatArray, *,
                  names: Sequence[str] | None = None, seq: int | None = None) -> bytes:
    """One packet as UTF-8 JSON bytes (what :func:`PacketValidator.parse` reads).

    Parameters
    ----------
    t : float or array (m,)
        Time stamp(s), s; an array makes a batch.
    q : array (n,) or (m, n)
        Joint angles, rad.
    names : sequence of str, optional
    seq : int, optional
        Sequence number of the (first) sample.
    """
    qa = np.asarray(q, dtype=float)
    if np.ndim(t) == 0:
        obj: dict[str, object] = {"t": float(t), "q": [float(x) for x in qa.ravel()]}  # type: ignore[arg-type]
    else:
        obj = {"t": [float(x) for x in np.asarray(t, dtype=float)], "q": qa.tolist()}
    if names is not None:
        obj["names"] = list(names)
    if seq is not None:
        obj["seq"] = int(seq)
    return json.dumps(obj, allow_nan=True, separators=(",", ":")).encode()
