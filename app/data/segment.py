"""Find the fastest movements in a continuous stream and window them.

The joint-space speed ``s(t) = ‖q̇(t)‖₂`` (rad/s) is computed with a
Savitzky-Golay derivative (:func:`joint_speed`). A *movement* is a peak of
``s`` (``scipy.signal.find_peaks``) that is at least ``min_speed`` high and
prominent, at least ``min_gap`` seconds from any higher peak; it *starts* and
*stops* where ``s``, followed outward from the peak, has fallen below
``threshold`` times the peak's height and then stops falling (the rest level). :func:`find_movements` returns the ``d`` highest movements that do not
overlap, and :func:`segment` cuts each to a fixed ``duration``:

* the window is centred on the middle of [start, stop], so when the
  movement fits, the rest before and after it is shared equally;
* when the movement is longer than the window, the window is then shifted
  just enough to keep the peak at least a tenth of the window from its edges.

Windows are shifted (not shrunk) to stay inside the recording. Everything is
deterministic: equal input gives equal windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.data.recording import Demonstration, Recording

__all__ = ["SegmentationError", "Movement", "joint_speed", "find_movements", "segment", "cut"]

FloatArray = NDArray[np.float64]


class SegmentationError(ValueError):
    """The stream does not hold the movements asked for."""


@dataclass(frozen=True)
class Movement:
    """One detected movement and its window (sample indices into the recording).

    Attributes
    ----------
    peak : int
        Sample of the peak speed.
    peak_speed : float
        Joint-space speed at the peak, rad/s.
    onset, offset : int
        Where the motion starts and stops (``offset`` exclusive).
    start, stop : int
        The fixed-duration window (``stop`` exclusive).
    """

    peak: int
    peak_speed: float
    onset: int
    offset: int
    start: int
    stop: int


def joint_speed(recording: Recording, *, smooth: float = 0.05) -> FloatArray:
    """Joint-space speed ``‖q̇‖₂`` of a recording, for segmentation and its preview.

    Parameters
    ----------
    recording : Recording
        ``q`` (N, n) in rad on a uniform grid at ``sample_rate`` Hz.
    smooth : float, default 0.05
        Length (s) of the Savitzky-Golay window (quadratic) used to
        differentiate; it suppresses encoder noise and print quantisation.
        0 uses plain central differences.

    Returns
    -------
    ndarray, shape (N,)
        Speed in rad/s.
    """
    from scipy.signal import savgol_filter  # lazy: scipy.signal takes a second to import

    q = np.asarray(recording.q, dtype=float)
    n = q.shape[0]
    dt = 1.0 / float(recording.sample_rate)
    if n < 2:
        return np.zeros(n)
    window = int(round(smooth / dt)) | 1  # odd
    if smooth > 0 and window >= 5 and n >= window:
        v = savgol_filter(q, window, 2, deriv=1, delta=dt, axis=0, mode="interp")
    else:
        v = np.gradient(q, dt, axis=0)
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def find_movements(
    recording: Recording,
    d: int,
    *,
    duration: float = 1.0,
    min_gap: float | None = None,
    min_speed: float = 0.5,
    threshold: float = 0.03,
    smooth: float = 0.05,
    speed: FloatArray | None = None,
) -> list[Movement]:
    """Detect the ``d`` fastest movements of a stream; see :func:`segment` for the parameters.

    Returns
    -------
    list of Movement
        In time order.

    Raises
    ------
    SegmentationError
        When fewer than ``d`` movements exist, or the recording is shorter
        than ``duration``.
    """
    from scipy.signal import find_peaks

    _check_args(recording, d, duration, min_gap, min_speed, threshold)
    rate = float(recording.sample_rate)
    n = recording.n_samples
    width = int(round(duration * rate))
    if width > n:
        raise SegmentationError(
            f"{_name(recording)}: {recording.duration:.3g} s long, shorter than the {duration:g} s window"
        )
    gap = duration if min_gap is None else min_gap
    s = joint_speed(recording, smooth=smooth) if speed is None else np.asarray(speed, dtype=float)
    if s.shape != (n,):
        raise ValueError(f"speed has shape {s.shape}; expected ({n},)")
    peaks, props = find_peaks(
        s, height=min_speed, prominence=min_speed, distance=max(1, int(round(gap * rate)))
    )
    order = peaks[np.argsort(-props["peak_heights"], kind="stable")]
    chosen: list[Movement] = []
    for p in order:
        if len(chosen) == d:
            break
        level = threshold * s[p]
        below_left = np.flatnonzero(s[:p] < level)
        below_right = np.flatnonzero(s[p + 1 :] < level)
        onset = int(below_left[-1]) + 1 if below_left.size else 0
        offset = int(p + 1 + below_right[0]) if below_right.size else n
        # walk on down the slope to where the speed stops falling: the rest level
        up = np.flatnonzero(np.diff(s[: onset + 1]) <= 0)
        onset = int(up[-1]) + 1 if up.size else 0
        down = np.flatnonzero(np.diff(s[offset - 1 :]) >= 0)
        offset = int(offset + down[0]) if down.size else n
        if any(onset < m.offset and m.onset < offset for m in chosen):
            continue  # a lower peak of a movement already taken
        start = int(round(0.5 * (onset + offset) - width / 2))
        if offset - onset > width:  # keep the peak inside, a tenth of the window from the edges
            margin = width // 10
            start = min(max(start, p + margin - width + 1), p - margin)
        start = int(np.clip(start, 0, n - width))
        chosen.append(Movement(int(p), float(s[p]), onset, offset, start, start + width))
    if len(chosen) < d:
        raise SegmentationError(
            f"{_name(recording)}: found {len(chosen)} movement{'s' if len(chosen) != 1 else ''} faster than "
            f"{min_speed:g} rad/s at least {gap:g} s apart, asked for {d}; lower min_speed or min_gap, "
            "or ask for fewer"
        )
    return sorted(chosen, key=lambda m: m.peak)


def segment(
    recording: Recording,
    d: int,
    *,
    duration: float = 1.0,
    min_gap: float | None = None,
    min_speed: float = 0.5,
    threshold: float = 0.03,
    smooth: float = 0.05,
    recording_id: int | None = None,
) -> list[Demonstration]:
    """Cut the ``d`` fastest movements of a stream into fixed-length demonstrations.

    Parameters
    ----------
    recording : Recording
        A continuous stream, ``q`` (N, n) rad at ``sample_rate`` Hz.
    d : int
        Number of movements wanted (>= 1).
    duration : float, default 1.0
        Window length in seconds (the paper's 1 s); each demonstration has
        ``round(duration * sample_rate)`` samples.
    min_gap : float, optional
        Minimum time (s) between two movement peaks; default ``duration``.
    min_speed : float, default 0.5
        Minimum peak height and prominence (rad/s) of the joint-space speed
        for a peak to count as a movement.
    threshold : float, default 0.03
        A movement starts and stops where the speed falls below this fraction
        of its peak speed.
    smooth : float, default 0.05
        Differentiation window (s), see :func:`joint_speed`.
    recording_id : int, optional
        Store id, copied into every demonstration.

    Returns
    -------
    list of Demonstration
        ``d`` demonstrations in time order; ``t`` starts at 0, ``start``/``stop``
        are the window's sample indices in ``recording``.

    Raises
    ------
    SegmentationError
        (a :class:`ValueError`) when fewer than ``d`` movements exist or the
        recording is shorter than one window; ValueError for bad parameters.
    """
    moves = find_movements(
        recording, d, duration=duration, min_gap=min_gap, min_speed=min_speed, threshold=threshold, smooth=smooth
    )
    return [cut(recording, m.start, m.stop, recording_id=recording_id) for m in moves]


def cut(recording: Recording, start: int, stop: int, *, recording_id: int | None = None) -> Demonstration:
    """The window ``[start, stop)`` (sample indices) of a recording as a demonstration.

    Parameters
    ----------
    recording : Recording
        The stream, ``t`` (N,) s and ``q`` (N, n) rad.
    start, stop : int
        Sample indices, ``0 <= start < stop <= N`` (``stop`` exclusive).
    recording_id : int, optional
        Store id, copied into the demonstration.

    Returns
    -------
    Demonstration
        ``t`` (stop − start,) shifted to start at 0 s, ``q`` a copy of the
        window's rows, the recording's joint names and source.
    """
    t = np.asarray(recording.t[start:stop], dtype=float)
    return Demonstration(
        t=t - t[0],
        q=np.array(recording.q[start:stop], dtype=float),
        joint_names=tuple(recording.joint_names),
        start=int(start),
        stop=int(stop),
        recording_id=recording_id,
        source=recording.source,
    )


def _name(recording: Recording) -> str:
    return recording.source or recording.name or "recording"


def _check_args(
    recording: Recording, d: int, duration: float, min_gap: float | None, min_speed: float, threshold: float
) -> None:
    if isinstance(d, bool) or not isinstance(d, int | np.integer) or d < 1:
        raise ValueError(f"d (number of movements) must be a positive integer, got {d!r}")
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if min_gap is not None and not (np.isfinite(min_gap) and min_gap >= 0):
        raise ValueError(f"min_gap must be >= 0 seconds, got {min_gap!r}")
    if not (np.isfinite(min_speed) and min_speed > 0):
        raise ValueError(f"min_speed must be a positive speed in rad/s, got {min_speed!r}")
    if not (0 < threshold < 1):
        raise ValueError(f"threshold must be a fraction in (0, 1), got {threshold!r}")
    if recording.n_samples < 2:
        raise SegmentationError(f"{_name(recording)}: {recording.n_samples} sample(s); nothing to segment")
