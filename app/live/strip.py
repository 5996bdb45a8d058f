"""The joint-speed strip of the live stream: the last few seconds of ‖q̇‖, whether recording or not.

:class:`SpeedStrip` is fed every sample the hub takes (in its processing
thread) and keeps a bounded window (:data:`STRIP_S` s) of joint speed against
the robot's clock, computed with the segmentation's own
:class:`~app.data.movements.StreamingSpeed`. The rate is taken from the first
:data:`RATE_SAMPLES` time stamps of each stream; a clock that starts again (a
new stream) starts the strip again.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np
from numpy.typing import NDArray

from app.data.formats.timeaxis import _nice_rate  # the readers' rule for a sample rate
from app.data.movements import StreamingSpeed

__all__ = ["SpeedStrip", "STRIP_S", "RATE_SAMPLES"]

FloatArray = NDArray[np.float64]

#: seconds of joint speed kept for the dashboard's strip
STRIP_S = 20.0
#: samples after which the sample rate is taken from the robot's time stamps
RATE_SAMPLES = 25


class SpeedStrip:
    """The last ``seconds`` of joint speed of a stream (thread-safe, bounded memory).

    Parameters
    ----------
    seconds : float, default STRIP_S
    smooth : float, default 0.05
        Differentiation window, s (as for segmentation).
    """

    def __init__(self, seconds: float = STRIP_S, smooth: float = 0.05) -> None:
        self.seconds = float(seconds)
        self.smooth = float(smooth)
        self._lock = threading.Lock()
        self._reset()

    def _reset(self) -> None:
        self.rate = 0.0
        self._speed: StreamingSpeed | None = None
        self._head_t: list[FloatArray] = []
        self._head_q: list[FloatArray] = []
        self._t_wait: deque[float] = deque()  # times of samples whose speed is not known yet
        self._t: deque[FloatArray] = deque()  # times of the speeds kept
        self._s: deque[FloatArray] = deque()
        self._n = 0
        self._last_t: float | None = None

    @property
    def size(self) -> int:
        """Speed samples kept (bounded by ``seconds`` × rate plus one chunk)."""
        with self._lock:
            return self._n

    def push(self, t: FloatArray, q: FloatArray) -> None:
        """Add samples ``t`` (m,) s and ``q`` (m, n) rad (in time order; a clock that goes back restarts)."""
        if t.size == 0:
            return
        with self._lock:
            if self._last_t is not None and t[0] <= self._last_t:
                self._reset()
            self._last_t = float(t[-1])
            if self._speed is None:
                self._head_t.append(t)
                self._head_q.append(q)
                tt = np.concatenate(self._head_t)
                if tt.size < RATE_SAMPLES:
                    return
                self.rate = _nice_rate(1.0 / float(np.median(np.diff(tt))))
                self._speed = StreamingSpeed(self.rate, self.smooth)
                t, q = tt, np.concatenate(self._head_q)
                self._head_t, self._head_q = [], []
            self._t_wait.extend(t.tolist())
            s = self._speed.push(q)
            if s.size:
                ts = np.array([self._t_wait.popleft() for _ in range(s.size)])
                self._t.append(ts)
                self._s.append(s)
                self._n += s.size
                while self._t and self._t[-1][-1] - self._t[0][-1] > self.seconds:
                    self._n -= self._t.popleft().size
                    self._s.popleft()

    def data(self) -> tuple[FloatArray, FloatArray]:
        """(robot time s, speed rad/s) of the kept window, oldest first (empty before the rate is known)."""
        with self._lock:
            if not self._t:
                return np.zeros(0), np.zeros(0)
            t, s = np.concatenate(self._t), np.concatenate(self._s)
        keep = t >= t[-1] - self.seconds
        return t[keep], s[keep]
