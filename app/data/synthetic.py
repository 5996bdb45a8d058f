"""The built-in teach-in session: a deterministic, realistic WAM recording.

:func:`teach_in_session` synthesises what a kinesthetic teach-in of table-tennis
serves on the 7-DoF Barrett WAM looks like in the lab's SL dumps: a 500 Hz
stream of 60 s in which the arm rests, performs a serve, rests, is guided
slowly to a new start posture, rests again, and so on, eight times.

Each serve (about 0.9 s) is a sum of smooth minimum-jerk strokes on the
joints: a shoulder swing (J1 yaw and a J2 back-swing then forward swing), an
upper-arm twist (J3), an elbow extension bump (J4), and a fast wrist flick near
the end (J5-J7). Start postures are taken near the real serves' start postures
(``robots-facts/barrett-wam.md``) and every sample stays inside the lab's joint
limits minus a 0.05 rad slack; the per-joint peak speeds of every serve are
2-5 rad/s like the real serves (joint-space speed ‖q̇‖ about 6 rad/s). The
slow repositioning moves between serves (4 s each, and 6 s back to the lab's
rest posture at the end) stay below 0.8 rad/s joint-space speed.

Sensor realism: white encoder noise (σ = 3e-5 rad), a slow hand tremor during
the whole session (amplitude about 1e-3 rad, 0.3-1.5 Hz), and the dumps'
quantisation: every value rounded as ``%.4e`` prints it (five significant
digits, i.e. four after the point).

The timing is the same for every seed (only amplitudes, postures' small
offsets and noise change), so :data:`SESSION_MOVES` tells where the serves
are for any seed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from app.data.formats import WAM_JOINT_NAMES
from app.data.recording import Recording

__all__ = [
    "SESSION_RATE",
    "SESSION_DURATION",
    "SESSION_MOVES",
    "SessionMove",
    "LAB_LOWER",
    "LAB_UPPER",
    "teach_in_session",
    "quantise",
]

FloatArray = NDArray[np.float64]

#: Sample rate of the session (Hz).
SESSION_RATE = 500.0
#: Length of the session (s); the stream has ``SESSION_DURATION * SESSION_RATE`` samples.
SESSION_DURATION = 60.0

#: Lab joint limits (rad) of the WAM from ``robots-facts/barrett-wam.md`` (SL ``Limits.cfg``).
LAB_LOWER = np.array([-2.6, -2.0, -2.8, -0.9, -4.8, -1.6, -2.2])
LAB_UPPER = np.array([2.6, 2.0, 2.8, 3.1, 1.3, 1.6, 2.2])


class SessionMove(NamedTuple):
    """Where one serve was put in the session.

    Attributes
    ----------
    start, stop : float
        Time (s) at which the serve starts and ends (the arm is at rest outside).
    start_index, stop_index : int
        The same as sample indices (``stop_index`` exclusive).
    """

    start: float
    stop: float
    start_index: int
    stop_index: int


_SERVE_STARTS = (2.0, 8.6, 15.3, 22.1, 28.7, 35.4, 42.2, 48.9)
_SERVE_DURATIONS = (0.90, 0.88, 0.92, 0.86, 0.90, 0.94, 0.88, 0.91)
_REST_AFTER = 1.2  # s of rest after a serve before the slow repositioning starts
_REPOSITION = 4.0  # s, duration of the slow move to the next start posture
_FINAL_RETURN = 6.0  # s, duration of the final move back to the rest posture

#: The serves of the built-in session, in time order (same for every seed).
SESSION_MOVES: tuple[SessionMove, ...] = tuple(
    SessionMove(s, s + d, int(round(s * SESSION_RATE)), int(round((s + d) * SESSION_RATE)))
    for s, d in zip(_SERVE_STARTS, _SERVE_DURATIONS, strict=True)
)

# Start postures (rad), close to the real serves' starts, all well inside the limits.
_POSTURES = np.array(
    [
        [1.79, 0.14, -0.59, 1.18, -1.56, -0.09, -0.76],
        [1.58, 0.55, -0.72, 1.34, -1.15, -0.40, -0.94],
        [2.00, 0.24, -0.93, 1.44, -0.95, -0.10, -1.19],
        [1.56, 0.60, -0.66, 1.22, -0.71, -0.46, -1.31],
        [1.78, 0.31, -0.83, 1.45, -0.79, -0.45, -1.41],
        [1.45, 0.20, -0.45, 1.60, -1.30, -0.10, -0.80],
        [1.40, 0.45, -0.40, 1.60, -1.20, -0.20, -0.50],
        [1.90, 0.40, -0.70, 1.30, -1.00, -0.30, -1.00],
    ]
)
_HOME = np.array([1.0, -0.2, -0.1, 1.8, -1.57, 0.1, 0.3])  # lab rest posture "right"

# Serve strokes: (joint, kind, amplitude [rad], start, duration) with start and
# duration as fractions of the serve's duration. "step" is a minimum-jerk
# change of posture, "bump" a minimum-jerk excursion that returns.
_STROKES = (
    (0, "step", -0.42, 0.15, 0.60),  # shoulder yaw swing
    (0, "bump", 0.10, 0.00, 0.45),
    (1, "bump", -0.25, 0.00, 0.45),  # shoulder pitch: back-swing ...
    (1, "step", 0.55, 0.22, 0.60),  # ... then forward swing
    (2, "step", -0.22, 0.20, 0.60),  # upper-arm twist
    (2, "bump", 0.15, 0.50, 0.40),
    (3, "bump", 0.50, 0.25, 0.50),  # elbow
    (3, "step", 0.12, 0.20, 0.70),
    (4, "bump", -0.30, 0.55, 0.35),  # wrist flick near the end
    (5, "bump", 0.33, 0.60, 0.30),
    (6, "step", -0.18, 0.50, 0.45),
    (6, "bump", -0.24, 0.62, 0.30),
)


def _minjerk(x: FloatArray) -> FloatArray:
    """Minimum-jerk step 10x³ − 15x⁴ + 6x⁵ on [0, 1] (clipped outside)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def _bump(x: FloatArray) -> FloatArray:
    """Minimum-jerk excursion 64 x³ (1 − x)³: 0 at both ends, 1 at x = 0.5, C² smooth."""
    x = np.clip(x, 0.0, 1.0)
    return 64.0 * (x * (1.0 - x)) ** 3


def quantise(values: FloatArray) -> FloatArray:
    """Round like ``%.4e`` prints: five significant digits (four after the point).

    Parameters
    ----------
    values : ndarray
        Any shape.

    Returns
    -------
    ndarray
        Same shape; zeros stay zero.
    """
    v = np.asarray(values, dtype=float)
    mag = np.abs(v)
    exp = np.floor(np.log10(np.where(mag > 0, mag, 1.0)))
    k = 4.0 - exp  # decimals to keep
    # divide by an exact power of ten (not multiply by its inexact inverse) so the
    # result equals float(f"{v:.4e}") bit for bit
    up = 10.0 ** np.abs(k)
    return np.where(k >= 0, np.round(v * up) / up, np.round(v / up) * up)


def teach_in_session(seed: int = 0) -> Recording:
    """The built-in teach-in session: 60 s at 500 Hz, 7 WAM joints, 8 serves.

    Parameters
    ----------
    seed : int, default 0
        Seeds amplitude jitter (±15 %), small posture offsets (±0.03 rad) and
        the noise. The timing of the serves (:data:`SESSION_MOVES`) does not
        depend on it.

    Returns
    -------
    Recording
        ``t`` (30000,) = k / 500 s, ``q`` (30000, 7) in rad with the WAM's joint
        names (:data:`app.data.formats.WAM_JOINT_NAMES`), ``source`` "synthetic".
    """
    rng = np.random.default_rng(seed)
    n = int(round(SESSION_DURATION * SESSION_RATE))
    t = np.arange(n) / SESSION_RATE
    nj = len(WAM_JOINT_NAMES)
    postures = _POSTURES + rng.uniform(-0.03, 0.03, size=_POSTURES.shape)
    gains = rng.uniform(0.85, 1.15, size=(len(SESSION_MOVES), len(_STROKES)))

    q = np.tile(postures[0], (n, 1))

    def add_step(joint: int | slice, amp: FloatArray | float, t0: float, dur: float) -> None:
        i0 = int(np.searchsorted(t, t0))
        i1 = int(np.searchsorted(t, t0 + dur))
        q[i0:i1, joint] += np.multiply.outer(_minjerk((t[i0:i1] - t0) / dur), amp)
        q[i1:, joint] += amp

    def add_bump(joint: int, amp: float, t0: float, dur: float) -> None:
        i0 = int(np.searchsorted(t, t0))
        i1 = int(np.searchsorted(t, t0 + dur))
        q[i0:i1, joint] += amp * _bump((t[i0:i1] - t0) / dur)

    current = postures[0].copy()
    for m, move in enumerate(SESSION_MOVES):
        duration = move.stop - move.start
        net = np.zeros(nj)
        for s, (joint, kind, amp, f0, fd) in enumerate(_STROKES):
            a = amp * gains[m, s]
            if kind == "step":
                add_step(joint, a, move.start + f0 * duration, fd * duration)
                net[joint] += a
            else:
                add_bump(joint, a, move.start + f0 * duration, fd * duration)
        current = current + net
        last = m + 1 == len(SESSION_MOVES)
        target = _HOME if last else postures[m + 1]
        add_step(slice(None), target - current, move.stop + _REST_AFTER, _FINAL_RETURN if last else _REPOSITION)
        current = target.copy()

    # slow hand tremor (three sinusoids per joint) and white encoder noise
    freqs = rng.uniform(0.3, 1.5, size=(3, nj))
    phases = rng.uniform(0.0, 2.0 * np.pi, size=(3, nj))
    amps = rng.uniform(0.2e-3, 0.5e-3, size=(3, nj))
    tremor = np.einsum("fj,nfj->nj", amps, np.sin(2.0 * np.pi * t[:, None, None] * freqs + phases))
    q = q + tremor + rng.normal(0.0, 3e-5, size=q.shape)
    q = quantise(q)
    return Recording(
        t=t,
        q=q,
        joint_names=WAM_JOINT_NAMES,
        sample_rate=SESSION_RATE,
        source="synthetic",
        name=f"teach-in session (seed {seed})",
        notes=(
            f"synthetic teach-in session, seed {seed}: {len(SESSION_MOVES)} serves at "
            + ", ".join(f"{mv.start:g}-{mv.stop:g} s" for mv in SESSION_MOVES),
        ),
    )
