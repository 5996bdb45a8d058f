"""Movement detection on a live stream, with the offline segmentation's rule.

:class:`OnlineSegmenter` takes joint samples as they arrive, computes the
joint speed with :class:`~app.data.movements.StreamingSpeed` and runs the
:class:`~app.data.movements.MovementDetector` of offline segmentation: the
same code (:class:`~app.data.movements.MovementStream`), so the movements
found live are the movements :func:`app.data.segment.find_movements` finds
in the finished recording. A movement becomes a :class:`Candidate` once it
is final: no later movement can peak within ``min_gap`` of it (they would be
one movement), at most ``min_gap`` after its peak. The relative-speed step
may later set a candidate aside when a movement several times faster
follows; it is then marked ``superseded``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.data.movements import MovementRule, MovementStream, RawMovement, StreamingSpeed, window

__all__ = ["Candidate", "OnlineSegmenter"]

FloatArray = NDArray[np.float64]


@dataclass
class Candidate:
    """A movement detected live: a candidate demonstration.

    Attributes
    ----------
    id : int
        1, 2, … in detection order.
    movement : RawMovement
        Onset, peak, offset (sample indices into the recording) and peak speed.
    start, stop : int
        Its fixed-length window (sample indices, ``stop`` exclusive); the
        stop may still lie ahead of the samples received.
    discarded : bool
        Discarded by the user.
    superseded : bool
        Set aside by the relative-speed rule: slower than ``relative_speed``
        × the fastest movement so far.
    """

    id: int
    movement: RawMovement
    start: int
    stop: int
    discarded: bool = False
    superseded: bool = False

    @property
    def kept(self) -> bool:
        """Whether it becomes a demonstration on Stop."""
        return not (self.discarded or self.superseded)


class OnlineSegmenter:
    """Online movement detection (thread-safe).

    Parameters
    ----------
    rate : float
        Sample rate, Hz.
    duration : float, default 1.0
        Window length, s (as ``lsdp segment --duration``).
    min_speed, threshold, smooth : float
        As for :func:`app.data.segment.segment`.
    min_gap : float, optional
        Default ``duration``.
    relative_speed : float, default 0.25
        As for :func:`app.data.segment.segment`.
    """

    def __init__(self, rate: float, *, duration: float = 1.0, min_speed: float = 0.5, threshold: float = 0.03,
                 min_gap: float | None = None, smooth: float = 0.05, relative_speed: float = 0.25) -> None:
        self.rate = float(rate)
        self.width = max(1, int(round(duration * self.rate)))
        self.rule = MovementRule(min_speed=min_speed, threshold=threshold,
                                 min_gap=duration if min_gap is None else min_gap, relative_speed=relative_speed)
        self._speed = StreamingSpeed(self.rate, smooth)
        self._stream = MovementStream(self.rule, self.rate)
        self._lock = threading.Lock()
        self.candidates: list[Candidate] = []
        self.n_samples = 0

    def push(self, q: FloatArray) -> tuple[FloatArray, list[Candidate]]:
        """Add samples ``q`` (m, n) rad; returns (the speeds now known, rad/s; the new candidates)."""
        with self._lock:
            self.n_samples += int(np.asarray(q).shape[0])
            s = self._speed.push(q)
            return s, self._add(self._stream.push(s)) if s.size else []

    def finish(self) -> list[Candidate]:
        """End of the stream (Stop recording): the last speeds, a movement still going ends here."""
        with self._lock:
            s = self._speed.finish()
            raw = self._stream.push(s) if s.size else []
            return self._add(raw + self._stream.finish())

    def discard(self, cand_id: int, discarded: bool = True) -> None:
        """Discard (or keep again) candidate ``cand_id``; KeyError when there is none."""
        with self._lock:
            for c in self.candidates:
                if c.id == cand_id:
                    c.discarded = discarded
                    return
        raise KeyError(cand_id)

    def kept_windows(self, n: int | None = None) -> list[tuple[int, int]]:
        """The kept candidates' windows, clipped into a recording of ``n`` samples (default: received)."""
        with self._lock:
            total = self.n_samples if n is None else n
            return [window(c.movement, self.width, total) for c in self.candidates if c.kept]

    def snapshot(self) -> list[Candidate]:
        """A copy of the candidates, for display."""
        with self._lock:
            return [Candidate(c.id, c.movement, c.start, c.stop, c.discarded, c.superseded)
                    for c in self.candidates]

    def _add(self, raw: list[RawMovement]) -> list[Candidate]:
        new = []
        for m in raw:
            start, stop = window(m, self.width, max(self.n_samples, m.offset + self.width))
            c = Candidate(len(self.candidates) + 1, m, start, stop)
            self.candidates.append(c)
            new.append(c)
        if new:
            keep = self.rule.counts([c.movement for c in self.candidates])
            for c, k in zip(self.candidates, keep, strict=True):
                c.superseded = not k
        return [c for c in new if not c.superseded]
