"""Recording a live stream into the store, with candidate demonstrations found on the way.

A :class:`Recorder` is one recording in progress. Samples reach it through
:meth:`Recorder.add` (from the hub's processing thread); every
:data:`FLUSH_S` seconds :meth:`Recorder.flush` commits the new ones to the
store (:mod:`app.store.live`), so a crash loses less than a second, and then
leave memory (:meth:`Recorder.stop` reads them back from the store). Online
detection (:class:`~app.live.online.OnlineSegmenter`) starts once the sample
rate is known from the robot's time stamps (the first
:data:`RATE_SAMPLES` samples). :meth:`Recorder.stop` stores the recording
like an upload, with the kept candidates as its demonstrations.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from app.data.formats.bag import steady_rate
from app.data.formats.timeaxis import _nice_rate, _uniform  # the readers' rule for a uniform grid
from app.live.online import Candidate, OnlineSegmenter
from app.store import live as store_live

if TYPE_CHECKING:
    from app.data.recording import Recording
    from app.store.store import Store

__all__ = ["Recorder", "build_recording", "finish_live", "recover", "FLUSH_S", "RATE_SAMPLES"]

FloatArray = NDArray[np.float64]

#: seconds between two commits of new samples to the store (≤ 1 s lost on a crash)
FLUSH_S = 0.5
#: seconds between two returns of freed heap memory to the OS while recording (see :func:`release_memory`)
RELEASE_S = 30.0
from app.live.strip import RATE_SAMPLES  # the same rule as the strip's


class Recorder:
    """One live recording in progress.

    Memory stays bounded however long it runs: samples are kept only until
    they are committed to the store (every :data:`FLUSH_S` s), the online
    segmentation keeps a bounded window of speeds (the dashboard's strip is
    the hub's, :class:`~app.live.strip.SpeedStrip`); :meth:`stop` reads the
    samples back from the store.

    A new stream whose clock starts again (time not after the last sample:
    another sender, a replay from the start) begins a new *part*: the
    recording so far is stored with its demonstrations, and the rest goes into
    a new one named ``NAME (2)``, ``NAME (3)``, ... (:attr:`stored`).

    Parameters
    ----------
    store : Store
    joint_names : sequence of str
        Column names of the samples (the robot's joints).
    name : str
        The recording's name.
    segment : dict, optional
        Keyword arguments of :class:`~app.live.online.OnlineSegmenter`
        (``duration``, ``min_speed``, ``threshold``, ``min_gap``, ``smooth``,
        ``relative_speed``).
    """

    def __init__(self, store: Store, joint_names: Sequence[str], name: str, *,
                 segment: dict[str, float] | None = None, source: str = "live") -> None:
        self.store = store
        self.joint_names = tuple(joint_names)
        self.base_name = name
        self.source = source
        self.segment_options = dict(segment or {})
        self.started = time.monotonic()
        self._lock = threading.Lock()
        self.stored: list[tuple[int | None, int]] = []  # (recording id, demonstrations) of finished parts
        self._begin_part()

    def _begin_part(self) -> None:
        part = len(self.stored) + 1
        self.name = self.base_name if part == 1 else f"{self.base_name} ({part})"
        self.live_id = store_live.begin(self.store, name=self.name, joint_names=self.joint_names, source=self.source)
        self._pending_t: list[FloatArray] = []  # received, not yet in the store
        self._pending_q: list[FloatArray] = []
        self._head_t: list[FloatArray] = []  # the first RATE_SAMPLES times and rows (until the rate is known)
        self._head_q: list[FloatArray] = []
        self._n = 0  # samples received in this part
        self._flushed = 0
        self._last_t: float | None = None
        self.t0: float | None = None  # robot time of this part's first sample, s
        self._last_flush = time.monotonic()
        self._last_release = time.monotonic()
        self.segmenter: OnlineSegmenter | None = None
        self._windows_saved: list[tuple[int, int]] = []

    @property
    def n_samples(self) -> int:
        """Samples received so far (this part)."""
        return self._n

    @property
    def retained_samples(self) -> int:
        """Samples held in memory: not yet flushed, or waiting for the rate (bounded; for tests)."""
        with self._lock:
            return sum(x.size for x in self._pending_t) + sum(x.size for x in self._head_t)

    # -- samples in -----------------------------------------------------------------------
    def add(self, t: FloatArray, q: FloatArray) -> list[Candidate]:
        """Take samples ``t`` (m,) s, ``q`` (m, n) rad; returns new candidates."""
        if t.size == 0:
            return []
        if self._last_t is not None and t[0] <= self._last_t:
            self._next_part()
        with self._lock:
            self._pending_t.append(t)
            self._pending_q.append(q)
            self._n += t.size
            self._last_t = float(t[-1])
            if self.t0 is None:
                self.t0 = float(t[0])
            return self._detect(t, q)

    def _detect(self, t: FloatArray, q: FloatArray) -> list[Candidate]:
        """Online detection on new samples ``q`` (called under the lock)."""
        if self.segmenter is None:
            self._head_t.append(t)
            self._head_q.append(q)
            if self._n < RATE_SAMPLES:
                return []
            head_t = np.concatenate(self._head_t)
            rate = _nice_rate(1.0 / float(np.median(np.diff(head_t))))
            self.segmenter = OnlineSegmenter(rate, **self.segment_options)
            q = np.concatenate(self._head_q)  # everything so far
            self._head_t, self._head_q = [], []
        _, cands = self.segmenter.push(q)
        return cands

    def flush(self, force: bool = False) -> bool:
        """Commit the samples not yet stored, when :data:`FLUSH_S` has passed (or ``force``)."""
        now = time.monotonic()
        with self._lock:
            if not self._pending_t or (not force and now - self._last_flush < FLUSH_S):
                return False
            t, q = np.concatenate(self._pending_t), np.concatenate(self._pending_q)
            self._pending_t, self._pending_q = [], []
            self._flushed += t.size
            self._last_flush = now
            windows = self._kept()
        store_live.append(self.store, self.live_id, t, q)
        if windows != self._windows_saved:
            store_live.set_windows(self.store, self.live_id, windows)
            self._windows_saved = windows
        if now - self._last_release >= RELEASE_S:
            self._last_release = now
            release_memory()
        return True

    def _kept(self) -> list[tuple[int, int]]:
        """Kept candidate windows as received-sample indices ``[start, stop)``."""
        return [] if self.segmenter is None else self.segmenter.kept_windows(self._n)

    # -- what the dashboard shows ---------------------------------------------------------
    def window_time(self, index: int) -> float:
        """Robot time (s) of received sample ``index`` of this part (on the rate's grid)."""
        rate = self.segmenter.rate if self.segmenter is not None else 0.0
        return (self.t0 or 0.0) + (index / rate if rate else 0.0)

    def candidates(self) -> list[Candidate]:
        """The candidates so far (copies)."""
        return [] if self.segmenter is None else self.segmenter.snapshot()

    def discard(self, cand_id: int, discarded: bool = True) -> None:
        """Discard (or keep again) a candidate."""
        if self.segmenter is None:
            raise KeyError(cand_id)
        self.segmenter.discard(cand_id, discarded)

    # -- the end ----------------------------------------------------------------------------
    def _finish_part(self) -> tuple[int | None, int]:
        if self.segmenter is not None:
            with self._lock:
                self.segmenter.finish()
        self.flush(force=True)
        with self._lock:
            windows = self._kept()
        result = finish_live(self.store, self.live_id, self.joint_names, self.name, self.source, windows)
        self.stored.append(result)
        release_memory()  # the part was read back whole: give its pages back
        return result

    def _next_part(self) -> None:
        """The clock started again: store this part, begin the next."""
        self._finish_part()
        with self._lock:
            self._begin_part()

    def stop(self) -> tuple[int | None, int]:
        """Stop: store the recording and its kept candidates.

        Returns
        -------
        rec_id : int or None
            The stored recording, the last part's when the clock started
            again (None with fewer than 2 samples: nothing stored).
        n_demos : int
            Demonstrations stored with it (all parts; :attr:`stored` has each part's).
        """
        rec_id, _ = self._finish_part()
        return rec_id, sum(n for _, n in self.stored)


def release_memory() -> None:
    """Return freed heap memory to the OS (glibc's ``malloc_trim``; nothing elsewhere).

    The samples of a recording pass through many short-lived buffers (packets,
    chunks, the read-back on Stop); freed, they stay in the allocator's arenas
    and the server's resident memory keeps their high-water mark. Measured: three
    5-minute parts in a row, 151 → 161 → 186 MB after each Stop without, 147 MB
    after each with it.
    """
    global _malloc_trim
    if _malloc_trim is None:
        try:
            import ctypes
            import ctypes.util

            _malloc_trim = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _malloc_trim = False
    if _malloc_trim:
        _malloc_trim(0)


_malloc_trim: Any = None


def finish_live(store: Store, live_id: int, joint_names: Sequence[str], name: str, source: str,
                windows: Sequence[tuple[int, int]], notes: Sequence[str] = ()) -> tuple[int | None, int]:
    """Turn live recording ``live_id`` (its samples read back from the store) into a recording with
    demonstrations at ``windows`` (received-sample indices); returns (recording id or None, demonstrations)."""
    from dataclasses import replace

    t, q = store_live.samples(store, live_id)
    rec = build_recording(t, q, joint_names, name, source)
    if rec is None:
        store_live.abandon(store, live_id)
        return None, 0
    if notes:
        rec = replace(rec, notes=(*rec.notes, *notes))
    wins = _map_windows(t, rec, list(windows))
    return store_live.finish(store, live_id, rec, wins), len(wins)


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
        windows = list(info.sample_windows)
        if info.windows:  # an older server saved robot times: as received-sample indices
            t, _ = store_live.samples(store, info.id)
            for ta, tb in info.windows:
                a, b = int(np.searchsorted(t, ta)), int(np.searchsorted(t, tb, side="right"))
                if b - a >= 2:
                    windows.append((a, b))
        rec_id, _ = finish_live(store, info.id, info.joint_names, info.name, info.source, windows,
                                notes=("recovered after the server stopped while recording",))
        if rec_id is not None:
            out.append(rec_id)
    return out
