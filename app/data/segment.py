"""Find the fastest movements in a continuous stream and window them.

The joint-space speed ``s(t) = ‖q̇(t)‖₂`` (rad/s) is computed with a
Savitzky-Golay derivative (:func:`joint_speed`). Movements are found by the
rule of :mod:`app.data.movements` (speed threshold ``min_speed`` with
hysteresis down to ``threshold`` × the peak, then on to the rest level;
peaks closer than ``min_gap`` are one movement; slower than
``relative_speed`` × the fastest does not count; a fixed-length window
centred on the movement) — the same code that detects movements live, in time linear in the
length of the stream. :func:`find_movements` returns the ``d`` highest
movements, :func:`segment` cuts each to a fixed ``duration``. Everything is
deterministic: equal input gives equal windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.data.movements import MovementRule, detect, speed_of, window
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
    return speed_of(recording.q, float(recording.sample_rate), smooth)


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
    relative_speed: float = 0.25,
) -> list[Movement]:
    """Detect the ``d`` fastest movements of a stream; see :func:`segment` for the parameters.

    Linear in the length of the recording (the rule of :mod:`app.data.movements`,
    the same code that detects movements live).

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
    _check_args(recording, d, duration, min_gap, min_speed, threshold)
    if not 0 <= relative_speed <= 1:
        raise ValueError(f"relative_speed must be a fraction in [0, 1], got {relative_speed!r}")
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
    rule = MovementRule(min_speed=min_speed, threshold=threshold, min_gap=gap, relative_speed=relative_speed)
    kept = detect(s, rule, rate)
    kept.sort(key=lambda m: -m.peak_speed)
    chosen = [
        Movement(m.peak, m.peak_speed, m.onset, m.offset, *window(m, width, n)) for m in kept[:d]
    ]
    if len(chosen) < d:
        raise SegmentationError(
            f"{_name(recording)}: found {len(chosen)} movement{'s' if len(chosen) != 1 else ''} faster than "
            f"{min_speed:g} rad/s and {relative_speed:g} × the fastest, at least {gap:g} s apart, asked for {d}; "
            "lower min_speed, relative_speed or min_gap, or ask for fewer"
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
    relative_speed: float = 0.25,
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
        Peaks closer than this (s) are one movement (an out-and-back, a
        backswing and its swing); default ``duration``, as their windows
        would overlap.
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
    relative_speed : float, default 0.25
        A movement counts only when its peak reaches this fraction of the
        fastest movement's (a slow repositioning between fast repetitions
        does not); 0 keeps all. See :mod:`app.data.movements`.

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
        recording, d, duration=duration, min_gap=min_gap, min_speed=min_speed, threshold=threshold, smooth=smooth,
        relative_speed=relative_speed,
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
