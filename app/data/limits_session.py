"""A teach-in session for any arm, generated inside its joint limits (the WAM has its own, :mod:`app.data.synthetic`).

:func:`limits_session` makes ``n_moves`` movements of ``move_s`` seconds,
each a minimum-jerk excursion from the home posture to a posture drawn inside
the middle of the joint ranges and back, separated by rests: a stream
``lsdp segment`` cuts into demonstrations, with positions inside the limits
by construction and velocities scaled below the velocity limits. For a
newcomer on a robot that is not the WAM (``lsdp demo-data OUT --robot NAME``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.data.recording import Recording

FloatArray = NDArray[np.float64]

__all__ = ["limits_session"]

#: Fraction of each joint's range (around its middle, or ±1 rad where unlimited) a movement may use.
_SPAN = 0.5
#: Peak speed as a fraction of the velocity limit.
_SPEED = 0.6
#: max |d/dx 64 (x (1 - x))³| on [0, 1] (at x = 1/2 ∓ 1/(2√5)).
_BUMP_SLOPE = 3.4346


def limits_session(joint_names: Sequence[str], home: ArrayLike, lower: ArrayLike, upper: ArrayLike,
                   velocity_limits: ArrayLike, *, n_moves: int = 6, move_s: float = 1.0, rest_s: float = 1.5,
                   rate: float = 500.0, seed: int = 0) -> Recording:
    """Generate a session of movements inside a robot's limits.

    Parameters
    ----------
    joint_names : sequence of str, length n
    home : array_like, shape (n,)
        Rest posture [rad]; clipped into the limits.
    lower, upper : array_like, shape (n,)
        Position limits [rad] (±inf where unlimited).
    velocity_limits : array_like, shape (n,)
        |q̇| bounds [rad/s] (inf where unknown).
    n_moves, move_s, rest_s : int, float, float
        Movements, their duration [s] and the rests around them [s].
    rate : float
        Sample rate [Hz].
    seed : int
        Of the drawn target postures.

    Returns
    -------
    Recording
        t (N,) [s] from 0, q (N, n) [rad], every sample within the limits.
    """
    home = np.asarray(home, dtype=np.float64)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    vel = np.abs(np.asarray(velocity_limits, dtype=np.float64))
    n = home.size
    if not (lo.shape == hi.shape == vel.shape == (n,) == (len(joint_names),)):
        raise ValueError(f"joint names, home and limits must have one value per joint ({len(joint_names)})")
    home = np.clip(home, lo, hi)
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), (lo + hi) / 2.0, home)
    half = np.where(np.isfinite(lo) & np.isfinite(hi), (hi - lo) / 2.0 * _SPAN, 1.0)
    rng = np.random.default_rng(seed)
    targets = np.clip(mid + rng.uniform(-1.0, 1.0, size=(n_moves, n)) * half, lo, hi)
    steps = int(round((n_moves * (move_s + rest_s) + rest_s) * rate)) + 1
    t = np.arange(steps) / rate
    q = np.tile(home, (steps, 1))
    for m in range(n_moves):
        start = rest_s + m * (move_s + rest_s)
        x = np.clip((t - start) / move_s, 0.0, 1.0)
        bump = 64.0 * (x * (1.0 - x)) ** 3  # 0 at both ends, 1 in the middle, C² smooth
        delta = targets[m] - home
        # the bump's steepest slope is 3.435 / move_s per unit of delta: scale delta below the velocity limit
        peak = np.max(np.abs(delta) * _BUMP_SLOPE / move_s / np.where(np.isfinite(vel), vel * _SPEED, np.inf))
        q += np.outer(bump, delta / max(1.0, float(peak)))
    q = np.clip(q, lo, hi)  # home + bump·(target − home) stays between them already: rounding only
    return Recording(t=t, q=q, joint_names=tuple(str(j) for j in joint_names), sample_rate=float(rate),
                     source="synthetic", name="generated session",
                     notes=(f"generated inside the joint limits, seed {seed}: {n_moves} movements of {move_s:g} s",))
