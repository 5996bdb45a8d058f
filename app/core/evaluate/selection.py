"""Choosing λ1 and λ2 for the user: target residual, knee of the trade-off, cross-validation.

Numerics only (no files, processes or GUI). The functions work on *points*:
mappings with at least the keys of a sweep row (see
:func:`app.core.evaluate.crossval.fit_row`): ``lambda1``, ``lambda2``, ``n_features``,
``residual_norm`` [rad], ``relative_residual``, ``rms_residual`` [rad],
``acceleration_norm`` [rad/s²] and, for cross-validation,
``cv_relative_residual``. The λ's are whatever the estimator was given (the
points are only compared with each other).

Three rules
-----------
target residual (:func:`choose_target`, :func:`search_target`)
    The user gives a tolerance — a fraction of the signal norm
    ``‖q − mean(q)‖_F`` ("0.5%") or an RMS error in radians ("0.01rad") —
    and gets the *smoothest*, then the *sparsest* fit within it: the largest
    λ2, then the fewest features, then the least acceleration, then the
    smallest residual.
    :func:`search_target` finds it without a grid, by bisection on log λ1
    (a larger λ1 prunes more features and raises the residual);
    :func:`search_target_lambdas` searches λ2 too (the smoothest λ2 at
    which the tolerance can be met, then the sparsest λ1 there). These live
    in :mod:`app.core.evaluate.target` and are re-exported here.
knee (:func:`choose_knee`, :func:`knee_index`)
    On the Pareto front of (acceleration norm, residual norm) — the points
    no other point beats on both — with the acceleration on a log scale, both
    scaled to the unit square, the point farthest below the chord between the
    front's ends: where more smoothness starts to cost much more residual
    (the corner of the L-curve). The scaling makes it invariant to the units
    of q and of t.
cross-validation (:func:`cv_curve`, :func:`choose_cv`)
    Held-out scores per λ pair (see :mod:`app.core.evaluate.crossval` for the folds)
    reduced to a curve of mean ± standard error; the choice is the one-
    standard-error rule: among the λ pairs whose mean held-out score is within
    one standard error of the best, the sparsest (fewest features), then the
    smoothest (largest λ2, then largest λ1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .target import (Choice, TargetSearch, Tolerance, _num, _usable, choose_target, parse_tolerance,
                     relative_residual, rms_residual, search_target, search_target_lambdas)

__all__ = [
    "Tolerance",
    "parse_tolerance",
    "relative_residual",
    "rms_residual",
    "log_grid",
    "parse_grid",
    "pareto_front",
    "knee_index",
    "Choice",
    "choose_target",
    "choose_knee",
    "choose_cv",
    "aggregate",
    "CVCurve",
    "cv_curve",
    "TargetSearch",
    "search_target",
    "search_target_lambdas",
]

FloatArray = NDArray[np.float64]
Point = Mapping[str, Any]


def log_grid(lo: float, hi: float, n: int) -> FloatArray:
    """``n`` values from ``lo`` to ``hi`` evenly spaced on a log scale (``lo`` once if n = 1).

    A grid from 0 (``lo == 0``) is 0 followed by ``n − 1`` log-spaced values
    from ``hi · 1e-3`` to ``hi`` (0 cannot be reached on a log scale); a
    grid with ``lo == hi`` is that one value.
    """
    if n < 1:
        raise ValueError(f"grid size must be >= 1, got {n}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi < lo:
        raise ValueError(f"grid range {lo}:{hi}: expected 0 <= low <= high, both finite")
    if n == 1 or lo == hi:
        return np.array([float(lo)])
    if lo == 0:
        return np.concatenate([[0.0], np.geomspace(hi * 1e-3, hi, n - 1) if n > 2 else [hi]])
    return np.geomspace(lo, hi, n)


def parse_grid(text: str) -> list[float]:
    """Read a λ grid: ``"A:B:n"`` (:func:`log_grid`), ``"a,b,c"`` or one value ``"a"`` (all ≥ 0).

    Raises
    ------
    ValueError
        Text that is none of these (the message says what was expected).
    """
    s = str(text).strip()
    expected = (f"grid {text!r}: expected LOW:HIGH:N (N values from LOW to HIGH on a log scale), "
                "a comma-separated list, or one value, all >= 0")
    try:
        if ":" in s:
            parts = s.split(":")
            if len(parts) != 3:
                raise ValueError(expected)
            return [float(v) for v in log_grid(float(parts[0]), float(parts[1]), int(parts[2]))]
        values = [float(v) for v in s.split(",") if v.strip()]
    except ValueError as exc:
        raise ValueError(expected if "could not convert" in str(exc) or "invalid literal" in str(exc)
                         or str(exc) == expected else f"{expected} ({exc})") from None
    if not values or any(not math.isfinite(v) or v < 0 for v in values):
        raise ValueError(expected)
    return values


# --------------------------------------------------------------------------- the trade-off front


def pareto_front(x: ArrayLike, y: ArrayLike) -> NDArray[np.intp]:
    """Indices of the points not beaten on both ``x`` and ``y`` (both minimised), by increasing x.

    Non-finite points are left out; of equal points the first is kept.
    """
    xs, ys = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    if xs.shape != ys.shape:
        raise ValueError(f"x and y must have the same length, got {xs.size} and {ys.size}")
    ok = np.flatnonzero(np.isfinite(xs) & np.isfinite(ys))
    if ok.size == 0:
        return ok
    order = ok[np.lexsort((ys[ok], xs[ok]))]  # by x, then y
    yo = ys[order]
    prev_min = np.concatenate([[np.inf], np.minimum.accumulate(yo)[:-1]])
    return order[yo < prev_min]


def knee_index(x: ArrayLike, y: ArrayLike, *, log_x: bool = True, log_y: bool = False) -> int:
    """Index of the knee of a trade-off curve (x, y both minimised).

    The curve is reduced to its Pareto front, x taken to a log scale
    (``log_x``; smoothness spans decades) and y kept linear (``log_y=False``:
    residual is what the user pays), both scaled to the unit interval, and
    the knee is the front point farthest below the straight line between the
    front's two ends (the "Kneedle" / triangle construction). Scaling x or y
    by a positive factor does not change it. Linear y keeps the saturated end
    of the curve (near-straight-line fits: tiny accelerations over decades at
    the signal's residual) from taking the corner away from where residual
    starts to grow; on the smoothing-spline frontier of a noisy signal the
    knee sits at the noise level either way.

    Raises
    ------
    ValueError
        Fewer than 3 points on the front, no front point below the chord
        (no bend: the end points are not a knee), or non-positive values
        on a log scale.
    """
    xs, ys = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    front = pareto_front(xs, ys)
    if front.size < 3:
        raise ValueError(f"the trade-off front has {front.size} point(s); a knee needs at least 3 "
                         "(sweep a wider or finer range of λ's)")
    fx, fy = xs[front], ys[front]
    if (log_x and np.any(fx <= 0)) or (log_y and np.any(fy <= 0)):
        raise ValueError("knee on a log scale needs positive values (drop fits without features)")
    if log_x:
        fx = np.log(fx)
    if log_y:
        fy = np.log(fy)
    ux = (fx - fx[0]) / (fx[-1] - fx[0]) if fx[-1] > fx[0] else np.zeros_like(fx)
    uy = (fy - fy[-1]) / (fy[0] - fy[-1]) if fy[0] > fy[-1] else np.zeros_like(fy)
    # chord from (0, 1) to (1, 0): distance ∝ 1 − ux − uy (positive below the chord)
    dist = 1.0 - ux - uy
    best = int(np.argmax(dist))
    if not dist[best] > 1e-9:
        raise ValueError("the trade-off front has no bend (no point lies below the chord between its ends; "
                         "sweep a wider range of λ's)")
    return int(front[best])


def choose_knee(points: Sequence[Point]) -> Choice:
    """The knee of (acceleration norm, residual norm) over the points (see :func:`knee_index`).

    Points without features (acceleration 0) or that failed are left out; of
    points equal on both norms the sparsest is taken.
    """
    idx = [i for i in _usable(points)
           if _num(points[i].get("acceleration_norm")) > 0 and _num(points[i].get("residual_norm")) > 0]
    # sparsest first, so that pareto_front keeps the sparsest of equal points
    idx.sort(key=lambda i: _num(points[i].get("n_features")))
    x = [_num(points[i].get("acceleration_norm")) for i in idx]
    y = [_num(points[i].get("residual_norm")) for i in idx]
    best = idx[knee_index(x, y)]
    p = points[best]
    return Choice("knee", best, dict(p),
                  f"knee of the trade-off: {int(_num(p.get('n_features')))} features, relative residual "
                  f"{100 * _num(p.get('relative_residual')):.3g} %, acceleration norm "
                  f"{_num(p.get('acceleration_norm')):.4g}")


def aggregate(points: Sequence[Point], by: Sequence[str] = ("lambda1", "lambda2"),
              *, kind: str | None = "fit") -> list[dict[str, Any]]:
    """One point per distinct ``by`` values: the mean of every numeric field over its points.

    Used to choose one λ pair for several demonstrations fitted separately
    (LSDP): the knee and the target residual of the mean. Failed points are
    left out; ``n_points`` counts the rest; a key missing in some points is
    averaged over those that have it. ``kind`` keeps only points of that kind
    (None: all).
    """
    groups: dict[tuple[Any, ...], list[Point]] = {}
    for p in points:
        if kind is not None and p.get("kind", "fit") != kind:
            continue
        if str(p.get("status", "ok")) != "ok":
            continue
        groups.setdefault(tuple(_num(p.get(k)) for k in by), []).append(p)
    out = []
    for key, members in groups.items():
        row: dict[str, Any] = dict(zip(by, key))
        names = {k for m in members for k, v in m.items() if k not in by and _is_number(v)}
        for name in sorted(names):
            vals = np.array([_num(m.get(name)) for m in members if _is_number(m.get(name))])
            vals = vals[np.isfinite(vals)]
            row[name] = float(vals.mean()) if vals.size else math.nan
        for name in ("method", "kind"):
            if name in members[0]:
                row[name] = members[0][name]
        row["status"] = "ok"
        row["n_points"] = len(members)
        out.append(row)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


# --------------------------------------------------------------------------- cross-validation curve


@dataclass(frozen=True)
class CVCurve:
    """Held-out scores per λ pair: the cross-validation curve.

    Attributes
    ----------
    lambda1, lambda2 : ndarray, shape (L,)
        The λ pairs, sorted by λ2 then λ1.
    mean, se : ndarray, shape (L,)
        Mean held-out score and its standard error (std / √folds; 0 for one fold).
    n_folds : ndarray of int, shape (L,)
    n_features : ndarray, shape (L,)
        Mean feature count of the fits at that λ pair.
    acceleration : ndarray, shape (L,)
        Mean held-out acceleration norm [rad/s²] (NaN when not measured).
    score : str
        The key that was averaged (e.g. ``"cv_relative_residual"``).
    """

    lambda1: FloatArray
    lambda2: FloatArray
    mean: FloatArray
    se: FloatArray
    n_folds: NDArray[np.int64]
    n_features: FloatArray
    acceleration: FloatArray
    score: str = "cv_relative_residual"
    extra: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.mean.size)

    def rows(self) -> list[dict[str, Any]]:
        """The curve as one dict per λ pair (for tables and JSON)."""
        return [{"lambda1": float(a), "lambda2": float(b), "mean": float(m), "se": float(s),
                 "n_folds": int(k), "n_features": float(f), "acceleration": float(c)}
                for a, b, m, s, k, f, c in zip(self.lambda1, self.lambda2, self.mean, self.se,
                                               self.n_folds, self.n_features, self.acceleration)]


def cv_curve(points: Sequence[Point], score: str = "cv_relative_residual") -> CVCurve:
    """Reduce held-out scores to mean ± standard error per λ pair.

    Every point with a finite ``score`` is one fold's held-out score. The
    feature count of a λ pair is the mean over its full-data fits
    (``kind == "fit"``) when there are any, else over its folds.

    Raises
    ------
    ValueError
        No point carries a finite ``score`` (the sweep ran without
        cross-validation).
    """
    scored: dict[tuple[float, float], list[Point]] = {}
    fits: dict[tuple[float, float], list[float]] = {}
    for p in points:
        if str(p.get("status", "ok")) != "ok":
            continue
        key = (_num(p.get("lambda1")), _num(p.get("lambda2")))
        if p.get("kind", "fit") == "fit":
            fits.setdefault(key, []).append(_num(p.get("n_features")))
        if math.isfinite(_num(p.get(score))):
            scored.setdefault(key, []).append(p)
    if not scored:
        raise ValueError(f"no cross-validation scores ({score!r}) in these points; "
                         "run the sweep with cross-validation")
    keys = sorted(scored, key=lambda k: (k[1], k[0]))
    mean, se, nf, feats, acc = [], [], [], [], []
    for k in keys:
        s = np.array([_num(p.get(score)) for p in scored[k]])
        mean.append(float(s.mean()))
        se.append(float(s.std(ddof=1) / math.sqrt(s.size)) if s.size > 1 else 0.0)
        nf.append(s.size)
        f = fits.get(k) or [_num(p.get("n_features")) for p in scored[k]]
        feats.append(float(np.mean(f)))
        a = np.array([_num(p.get("cv_acceleration_norm")) for p in scored[k]])
        acc.append(float(np.nanmean(a)) if np.any(np.isfinite(a)) else math.nan)
    return CVCurve(lambda1=np.array([k[0] for k in keys]), lambda2=np.array([k[1] for k in keys]),
                   mean=np.array(mean), se=np.array(se), n_folds=np.array(nf, dtype=np.int64),
                   n_features=np.array(feats), acceleration=np.array(acc), score=score)


def choose_cv(curve: CVCurve | Sequence[Point], rule: str = "1se") -> Choice:
    """Choose from a cross-validation curve.

    Parameters
    ----------
    curve : CVCurve or sequence of points
        Points are reduced by :func:`cv_curve` first.
    rule : {"1se", "min"}
        ``"min"``: the smallest mean held-out score. ``"1se"``: the sparsest
        λ pair (fewest features, then largest λ2, then largest λ1) whose mean
        is within one standard error of the smallest.

    Returns
    -------
    Choice
        ``index`` indexes the curve (``point`` has the curve row's fields).
    """
    c = curve if isinstance(curve, CVCurve) else cv_curve(curve)
    if rule not in ("1se", "min"):
        raise ValueError(f"rule must be '1se' or 'min', got {rule!r}")
    rows = c.rows()
    best = int(np.nanargmin(c.mean))
    if rule == "min":
        pick = best
        why = "least mean held-out error"
    else:
        limit = c.mean[best] + c.se[best]
        ok = [i for i in range(len(c)) if c.mean[i] <= limit]
        pick = min(ok, key=lambda i: (c.n_features[i], -c.lambda2[i], -c.lambda1[i]))
        why = "sparsest within one standard error of the least held-out error"
    r = rows[pick]
    return Choice("cv", pick, r,
                  f"cross-validation ({why}): {r['n_features']:.3g} features, held-out relative residual "
                  f"{100 * r['mean']:.3g} ± {100 * r['se']:.2g} % over {r['n_folds']} folds")
