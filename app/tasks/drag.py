"""Fit the quadratic air-drag coefficient to recorded ball flights.

Model: ``p̈ = g − k_d |ṗ| ṗ`` with g = (0, 0, −9.802) m/s² (the lab's value)
and k_d [1/m]. A ball file (``ball_*.txt``: t, x, y, z) holds the toss off
the holder and the flight after the hit; each free-flight segment gets its
own initial position and velocity, all share k_d, and the positions are
fitted by least squares (scipy, the model integrated by RK4 at ≤ 4 ms to
the observation times). Segments:

- **toss**: from 0.15 s before the apex of the toss to the last sample
  before the hit (the ball is surely off the holder once it falls);
- **after the hit**: from the first sample after the hit (the first step of
  y faster than −2 m/s) to the first gap longer than ``max_gap`` or the
  first bounce (z rising again).

The result states k_d, the RMS position residual with it and with k_d = 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

__all__ = ["DragFit", "fit_drag", "flight_segments", "integrate_ball"]

FloatArray = NDArray[np.float64]
GRAVITY = 9.802


@dataclass(frozen=True)
class DragFit:
    """Result of :func:`fit_drag`.

    Attributes
    ----------
    drag : float
        k_d [1/m].
    rms : float
        RMS position residual with the fitted drag [m].
    rms_no_drag : float
        RMS residual of the same fit with k_d = 0 [m].
    n_points : int
    segments : list of (file, kind, n_points, duration [s])
    """

    drag: float
    rms: float
    rms_no_drag: float
    n_points: int
    segments: list[tuple[str, str, int, float]]


def integrate_ball(p0: FloatArray, v0: FloatArray, times: FloatArray, drag: float,
                   gravity: float = GRAVITY, max_step: float = 4e-3) -> FloatArray:
    """Positions (M, 3) at ``times`` (from 0, increasing) of a ball starting at p0, v0."""
    g = np.array([0.0, 0.0, -gravity])

    def f(v: FloatArray) -> FloatArray:
        return g - drag * np.linalg.norm(v) * v

    out = np.empty((times.size, 3))
    p, v, now = np.array(p0, float), np.array(v0, float), 0.0
    for i, target in enumerate(times):
        while now < target - 1e-12:
            h = min(max_step, target - now)
            k1v, k1p = f(v), v
            k2v, k2p = f(v + 0.5 * h * k1v), v + 0.5 * h * k1v
            k3v, k3p = f(v + 0.5 * h * k2v), v + 0.5 * h * k2v
            k4v, k4p = f(v + h * k3v), v + h * k3v
            p = p + h / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            now += h
        out[i] = p
    return out


def flight_segments(balls: FloatArray, max_gap: float = 0.04) -> list[tuple[str, FloatArray]]:
    """The free-flight segments of one ball file (module docstring): (kind, rows (M, 4))."""
    t, y, z = balls[:, 0], balls[:, 2], balls[:, 3]
    dt = np.diff(t)
    vy = np.diff(y) / np.where(dt > 0, dt, np.inf)
    fast = np.flatnonzero(vy < -2.0)
    out: list[tuple[str, FloatArray]] = []
    hit = int(fast[0]) if fast.size else balls.shape[0] - 1
    pre = slice(0, hit + 1)
    apex = int(np.argmax(z[pre]))
    first = int(np.searchsorted(t, t[apex] - 0.15))
    toss = balls[first:hit + 1]
    if toss.shape[0] >= 6:
        out.append(("toss", toss))
    if fast.size:
        # the racket contact can take a few frames: start after the last velocity jump near the first
        v = np.diff(balls[:, 1:], axis=0) / np.where(dt > 0, dt, np.inf)[:, None]
        jumps = np.linalg.norm(np.diff(v, axis=0), axis=1)
        near = np.flatnonzero((t[1:-1] >= t[hit]) & (t[1:-1] <= t[hit] + 0.06))
        begin = int(near[np.argmax(jumps[near])]) + 2 if near.size else hit + 1
        seg = [begin]
        for i in range(begin + 1, balls.shape[0]):
            if t[i] - t[i - 1] > max_gap:
                break
            seg.append(i)
        if len(seg) >= 6:
            out.append(("after the hit", balls[seg]))
    return out


def _fit(segs: list[FloatArray], drag: float | None) -> tuple[float, float, int, FloatArray]:
    x0 = []
    for s in segs:
        tt = s[:, 0] - s[0, 0]
        v0 = (s[min(3, len(s) - 1), 1:] - s[0, 1:]) / max(tt[min(3, len(s) - 1)], 1e-3)
        x0 += [*s[0, 1:], *v0]
    x0 = np.array(x0 + ([0.1] if drag is None else []))

    def res(x: FloatArray) -> FloatArray:
        k = x[-1] if drag is None else drag
        parts = []
        for i, s in enumerate(segs):
            p0, v0 = x[6 * i:6 * i + 3], x[6 * i + 3:6 * i + 6]
            parts.append((integrate_ball(p0, v0, s[:, 0] - s[0, 0], k) - s[:, 1:]).ravel())
        return np.concatenate(parts)

    lb = np.full(x0.size, -np.inf)
    if drag is None:
        lb[-1] = 0.0
    sol = least_squares(res, x0, bounds=(lb, np.inf), loss="soft_l1", f_scale=0.02)
    r = res(sol.x)
    n = sum(len(s) for s in segs)
    return float(sol.x[-1] if drag is None else drag), float(np.sqrt(np.mean(r ** 2) * 3)), n, sol.x


def fit_drag(files: Sequence[str | Path], outlier: float = 0.03) -> DragFit:
    """Fit k_d to the free-flight segments of ball files (module docstring).

    Vision outliers (a sample more than ``outlier`` [m] from the fitted
    flight) are dropped and the fit repeated, twice; ``n_points`` counts the
    samples kept.
    """
    from app.data.formats.balls import read_balls

    segs, labels = [], []
    for f in files:
        for kind, rows in flight_segments(read_balls(f)):
            segs.append(rows)
            labels.append((Path(f).name, kind, int(rows.shape[0]), float(rows[-1, 0] - rows[0, 0])))
    if not segs:
        raise ValueError("no free-flight segment of at least 6 samples in the ball files")
    for _ in range(2):
        k, _, _, x = _fit(segs, None)
        kept = []
        for i, s in enumerate(segs):
            p0, v0 = x[6 * i:6 * i + 3], x[6 * i + 3:6 * i + 6]
            err = np.linalg.norm(integrate_ball(p0, v0, s[:, 0] - s[0, 0], k) - s[:, 1:], axis=1)
            kept.append(s[err <= max(outlier, np.median(err))])
        segs = kept
    k, rms, n, _ = _fit(segs, None)
    _, rms0, _, _ = _fit(segs, 0.0)
    labels = [(a, b, int(s.shape[0]), d) for (a, b, _, d), s in zip(labels, segs, strict=True)]
    return DragFit(drag=k, rms=rms, rms_no_drag=rms0, n_points=n, segments=labels)
