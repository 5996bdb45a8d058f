"""Recording a live stream into the store, with candidate demonstrations found on the way.

A :class:`Recorder` is one recording in progress. Samples reach it through
:meth:`Recorder.add` (from the hub's processing thread); every
:data:`FLUSH_S` seconds :meth:`Recorder.flush` commits the new ones to the
store (:mod:`app.store.live`), so a crash loses less than a second. Online
detection (:class:`~app.live.online.OnlineSegmenter`) starts once the sample
rate is known from the robot's time stamps (the first
:data:`RATE_SAMPLES` samples). :meth:`Recorder.stop` stores the recording
like an upload, with the kept candidates as its demonstrations.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from app.data.formats.bag import steady_rate
from app.data.formats.timeaxis import _nice_rate, _uniform  # the readers' rule for a uniform grid
from app.live.online import Candidate, OnlineSegmenter
from app.store import live as store_live

if TYPE_CHECKING:
    from app.data.recording import Recording
    from app.store.store import Store

__all__ = ["Recorder", "build_recording", "recover", "FLUSH_S", "RATE_SAMPLES"]

FloatArray = NDArray[np.float64]

#: seconds between two commits of new samples to the store (≤ 1 s lost on a crash)
FLUSH_S = 0.5
#: samples after which the sample rate is taken from the robot's time stamps
RATE_SAMPLES = 25
#: seconds of joint speed kept for the dashboard's strip
STRIP_S = 20.0


class Recorder:
    """One live recording in progress.

    Parameters
    ----------
    store : Store
    joint_names : sequence of str
        Column names of the samples (the robot's joints).
    name : str
        The recording's name.
    segment : dict, optional
        Keyword arguments of :class:`~app.live.online.OnlineSegmenter`
        (``duration``, ``min_speed``, ``threshold``, ``min_gap``, ``smooth``).
    """

    def __init__(self, store: Store, joint_names: Sequence[str], name: str, *,
                 segment: dict[str, float] | None = None, source: str = "live") -> None:
        self.store = store
        self.joint_names = tuple(joint_names)
        self.name = name
        self.source = source
        self.segment_options = dict(segment or {})
        self.live_id = store_live.begin(store, name=name, joint_names=self.joint_names, source=source)
        self.started = time.monotonic()
        self._lock = threading.Lock()
        self._t = _Rows(0)  # everything received
        self._q = _Rows(len(self.joint_names))
        self._flushed = 0  # samples already in the store
        self._last_flush = time.monotonic()
        self.segmenter: OnlineSegmenter | None = None
        self._speed: list[FloatArray] = []
        self._speed_len = 0
        self._windows_saved: list[tuple[float, float]] = []

    @property
    def n_samples(self) -> int:
        """Samples received so far."""
        return self._t.size

    # -- samples in -----------------------------------------------------------------------
    def add(self, t: FloatArray, q: FloatArray) -> list[Candidate]:
        """Take samples ``t`` (m,) s, ``q`` (m, n) rad; returns new candidates."""
        if t.size == 0:
            return []
        with self._lock:
            self._t.append(t)
            self._q.append(q)
            return self._detect(q)

    def _detect(self, q: FloatArray) -> list[Candidate]:
        """Online detection on new samples ``q`` (called under the lock, after they are kept)."""
        if self.segmenter is None:
            if self._t.size < RATE_SAMPLES:
                return []
            rate = _nice_rate(1.0 / float(np.median(np.diff(self._t.view()))))
            self.segmenter = OnlineSegmenter(rate, **self.segment_options)
            q = self._q.view()  # everything so far
        speed, cands = self.segmenter.push(q)
        if speed.size:
            self._speed.append(speed)
            self._speed_len += speed.size
            self._trim_strip()
        return cands

    def _trim_strip(self) -> None:
        assert self.segmenter is not None
        limit = int(STRIP_S * self.segmenter.rate)
        while self._speed and self._speed_len - self._speed[0].size >= limit:
            self._speed_len -= self._speed.pop(0).size

    def flush(self, force: bool = False) -> bool:
        """Commit the samples not yet stored, when :data:`FLUSH_S` has passed (or ``force``)."""
        now = time.monotonic()
        with self._lock:
            end = self._t.size
            if end == self._flushed or (not force and now - self._last_flush < FLUSH_S):
                return False
            t = self._t.view()[self._flushed:end].copy()
            q = self._q.view()[self._flushed:end].copy()
            self._flushed = end
            self._last_flush = now
            windows = self._kept_times()
        store_live.append(self.store, self.live_id, t, q)
        if windows != self._windows_saved:
            store_live.set_windows(self.store, self.live_id, windows)
            self._windows_saved = windows
        return True

    def _kept_times(self) -> list[tuple[float, float]]:
        """Kept candidate windows as robot times (s) of their first and last sample."""
        if self.segmenter is None:
            return []
        t = self._t.view()
        return [(float(t[a]), float(t[b - 1])) for a, b in self.segmenter.kept_windows(t.size) if a < b <= t.size]

    # -- what the dashboard shows ---------------------------------------------------------
    def strip(self) -> tuple[FloatArray, FloatArray]:
        """The last :data:`STRIP_S` s of joint speed: (t s since the start, speed rad/s)."""
        with self._lock:
            if not self._speed or self.segmenter is None:
                return np.zeros(0), np.zeros(0)
            s = np.concatenate(self._speed)
            end = self.segmenter._speed.emitted  # noqa: SLF001 - samples with a known speed
            idx = np.arange(end - s.size, end)
            return idx / self.segmenter.rate, s

    def candidates(self) -> list[Candidate]:
        """The candidates so far (copies)."""
        return [] if self.segmenter is None else self.segmenter.snapshot()

    def discard(self, cand_id: int, discarded: bool = True) -> None:
        """Discard (or keep again) a candidate."""
        if self.segmenter is None:
            raise KeyError(cand_id)
        self.segmenter.discard(cand_id, discarded)

    # -- the end ----------------------------------------------------------------------------
    def stop(self) -> tuple[int | None, int]:
        """Stop: store the recording and its kept candidates.

        Returns
        -------
        rec_id : int or None
            The stored recording (None with fewer than 2 samples: nothing stored).
        n_demos : int
            Demonstrations stored with it.
        """
        if self.segmenter is not None:
            self.segmenter.finish()
        self.flush(force=True)
        with self._lock:
            t, q = self._t.view(), self._q.view()
            windows = self.segmenter.kept_windows(t.size) if self.segmenter is not None else []
        rec = build_recording(t, q, self.joint_names, self.name, self.source)
        wins = _map_windows(t, rec, windows) if rec is not None else []
        rec_id = store_live.finish(self.store, self.live_id, rec, wins)
        return rec_id, len(wins)


class _Rows:
    """A growable array of rows (amortised O(1) append by doubling)."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.data = np.empty((1024, width) if width else 1024)
        self.size = 0

    def append(self, x: FloatArray) -> None:
        need = self.size + x.shape[0]
        if need > self.data.shape[0]:
            grown = np.empty((max(need, 2 * self.data.shape[0]),) + self.data.shape[1:])
            grown[: self.size] = self.data[: self.size]
            self.data = grown
        self.data[self.size : need] = x
        self.size = need

    def view(self) -> FloatArray:
        return self.data[: self.size]


def _map_windows(t: FloatArray, rec: Recording, windows: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Windows in received-sample indices as indices of the (uniform) stored recording."""
    n = rec.n_samples
    out = []
    for a, b in windows:
        width = b - a
        start = int(round((t[a] - rec.t[0]) * rec.sample_rate)) if a < t.size else n - width
        start = min(max(0, start), max(0, n - width))
        stop = min(n, start + width)
        if stop - start >= 2:
            out.append((start, stop))
    return out


def build_recording(t: FloatArray, q: FloatArray, joint_names: Sequence[str], name: str,
                    source: str = "live") -> Recording | None:
    """The samples received as a :class:`Recording` on a uniform grid (None below 2 samples).

    Time stamps within 0.1 % of uniform keep their values' grid exactly; gaps
    (lost packets) or jitter are resampled by linear interpolation at the
    median rate, and the recording's notes say so.
    """
    from app.data.recording import Recording

    if t.size < 2:
        return None
    t = np.asarray(t, dtype=float)
    rel = t - t[0]
    tt, qq, notes, rate = _uniform(name, rel, np.asarray(q, dtype=float), steady_rate(rel))
    return Recording(t=tt + t[0], q=np.ascontiguousarray(qq), joint_names=tuple(joint_names), sample_rate=float(rate),
                     source=source, name=name, notes=tuple(notes))


def recover(store: Store) -> list[int]:
    """Store what interrupted live recordings left (after a crash or ``kill -9``); returns recording ids.

    The kept candidate windows saved at the last flush become demonstrations;
    the notes say the recording was recovered.
    """
    out = []
    for info in store_live.pending(store):
        t, q = store_live.samples(store, info.id)
        rec = build_recording(t, q, info.joint_names, info.name, info.source)
        if rec is not None:
            from dataclasses import replace

            rec = replace(rec, notes=(*rec.notes, "recovered after the server stopped while recording"))
            width_windows = []
            for ta, tb in info.windows:
                a = int(round((ta - rec.t[0]) * rec.sample_rate))
                b = int(round((tb - rec.t[0]) * rec.sample_rate)) + 1
                a, b = max(0, a), min(rec.n_samples, b)
                if b - a >= 2:
                    width_windows.append((a, b))
            rec_id = store_live.finish(store, info.id, rec, width_windows)
            if rec_id is not None:
                out.append(rec_id)
        else:
            store_live.abandon(store, info.id)
    return out
