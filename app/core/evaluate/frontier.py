"""The smoothness frontier: the least acceleration norm any trajectory within a residual of the data has.

Definitions (t in seconds, q in radians, all norms Frobenius over the N × n
window of samples):

* **frontier** — for a demonstration and a residual norm r, the least
  acceleration norm any trajectory within r of the data has. A cubic smoothing
  spline per joint with one common λ (:func:`scipy.interpolate.make_smoothing_spline`)
  is Pareto-optimal for ``‖q − g‖² + λ ∫ ‖g̈‖²``, so a sweep of λ traces it
  (:func:`frontier_curve`); :func:`frontier` finds, for each requested r, the
  λ whose residual equals r (bracketing, then regula falsi on log λ) and returns that spline's
  acceleration norm at the sample times. :func:`frontier_ratio` is a method's
  acceleration norm over the frontier at the method's own residual (1 = on the
  frontier; < 1 is possible only because the spline optimises the integral,
  not the sampled sum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import make_smoothing_spline

from app.core.model.validation import check_trajectory

__all__ = [
    "FrontierCurve",
    "frontier_curve",
    "frontier",
    "frontier_ratio",
    "smoothing_spline_at",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- the frontier


@dataclass(frozen=True)
class FrontierCurve:
    """A λ sweep of the common-λ cubic smoothing spline.

    Attributes
    ----------
    lam : ndarray, shape (L,)
        Smoothing parameters (increasing) [rad²/(rad²/s⁴·s) = s³].
    residual : ndarray, shape (L,)
        ‖q − g‖_F [rad] (non-decreasing in λ).
    acceleration : ndarray, shape (L,)
        ‖g̈‖_F at the sample times [rad/s²] (non-increasing in λ).
    velocity : ndarray, shape (L,)
        ‖ġ‖_F at the sample times [rad/s].
    """

    lam: FloatArray
    residual: FloatArray
    acceleration: FloatArray
    velocity: FloatArray


def _spline_norms(t: FloatArray, q: FloatArray, lam: float, spl: Any = None) -> tuple[float, float, float]:
    """(residual, acceleration, velocity) norms of the smoothing spline at ``lam`` (``spl`` if already fitted)."""
    if spl is None:
        spl = make_smoothing_spline(t, q, lam=lam)
    res = float(np.linalg.norm(q - spl(t)))
    vel = float(np.linalg.norm(spl(t, 1)))
    acc = float(np.linalg.norm(spl(t, 2)))
    return res, acc, vel


def frontier_curve(
    t: ArrayLike, q: ArrayLike, lams: ArrayLike | None = None, *, n_lams: int = 49,
    between: Callable[[], Any] | None = None,
) -> FrontierCurve:
    """Sweep the common smoothing λ and trace (residual, acceleration) of the spline.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    q : array_like, shape (N, n)
        Demonstration [rad].
    lams : array_like, optional
        λ values; default ``2e-6 · N · T³ · logspace(-6, 5, n_lams)`` (T the
        duration): the data term grows with N and λ carries units of s³, and
        on a 1 s, 500-sample serve this spans residuals from ~0 to beyond the
        straight line's (λ ≈ 1e-3 gives a residual of about 0.6 rad).
    n_lams : int
        Grid size when ``lams`` is not given.
    between : callable, optional
        Called before each λ's spline (~20 ms each on a serve): a caller on a
        background thread lets other work go first there.
    """
    tt, qq = check_trajectory(t, q, min_samples=3)
    if lams is None:
        span = float(tt[-1] - tt[0])
        grid = 2e-6 * tt.shape[0] * span**3 * np.logspace(-6.0, 5.0, n_lams)
    else:
        grid = np.sort(np.asarray(lams, dtype=np.float64))
        if grid.ndim != 1 or grid.size == 0 or np.any(grid <= 0):
            raise ValueError("lams: expected a non-empty 1-D array of positive values")
    rows = []
    for lam in grid:
        if between is not None:
            between()
        rows.append(_spline_norms(tt, qq, float(lam)))
    out = np.array(rows)
    return FrontierCurve(lam=grid, residual=out[:, 0], acceleration=out[:, 1], velocity=out[:, 2])


def _line_fit(t: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least-squares straight line per joint (the λ → ∞ limit of the spline): values, slopes."""
    a = np.column_stack([np.ones_like(t), t - t.mean()])
    coef, *_ = np.linalg.lstsq(a, q, rcond=None)
    return a @ coef, coef[1]


def _illinois(f: Any, a: float, fa: float, b: float, fb: float, *, ftol: float, max_iter: int = 100) -> float:
    """Root of ``f`` in the bracket [a, b] by regula falsi with the Illinois modification."""
    side = 0
    x = a
    for _ in range(max_iter):
        x = (a * fb - b * fa) / (fb - fa)
        fx = f(x)
        if abs(fx) <= ftol:
            return x
        if (fx >= 0) == (fb >= 0):
            b, fb = x, fx
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = x, fx
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(b - a) <= 1e-14 * max(1.0, abs(a)):
            break
    return x


def smoothing_spline_at(t: ArrayLike, q: ArrayLike, residual: float) -> dict[str, float]:
    """The common-λ smoothing spline whose residual norm equals ``residual``.

    The spline's residual grows monotonically with λ: a bracket is found by
    steps of a factor e³ in λ from a scale-aware guess (λ ∝ N T³), then refined
    by regula falsi (Illinois) on log residual vs log λ, which is nearly linear
    (typically 5–10 spline fits; relative residual error < 1e-9).

    Returns
    -------
    dict
        ``lam``, ``residual_norm``, ``acceleration_norm``, ``velocity_norm``.
        If ``residual`` is at or above the residual of the straight-line fit
        (λ → ∞), the straight line is returned (``lam`` = inf, acceleration 0).
        If it is below what λ = 1e-16·T³ reaches, that spline is returned.
    """
    tt, qq = check_trajectory(t, q, min_samples=3)
    r = float(residual)
    if not np.isfinite(r) or r < 0:
        raise ValueError(f"residual: expected a finite number >= 0, got {residual!r}")
    line, slopes = _line_fit(tt, qq)
    res_line = float(np.linalg.norm(qq - line))
    if r >= res_line:
        return {"lam": float("inf"), "residual_norm": res_line, "acceleration_norm": 0.0,
                "velocity_norm": float(np.linalg.norm(slopes) * math.sqrt(tt.shape[0]))}

    span = float(tt[-1] - tt[0])
    x_min, x_max = math.log(1e-16 * span**3), math.log(1e8 * span**3)

    fitted: dict[float, Any] = {}  # the last spline fitted (log λ -> spline): the answer is not fitted twice

    def gap(x: float) -> float:  # log residual mismatch, nearly linear in log λ
        fitted.clear()
        spl = fitted[x] = make_smoothing_spline(tt, qq, lam=math.exp(x))
        return math.log(max(float(np.linalg.norm(qq - spl(tt))), 1e-300)) - math.log(max(r, 1e-300))

    x = min(max(math.log(2e-6 * tt.shape[0] * span**3), x_min), x_max)
    fx = gap(x)
    step = 3.0 if fx < 0 else -3.0
    while True:
        x_next = min(max(x + step, x_min), x_max)
        f_next = gap(x_next)
        if (f_next >= 0) != (fx >= 0) or x_next in (x_min, x_max):
            break
        x, fx = x_next, f_next
    if (f_next >= 0) == (fx >= 0):  # ran into the end of the λ range
        x_best = x_next
    else:
        x_best = _illinois(gap, x, fx, x_next, f_next, ftol=1e-9)
    lam = math.exp(x_best)
    res, acc, vel = _spline_norms(tt, qq, lam, fitted.get(x_best))
    return {"lam": lam, "residual_norm": res, "acceleration_norm": acc, "velocity_norm": vel}


def frontier(t: ArrayLike, q: ArrayLike, residuals: ArrayLike | float) -> FloatArray | float:
    """The least acceleration norm [rad/s²] at each residual norm [rad].

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], strictly increasing, N ≥ 3.
    q : array_like, shape (N, n)
        Demonstration [rad].
    residuals : float or array_like, shape (R,)
        Residual norms ‖q − g‖_F [rad] at which to read the frontier.

    Returns
    -------
    float or ndarray, shape (R,)
        The frontier's acceleration norm at each residual (0 once the residual
        reaches the straight-line fit's).
    """
    r = np.asarray(residuals, dtype=np.float64)
    vals = np.array([smoothing_spline_at(t, q, float(x))["acceleration_norm"] for x in r.ravel()])
    if r.ndim == 0:
        return float(vals[0])
    return vals.reshape(r.shape)


def frontier_ratio(t: ArrayLike, q: ArrayLike, residual: float, acc: float) -> float:
    """``acc`` over the frontier's acceleration norm at ``residual`` (inf if the frontier is 0)."""
    best = float(frontier(t, q, residual))  # type: ignore[arg-type]
    if best <= 0:
        return float("inf") if acc > 0 else 1.0
    return float(acc) / best
