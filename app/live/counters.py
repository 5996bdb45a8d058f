"""What a live source has seen: packets, samples, what was refused and why, the rate.

One :class:`Counters` per source, updated by the receiving thread and read by
the dashboard and the CLI (:meth:`Counters.snapshot`, a plain dict); a lock
keeps the two consistent.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

__all__ = ["Counters", "RATE_WINDOW"]

#: length (s, receive clock) over which the sample rate is measured
RATE_WINDOW = 2.0

#: reasons a whole packet can be refused, as counted
REASONS = ("malformed", "wrong_joints", "out_of_order", "duplicate", "other_sender")


class Counters:
    """Counters of one live source.

    Attributes (in :meth:`snapshot`)
    --------------------------------
    packets : int
        Packets received, good or bad.
    samples : int
        Samples taken into the stream.
    malformed : int
        Packets refused: not JSON, wrong fields or shapes, NaN/inf, wrong
        joint count or names (``by_reason`` splits them).
    out_of_order, duplicate : int
        Samples left out because their time (or ``seq``) is behind, or equal to,
        the last one taken.
    dropped : int
        Samples missing by ``seq`` gaps (only senders that number their
        samples).
    rate_hz : float
        Samples taken per second over the last :data:`RATE_WINDOW` s.
    other_sender : int
        Packets refused because another sender was streaming.
    silent_s : float or None
        Seconds since the last sample taken (None before the first).
    packet_silent_s : float or None
        Seconds since the last packet arrived, taken or refused (None before the first).
    streams : int
        Streams seen (a new sender, a restarted numbering or clock; see
        :mod:`app.live.packets`).
    last_restart : str
        Why the last new stream started.
    last_error : str
        The detail of the last refused packet.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.packets = 0
        self.samples = 0
        self.dropped = 0
        self.by_reason: dict[str, int] = dict.fromkeys(REASONS, 0)
        self.last_error = ""
        self.last_sample_time: float | None = None  # monotonic
        self.last_packet_time: float | None = None  # monotonic
        self.streams = 0
        self.last_restart = ""
        self._recent: deque[tuple[float, int]] = deque()

    def packet(self) -> None:
        """One packet arrived (counted before validation)."""
        now = time.monotonic()
        with self._lock:
            self.packets += 1
            self.last_packet_time = now

    def new_stream(self, streams: int, why: str) -> None:
        """A new stream started (the ``streams``-th); ``why`` says what made it new."""
        with self._lock:
            self.streams = streams
            self.last_restart = why

    def refused(self, reason: str, detail: str) -> None:
        """A packet refused as a whole, for ``reason`` (one of REASONS)."""
        with self._lock:
            self.by_reason[reason] = self.by_reason.get(reason, 0) + 1
            self.last_error = detail

    def took(self, n: int, extra: dict[str, int] | None = None, now: float | None = None) -> None:
        """``n`` samples taken from one packet; ``extra`` counts samples left out or dropped."""
        now = time.monotonic() if now is None else now
        with self._lock:
            self.samples += n
            self.last_sample_time = now
            self._recent.append((now, n))
            if extra:
                self.dropped += extra.get("dropped", 0)
                for key in ("out_of_order", "duplicate"):
                    if key in extra:
                        self.by_reason[key] += extra[key]
            self._trim(now)

    def _trim(self, now: float) -> None:
        recent = self._recent
        while recent and recent[0][0] < now - RATE_WINDOW:
            recent.popleft()

    def snapshot(self, now: float | None = None) -> dict[str, Any]:
        """The counters as a plain dict (see the class docstring)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            self._trim(now)
            n_recent = sum(n for _, n in self._recent)
            silent = None if self.last_sample_time is None else max(0.0, now - self.last_sample_time)
            p_silent = None if self.last_packet_time is None else max(0.0, now - self.last_packet_time)
            malformed = self.by_reason["malformed"] + self.by_reason["wrong_joints"]
            return {
                "packets": self.packets,
                "samples": self.samples,
                "malformed": malformed,
                "out_of_order": self.by_reason["out_of_order"],
                "duplicate": self.by_reason["duplicate"],
                "dropped": self.dropped,
                "other_sender": self.by_reason["other_sender"],
                "streams": self.streams,
                "last_restart": self.last_restart,
                "packet_silent_s": p_silent,
                "by_reason": dict(self.by_reason),
                "rate_hz": n_recent / RATE_WINDOW,
                "silent_s": silent,
                "last_error": self.last_error,
            }
