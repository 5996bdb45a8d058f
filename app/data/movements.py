"""The movement rule, shared by offline segmentation and live detection.

The rule works on the joint-space speed ``s = ‖q̇‖₂`` (rad/s), sample by
sample, so it runs the same on a whole recording (:mod:`app.data.segment`)
and on a stream fed in chunks of any size (:mod:`app.live.online`), with
equal results, in time linear in the number of samples:

1. **Hysteresis.** A movement begins where ``s`` first reaches ``min_speed``
   (the upper threshold); it lasts, through any dips, until ``s`` falls below
   ``threshold`` × the highest speed so far in the movement (the lower
   threshold, relative to the peak), then on down the slope to where ``s``
   stops falling (the rest level): that is its *offset* (exclusive).
   Its *onset* is found the same way backwards from where it began: the last
   sample below ``threshold`` × the peak, then on down to where ``s`` stops
   falling, never before the previous movement's offset.
2. **Minimum gap: one movement.** Movements whose peaks follow each other
   less than ``min_gap`` seconds apart are one movement with short stops
   inside (an out-and-back, a backswing and its swing: the speed touches zero
   where the direction turns): merged, from the first onset to the last
   offset, with the higher peak (:class:`MovementStream`). Their windows
   would overlap anyway, so they could not be two demonstrations; cutting
   one of them away would cut the movement.
3. **Relative speed.** A movement counts only when its peak reaches
   ``relative_speed`` (default a quarter) of the fastest movement's peak in
   the stream (so far, live): repetitions of one taught movement differ in
   speed by far less than that (the five WAM serves: 3.8-5.3 rad/s), while a
   slow repositioning between them, or a drift, is several times slower. Set
   it to 0 to keep every movement above ``min_speed``.
4. **Padding.** A movement is cut with a fixed-length window
   (:func:`window`): centred on the middle of [onset, offset], so the rest
   before and after it is shared equally; a movement longer than the window
   keeps its peak at least a tenth of the window from the edges; windows are
   shifted (not shrunk) to stay inside the stream.

The onset is searched back at most :data:`LOOKBACK_S` seconds before the
speed reached ``min_speed``, so detection on an endless stream keeps a
bounded window of speeds; offline segmentation runs the same code.

:class:`StreamingSpeed` computes ``s`` chunk by chunk with the same values as
:func:`app.data.segment.joint_speed` on the whole stream.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["MovementRule", "RawMovement", "MovementDetector", "MovementStream", "StreamingSpeed", "window",
           "speed_of", "detect", "LOOKBACK_S"]

FloatArray = NDArray[np.float64]

#: first block (samples) of the forward/backward scans; blocks double, so a
#: scan costs time proportional to the distance it travels
_BLOCK = 256
#: rows of q differentiated at a time by :func:`speed_of`
_SPEED_BLOCK = 1 << 16
#: how far (s) before the speed reached ``min_speed`` a movement's onset is searched: a minute of rest
#: level, far more than any movement's slow start, and what bounds the speeds live detection keeps
LOOKBACK_S = 60.0


@dataclass(frozen=True)
class MovementRule:
    """Parameters of the rule (see the module docstring).

    Attributes
    ----------
    min_speed : float
        Upper threshold, rad/s: a movement reaches at least this speed.
    threshold : float
        Lower threshold as a fraction of the movement's peak speed, in (0, 1).
    min_gap : float
        Peaks closer than this (s) belong to one movement (rule step 2).
    relative_speed : float
        Least peak, as a fraction of the fastest movement's, for a movement
        to count (rule step 3), in [0, 1].
    """

    min_speed: float = 0.5
    threshold: float = 0.03
    min_gap: float = 1.0
    relative_speed: float = 0.25

    def distance(self, rate: float) -> int:
        """``min_gap`` in samples at ``rate`` Hz (at least 1)."""
        return max(1, int(round(self.min_gap * rate)))

    def counts(self, movements: list[RawMovement]) -> list[bool]:
        """Which movements count under the relative speed (peak >= ``relative_speed`` × the fastest)."""
        if not movements:
            return []
        floor = self.relative_speed * max(m.peak_speed for m in movements)
        return [m.peak_speed >= floor for m in movements]


@dataclass(frozen=True)
class RawMovement:
    """A movement found by the rule (sample indices into the stream).

    Attributes
    ----------
    onset, offset : int
        Where it starts and stops (``offset`` exclusive).
    peak : int
        Sample of the highest speed (the first, if it repeats).
    peak_speed : float
        That speed, rad/s.
    """

    onset: int
    peak: int
    offset: int
    peak_speed: float


def window(m: RawMovement, width: int, n: int) -> tuple[int, int]:
    """The fixed-length window ``[start, stop)`` of a movement (rule step 3).

    Parameters
    ----------
    m : RawMovement
    width : int
        Window length in samples.
    n : int
        Samples in the stream (the window stays inside ``[0, n)`` when ``n >= width``).
    """
    start = int(round(0.5 * (m.onset + m.offset) - width / 2))
    if m.offset - m.onset > width:  # keep the peak inside, a tenth of the window from the edges
        margin = width // 10
        start = min(max(start, m.peak + margin - width + 1), m.peak - margin)
    start = int(np.clip(start, 0, max(0, n - width)))
    return start, start + width


class _Buffer:
    """A growable 1-D float buffer indexed by absolute sample number (amortised O(1) append)."""

    def __init__(self) -> None:
        self.data = np.empty(4096)
        self.base = 0  # absolute index of data[0]
        self.size = 0

    @property
    def end(self) -> int:
        return self.base + self.size

    def append(self, x: FloatArray) -> None:
        need = self.size + x.size
        if need > self.data.size:
            grown = np.empty(max(need, 2 * self.data.size))
            grown[: self.size] = self.data[: self.size]
            self.data = grown
        self.data[self.size : need] = x
        self.size = need

    def view(self, lo: int, hi: int) -> FloatArray:
        return self.data[lo - self.base : hi - self.base]

    def drop_before(self, index: int) -> None:
        k = index - self.base
        if k <= 0:
            return
        self.data[: self.size - k] = self.data[k : self.size].copy()
        self.size -= k
        self.base = index


@dataclass
class MovementDetector:
    """Runs the rule over a speed stream fed in chunks; yields each movement once it has ended.

    Parameters
    ----------
    rule : MovementRule
    rate : float
        Sample rate, Hz.

    Notes
    -----
    ``push`` returns the movements whose offset is known (the speed has
    stopped falling after dropping below the lower threshold); ``finish``
    ends a movement still going at the end of the stream there. Steps 2 and 3
    of the rule (merging, relative speed) are :class:`MovementStream`'s. The
    speeds kept are those the onset search can still reach: at most
    :data:`LOOKBACK_S` s before the current movement began, and the last
    few samples.
    """

    rule: MovementRule
    rate: float
    _s: _Buffer = field(default_factory=_Buffer, init=False)
    _mode: str = field(default="idle", init=False)
    _pos: int = field(default=0, init=False)  # next sample to look at
    _begin: int = field(default=0, init=False)  # where s first reached min_speed
    _runmax: float = field(default=0.0, init=False)
    _peak: int = field(default=0, init=False)
    _low: int = field(default=0, init=False)  # first sample below the lower threshold
    _floor: int = field(default=0, init=False)  # the previous movement's offset
    _pre: _Buffer | None = field(default=None, init=False)  # speeds the onset search of this movement may reach

    @property
    def lookback(self) -> int:
        """:data:`LOOKBACK_S` in samples."""
        return max(1, int(round(LOOKBACK_S * self.rate)))

    @property
    def kept_samples(self) -> int:
        """Speed samples held in memory (bounded on an endless stream; for tests)."""
        return self._s.size + (self._pre.size if self._pre is not None else 0)

    @property
    def earliest_next_peak(self) -> int:
        """No movement not yet returned can peak before this sample (where the current one began, or
        the first sample not yet looked at)."""
        return self._begin if self._mode != "idle" else self._pos

    @property
    def n_samples(self) -> int:
        """Speed samples pushed so far."""
        return self._s.end

    @property
    def moving(self) -> bool:
        """Whether a movement has begun and not yet ended."""
        return self._mode != "idle"

    def push(self, speed: FloatArray) -> list[RawMovement]:
        """Feed the next speed samples (rad/s); returns the movements that ended in them."""
        s = np.asarray(speed, dtype=float).ravel()
        self._s.append(s)
        out: list[RawMovement] = []
        while True:
            m = self._step(self._s.end)
            if m is None:
                break
            out.append(m)
        self._trim()
        return out

    def finish(self) -> list[RawMovement]:
        """End of the stream: a movement still going ends with it."""
        if self._mode == "idle":
            return []
        end = self._s.end
        if self._mode == "moving":
            self._extend_peak(self._pos, end)
        m = self._emit(end)
        self._mode, self._pos = "idle", end
        return [m]

    # -- the state machine: each call moves as far as the data allows -------------------
    def _step(self, end: int) -> RawMovement | None:
        r = self.rule
        buf = self._s
        if self._mode == "idle":
            i = _scan_forward(buf, self._pos, end, lambda b: b >= r.min_speed)
            if i is None:
                self._pos = end
                return None
            self._mode, self._begin, self._runmax, self._peak, self._pos = "moving", i, -np.inf, i, i
            lo = max(self._floor, buf.base, i - self.lookback)
            self._pre = _Buffer()
            self._pre.base = lo
            self._pre.append(buf.view(lo, i + 1))
        if self._mode == "moving":
            i = self._scan_moving(end)
            if i is None:
                return None
            self._mode, self._low, self._pos = "falling", i, i
        if self._mode == "falling":
            # first sample i >= low (i > floor) with s[i] >= s[i - 1]: the speed stopped falling
            lo = max(self._pos, self._low, buf.base + 1)
            i = _scan_forward(buf, lo, end, None, rising_from=True)
            if i is None:
                self._pos = end
                return None
            m = self._emit(i)
            self._mode, self._pos, self._floor = "idle", i, i
            return m
        return None  # pragma: no cover

    def _scan_moving(self, end: int) -> int | None:
        """First sample below threshold × the running peak, from ``_pos``; updates the peak."""
        i, block = self._pos, _BLOCK
        thr = self.rule.threshold
        while i < end:
            j = min(end, i + block)
            seg = self._s.view(i, j)
            rm = np.maximum(np.maximum.accumulate(seg), self._runmax)
            below = seg < thr * rm
            if below.any():
                k = int(np.argmax(below))
                self._extend_peak(i, i + k)
                return i + k
            self._extend_peak(i, j)
            i, block = j, 2 * block
        self._pos = end
        return None

    def _extend_peak(self, lo: int, hi: int) -> None:
        if hi <= lo:
            return
        seg = self._s.view(lo, hi)
        k = int(np.argmax(seg))
        if seg[k] > self._runmax:
            self._runmax, self._peak = float(seg[k]), lo + k

    def _emit(self, offset: int) -> RawMovement:
        """The movement that ends at ``offset``: find its onset backwards from where it began."""
        level = self.rule.threshold * self._runmax
        pre = self._pre
        assert pre is not None
        floor = max(self._floor, pre.base)
        j = _scan_backward(pre, floor, self._begin, lambda b: b < level)
        onset0 = floor if j is None else j + 1
        # on down the slope: the last k < onset0 with s[k + 1] <= s[k]; onset = k + 1
        k = _scan_backward(pre, floor, onset0, None, falling_to=True)
        onset = floor if k is None else k + 1
        self._pre = None
        return RawMovement(onset=int(onset), peak=int(self._peak), offset=int(offset), peak_speed=self._runmax)

    def _trim(self) -> None:
        """Forget speed samples no later search can reach (amortised: in large steps)."""
        keep = max(self._floor, self._pos - self.lookback) if self._mode == "idle" else self._pos - 1
        if keep - self._s.base > max(4096, self._s.size // 2):
            self._s.drop_before(keep)


class MovementStream:
    """The whole rule on a speed stream fed in chunks: detection, merging (step 2), relative speed (step 3).

    Offline segmentation feeds the whole stream at once, live detection feeds
    it as it arrives: the same code, so both find the same movements.

    Parameters
    ----------
    rule : MovementRule
    rate : float
        Sample rate, Hz.

    Attributes
    ----------
    movements : list of RawMovement
        The movements final so far (merged), in time order; which of them
        count is :meth:`counted` (step 3 depends on the fastest so far).
    """

    def __init__(self, rule: MovementRule, rate: float) -> None:
        self.rule = rule
        self.rate = float(rate)
        self.detector = MovementDetector(rule, self.rate)
        self.movements: list[RawMovement] = []
        self._group: list[RawMovement] = []
        self._distance = rule.distance(self.rate)

    def push(self, speed: FloatArray) -> list[RawMovement]:
        """Feed speeds (rad/s); returns the movements that became final.

        A movement is final once no later one can peak within ``min_gap`` of
        its last peak (it could still merge until then).
        """
        return self._take(self.detector.push(speed), final=False)

    def finish(self) -> list[RawMovement]:
        """End of the stream: every movement is final."""
        return self._take(self.detector.finish(), final=True)

    def counted(self) -> list[bool]:
        """For each of :attr:`movements`, whether it counts (relative speed, over those so far)."""
        return self.rule.counts(self.movements)

    def _take(self, raw: list[RawMovement], *, final: bool) -> list[RawMovement]:
        out: list[RawMovement] = []
        for m in raw:
            if self._group and m.peak - self._group[-1].peak >= self._distance:
                out.append(self._close())
            self._group.append(m)
        if self._group and (final or self.detector.earliest_next_peak - self._group[-1].peak >= self._distance):
            out.append(self._close())
        return out

    def _close(self) -> RawMovement:
        g, self._group = self._group, []
        top = max(g, key=lambda m: (m.peak_speed, -m.peak))  # the highest, the first of equal ones
        merged = RawMovement(onset=g[0].onset, peak=top.peak, offset=g[-1].offset, peak_speed=top.peak_speed)
        self.movements.append(merged)
        return merged


def detect(speed: FloatArray, rule: MovementRule, rate: float) -> list[RawMovement]:
    """The rule over a whole speed stream (rad/s) at ``rate`` Hz: the movements that count, in time order."""
    ms = MovementStream(rule, rate)
    ms.push(speed)
    ms.finish()
    return [m for m, k in zip(ms.movements, ms.counted(), strict=True) if k]


def _scan_forward(buf: _Buffer, lo: int, hi: int, test, *, rising_from: bool = False) -> int | None:  # type: ignore[no-untyped-def]
    """First index in [lo, hi) where ``test(block)`` holds (or, with ``rising_from``, s[i] >= s[i-1])."""
    i, block = lo, _BLOCK
    while i < hi:
        j = min(hi, i + block)
        if rising_from:
            seg = buf.view(i - 1, j)
            mask = seg[1:] >= seg[:-1]
        else:
            mask = test(buf.view(i, j))
        if mask.any():
            return i + int(np.argmax(mask))
        i, block = j, 2 * block
    return None


def _scan_backward(buf: _Buffer, lo: int, hi: int, test, *, falling_to: bool = False) -> int | None:  # type: ignore[no-untyped-def]
    """Last index k in [lo, hi) where ``test(block)`` holds (or, with ``falling_to``, s[k+1] <= s[k])."""
    j, block = hi, _BLOCK
    while j > lo:
        i = max(lo, j - block)
        if falling_to:
            seg = buf.view(i, j + 1)
            mask = seg[1:] <= seg[:-1] if seg.size > 1 else np.zeros(0, dtype=bool)
            mask = mask[: j - i]
        else:
            mask = test(buf.view(i, j))
        if mask.any():
            return i + int(mask.size - 1 - np.argmax(mask[::-1]))
        j, block = i, 2 * block
    return None


def speed_of(q: FloatArray, rate: float, smooth: float = 0.05) -> FloatArray:
    """Joint-space speed ``‖q̇‖₂`` (rad/s) of ``q`` (N, n) sampled at ``rate`` Hz.

    A quadratic Savitzky-Golay derivative over ``smooth`` seconds (odd
    window, at least 5 samples), or central differences when ``smooth`` is 0
    or the stream is shorter than the window.
    """
    from scipy.signal import savgol_filter  # lazy: scipy.signal takes a second to import

    q = np.asarray(q, dtype=float)
    n = q.shape[0]
    dt = 1.0 / float(rate)
    if n < 2:
        return np.zeros(n)
    w = _sg_window(smooth, dt)
    if not (w and n >= w):
        v = np.gradient(q, dt, axis=0)
        return np.sqrt(np.einsum("ij,ij->i", v, v))
    # In blocks of _SPEED_BLOCK rows, each with half a window of neighbours on either side: the
    # derivative never exists for the whole stream at once (a session's q in memory, not twice), and
    # each sample's value is the whole stream's (the same window, the same arithmetic).
    h = w // 2
    edges = list(range(0, n, _SPEED_BLOCK))
    if len(edges) > 1 and n - edges[-1] < w:
        edges.pop()  # a last block shorter than a window joins the one before
    edges.append(n)
    out = np.empty(n)
    for lo, hi in zip(edges[:-1], edges[1:]):
        a, b = max(0, lo - h), min(n, hi + h)
        v = savgol_filter(q[a:b], w, 2, deriv=1, delta=dt, axis=0, mode="interp")[lo - a : hi - a]
        out[lo:hi] = np.sqrt(np.einsum("ij,ij->i", v, v))
    return out


def _sg_window(smooth: float, dt: float) -> int:
    """Savitzky-Golay window (odd samples) for ``smooth`` seconds, 0 for plain differences."""
    w = int(round(smooth / dt)) | 1
    return w if smooth > 0 and w >= 5 else 0


class StreamingSpeed:
    """:func:`speed_of` computed chunk by chunk, with the same values.

    Each sample's speed is known once half a window of later samples has
    arrived (``lag`` samples, 25 ms at the defaults); :meth:`finish` gives
    the last ones.

    Parameters
    ----------
    rate : float
        Sample rate, Hz.
    smooth : float, default 0.05
        As for :func:`speed_of`.
    """

    def __init__(self, rate: float, smooth: float = 0.05) -> None:
        self.rate = float(rate)
        self.smooth = float(smooth)
        self.window = _sg_window(smooth, 1.0 / self.rate)
        self.lag = self.window // 2 if self.window else 1
        self._q: FloatArray | None = None  # samples from (emitted - lag) on
        self._q_base = 0  # absolute index of _q[0]
        self.emitted = 0  # speed samples returned so far
        self.total = 0  # q samples pushed so far

    def push(self, q: FloatArray) -> FloatArray:
        """Add samples ``q`` (m, n), rad; returns the speeds now known (in order, continuing the last)."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[0] == 0:
            return np.zeros(0)
        self._q = q.copy() if self._q is None else np.concatenate([self._q, q])
        self.total += q.shape[0]
        first = max(self.window, 3)
        if self.total < first:
            return np.zeros(0)
        return self._emit(self.total - self.lag)

    def finish(self) -> FloatArray:
        """The speeds of the last samples (the end of the stream)."""
        if self._q is None or self.emitted >= self.total:
            return np.zeros(0)
        if self.emitted == 0:  # never reached one window: the whole stream at once
            out = speed_of(self._q, self.rate, self.smooth)
            self.emitted = self.total
            return out
        return self._emit(self.total, final=True)

    def _emit(self, upto: int, final: bool = False) -> FloatArray:
        assert self._q is not None
        if upto <= self.emitted:
            return np.zeros(0)
        s = speed_of(self._q, self.rate, self.smooth)  # interior values equal the whole stream's
        out = s[self.emitted - self._q_base : upto - self._q_base]
        self.emitted = upto
        keep_from = max(0, self.emitted - self.lag - (self.window or 2))
        if keep_from > self._q_base:
            self._q = self._q[keep_from - self._q_base :]
            self._q_base = keep_from
        return out.copy() if not final else out
