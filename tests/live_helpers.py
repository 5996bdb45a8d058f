"""Test streams for live capture: movements of several kinds separated by rests."""

from __future__ import annotations

import numpy as np

from app.data.recording import Recording


def _minjerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def moves_with_rests(n_moves: int = 4, n_joints: int = 7, rate: float = 500.0, *, rest: float = 1.5,
                     seed: int = 0, t0: float = 1000.0) -> tuple[Recording, list[tuple[int, int]]]:
    """Fast point-to-point strokes (0.5-0.9 s, varied amplitudes, a wiggle, a mirrored joint pair)
    between rests, with encoder noise; returns the recording and each movement's true [start, stop).

    ``t0`` starts the robot clock far from zero, as a real controller's would.
    """
    rng = np.random.default_rng(seed)
    parts = [np.zeros((int(rest * rate), n_joints))]
    where = []
    k = parts[0].shape[0]
    pose = rng.uniform(-0.5, 0.5, n_joints)
    parts[0] += pose
    for _ in range(n_moves):
        dur = rng.uniform(0.5, 0.9)
        m = int(dur * rate)
        s = np.linspace(0.0, 1.0, m)
        amp = rng.uniform(0.3, 1.2, n_joints) * rng.choice([-1, 1], n_joints)
        if n_joints >= 2:
            amp[1] = -amp[0]  # mirrored joints
        stroke = _minjerk(s)[:, None] * amp
        stroke[:, -1] += 0.2 * np.sin(2 * np.pi * s) ** 3  # a joint that goes out and back
        parts.append(pose + stroke)
        pose = pose + amp
        where.append((k, k + m))
        k += m
        r = int(rng.uniform(1.0, 1.6) * rest * rate)
        parts.append(np.repeat(pose[None], r, axis=0))
        k += r
    q = np.vstack(parts) + rng.normal(0.0, 3e-5, size=(k, n_joints))
    t = t0 + np.arange(k) / rate
    names = tuple(f"joint{i}" for i in range(n_joints))
    return Recording(t=t, q=q, joint_names=names, sample_rate=rate, source="moves-with-rests", name="moves"), where
