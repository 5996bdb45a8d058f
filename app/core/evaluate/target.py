"""The target-residual rule of λ selection: tolerances, the sparsest fit within one, its search.

Numerics only. A *point* is a mapping with at least the keys of a sweep row
(:func:`app.core.evaluate.crossval.fit_row`): ``lambda1``, ``lambda2``,
``n_features``, ``residual_norm``, ``relative_residual``, ``rms_residual``,
``acceleration_norm``. The user gives a tolerance — a fraction of the signal
norm ``‖q − mean(q)‖_F`` ("0.5%") or an RMS error in the units of q
("0.01rad") — and gets, over given points, the sparsest fit within it
(:func:`choose_target`); without a grid, by bisection on log λ1 at one λ2
(:func:`search_target`), or over λ2 too (:func:`search_target_lambdas`:
the smoothest λ2 at which the tolerance can be met, then the sparsest λ1
there). :mod:`app.core.evaluate.selection` (knee, cross-validation)
re-exports these names.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Tolerance",
    "parse_tolerance",
    "relative_residual",
    "rms_residual",
    "Choice",
    "choose_target",
    "TargetSearch",
    "search_target",
    "search_target_lambdas",
]

Point = Mapping[str, Any]


# --------------------------------------------------------------------------- tolerances


@dataclass(frozen=True)
class Tolerance:
    """A residual tolerance.

    Attributes
    ----------
    kind : {"relative", "rms"}
        ``"relative"``: ``‖q − q̂‖_F / ‖q − mean(q)‖_F`` (a fraction, 0.005 = 0.5 %);
        ``"rms"``: ``‖q − q̂‖_F / √(N n)`` in the units of q (rad).
    value : float
        The bound (> 0).
    """

    kind: str
    value: float

    def __post_init__(self) -> None:
        if self.kind not in ("relative", "rms"):
            raise ValueError(f"tolerance kind must be 'relative' or 'rms', got {self.kind!r}")
        if not (math.isfinite(self.value) and self.value > 0):
            raise ValueError(f"tolerance must be a positive finite number, got {self.value!r}")

    @property
    def key(self) -> str:
        """The point key it bounds: ``relative_residual`` or ``rms_residual``."""
        return "relative_residual" if self.kind == "relative" else "rms_residual"

    def holds(self, point: Point) -> bool:
        """Whether ``point``'s residual is within the tolerance (False for NaN)."""
        v = _num(point.get(self.key))
        return math.isfinite(v) and v <= self.value

    def __str__(self) -> str:
        if self.kind == "relative":
            return f"{100 * self.value:.4g} % of the signal norm"
        return f"{self.value:.4g} rad RMS"


_TOL = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(%|rad|rad\s*rms|rms)?\s*$", re.I)


def parse_tolerance(text: str | float) -> Tolerance:
    """Read a tolerance: ``"0.5%"`` (of the signal norm), ``"0.005"`` (a fraction) or ``"0.01rad"`` (RMS).

    Raises
    ------
    ValueError
        Text that is none of these, or a value that is not positive (the
        message says what was expected).
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return Tolerance("relative", float(text))
    m = _TOL.match(str(text))
    if not m:
        raise ValueError(f"tolerance {text!r}: expected a percentage of the signal norm ('0.5%'), "
                         "a fraction ('0.005') or an RMS error in radians ('0.01rad')")
    value, unit = float(m.group(1)), (m.group(2) or "").lower().replace(" ", "")
    if unit == "%":
        return Tolerance("relative", value / 100.0)
    if unit in ("rad", "radrms", "rms"):
        return Tolerance("rms", value)
    return Tolerance("relative", value)


def relative_residual(q: ArrayLike, q_hat: ArrayLike) -> float:
    """``‖q − q̂‖_F / ‖q − mean(q)‖_F`` (inf when q is constant and q̂ is not exact)."""
    qq, qh = np.asarray(q, float), np.asarray(q_hat, float)
    res = float(np.linalg.norm(qq - qh))
    sig = float(np.linalg.norm(qq - qq.mean(axis=0)))
    if sig == 0:
        return 0.0 if res == 0 else math.inf
    return res / sig


def rms_residual(q: ArrayLike, q_hat: ArrayLike) -> float:
    """``‖q − q̂‖_F / √(N n)``, in the units of q."""
    qq = np.asarray(q, float)
    return float(np.linalg.norm(qq - np.asarray(q_hat, float)) / math.sqrt(max(qq.size, 1)))


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan



# --------------------------------------------------------------------------- choices


@dataclass(frozen=True)
class Choice:
    """The point a rule chose.

    Attributes
    ----------
    rule : {"target", "knee", "cv"}
    index : int
        Index into the points given.
    point : dict
        That point.
    reason : str
        One sentence for the user (what was asked, what it got).
    reached : bool
        False when no point meets a target residual (``point`` is then the
        closest one).
    """

    rule: str
    index: int
    point: dict[str, Any]
    reason: str
    reached: bool = True

    @property
    def lambda1(self) -> float:
        return _num(self.point.get("lambda1"))

    @property
    def lambda2(self) -> float:
        return _num(self.point.get("lambda2"))


def _usable(points: Sequence[Point]) -> list[int]:
    return [i for i, p in enumerate(points)
            if str(p.get("status", "ok")) == "ok" and math.isfinite(_num(p.get("residual_norm")))]


def _lambda2(point: Point) -> float:
    """A point's λ2 for ordering (0 when it has none)."""
    v = _num(point.get("lambda2", 0.0))
    return v if math.isfinite(v) else 0.0


def choose_target(points: Sequence[Point], tolerance: Tolerance | str | float) -> Choice:
    """The smoothest, then the sparsest, point within ``tolerance``.

    Of the points within it: the largest λ2 (issue 24 #9: the rule of
    :func:`search_target_lambdas`, over a grid), then the fewest features,
    then the least acceleration, then the smallest residual; points without
    a λ2 count as λ2 = 0. When no point is within it, the point with the
    smallest residual is returned with ``reached=False`` and a reason saying
    by how much it misses.
    """
    tol = tolerance if isinstance(tolerance, Tolerance) else parse_tolerance(tolerance)
    idx = _usable(points)
    if not idx:
        raise ValueError("no successful fits to choose from")
    inside = [i for i in idx if tol.holds(points[i])]
    if not inside:
        best = min(idx, key=lambda i: _num(points[i].get(tol.key)))
        got = _num(points[best].get(tol.key))
        shown = f"{100 * got:.3g} %" if tol.kind == "relative" else f"{got:.3g} rad RMS"
        return Choice("target", best, dict(points[best]),
                      f"no fit reaches {tol}; the closest has {shown} "
                      "(lower λ1 or λ2, or widen the sweep)", reached=False)
    best = min(inside, key=lambda i: (-_lambda2(points[i]), _num(points[i].get("n_features")),
                                      _num(points[i].get("acceleration_norm")),
                                      _num(points[i].get("residual_norm"))))
    p = points[best]
    return Choice("target", best, dict(p),
                  f"smoothest, then sparsest, fit within {tol}: λ2 = {_lambda2(p):.3g}, "
                  f"{int(_num(p.get('n_features')))} features, "
                  f"relative residual {100 * _num(p.get('relative_residual')):.3g} %")


# --------------------------------------------------------------------------- target search


@dataclass(frozen=True)
class TargetSearch:
    """Result of :func:`search_target` and :func:`search_target_lambdas`.

    Attributes
    ----------
    lambda1 : float
        The λ1 of the chosen fit.
    result : Any
        What ``fit_at`` returned for it.
    point : dict
        Its metrics (as returned by ``metrics_of``).
    trials : list of dict
        Every fit tried: ``lambda1`` (and ``lambda2`` for
        :func:`search_target_lambdas`) plus its metrics, in order.
    reached : bool
        Whether the chosen fit is within the tolerance.
    reason : str
    lambda2 : float or None
        The λ2 of the chosen fit (None: :func:`search_target`, λ2 as given).
    """

    lambda1: float
    result: Any
    point: dict[str, Any]
    trials: list[dict[str, Any]]
    reached: bool
    reason: str
    lambda2: float | None = None


def _closest(trials: Sequence[Point], tol: Tolerance) -> tuple[int, str]:
    """The trial with the smallest residual (the tolerance's kind) and that residual as text."""
    best = min(range(len(trials)), key=lambda i: _num(trials[i].get(tol.key)))
    got = _num(trials[best].get(tol.key))
    return best, (f"{100 * got:.3g} %" if tol.kind == "relative" else f"{got:.3g} rad RMS")


def search_target(
    fit_at: Callable[[float], Any],
    tolerance: Tolerance | str | float,
    lo: float,
    hi: float,
    *,
    metrics_of: Callable[[Any], Mapping[str, Any]] | None = None,
    max_fits: int = 12,
    rtol: float = 0.1,
) -> TargetSearch:
    """The sparsest fit within ``tolerance`` over λ1 ∈ [lo, hi], by bisection on log λ1.

    Parameters
    ----------
    fit_at : callable
        ``fit_at(lambda1)`` fits and returns a result (e.g. a fitted estimator).
    tolerance : Tolerance or str
        See :func:`parse_tolerance`.
    lo, hi : float
        The λ1 bracket (0 < lo < hi). ``hi`` is tried first (if it is within
        the tolerance it is the answer), then ``lo`` (if it is not, nothing
        in the bracket is expected to be and the closest fit is returned with
        ``reached=False``).
    metrics_of : callable, optional
        Result → point (``relative_residual``, ``rms_residual``,
        ``n_features``, …); default: the result itself.
    max_fits : int
        At most this many fits.
    rtol : float
        Stop when hi / lo < 1 + rtol.

    Notes
    -----
    The residual grows with λ1 only roughly (local minima of the feature
    step), so every trial is kept and the answer is the sparsest trial within
    the tolerance (ties: the larger λ1), not just the last bracket end.
    """
    tol = tolerance if isinstance(tolerance, Tolerance) else parse_tolerance(tolerance)
    if not (0 < lo < hi) or not math.isfinite(hi):
        raise ValueError(f"λ1 bracket {lo}:{hi}: expected 0 < low < high")
    if max_fits < 2:
        raise ValueError(f"max_fits must be >= 2, got {max_fits}")
    get = metrics_of or (lambda r: r)
    trials: list[dict[str, Any]] = []
    results: list[Any] = []

    def trial(lam: float) -> bool:
        res = fit_at(lam)
        point = {"lambda1": lam, **dict(get(res))}
        trials.append(point)
        results.append(res)
        return tol.holds(point)

    if not trial(hi):
        if trial(lo):
            a, b = math.log(lo), math.log(hi)
            while len(trials) < max_fits and b - a > math.log1p(rtol):
                mid = 0.5 * (a + b)
                if trial(math.exp(mid)):
                    a = mid
                else:
                    b = mid
    inside = [i for i, p in enumerate(trials) if tol.holds(p)]
    if inside:
        best = min(inside, key=lambda i: (_num(trials[i].get("n_features")), -trials[i]["lambda1"]))
        p = trials[best]
        return TargetSearch(p["lambda1"], results[best], p, trials, True,
                            f"sparsest fit within {tol}: λ1 = {p['lambda1']:.4g}, "
                            f"{int(_num(p.get('n_features')))} features ({len(trials)} fits)")
    best, shown = _closest(trials, tol)
    p = trials[best]
    return TargetSearch(p["lambda1"], results[best], p, trials, False,
                        f"no λ1 in [{lo:.3g}, {hi:.3g}] reaches {tol}: the closest fit has {shown} "
                        "(lower λ2 or the tolerance)")


def search_target_lambdas(
    fit_at: Callable[[float, float], Any],
    tolerance: Tolerance | str | float,
    lambda1_range: tuple[float, float],
    lambda2_range: tuple[float, float],
    *,
    metrics_of: Callable[[Any], Mapping[str, Any]] | None = None,
    max_fits: int = 24,
    rtol: float = 0.1,
    lambda2_factor: float = 2.0,
) -> TargetSearch:
    """The smoothest, then the sparsest, fit within ``tolerance`` over λ1 and λ2.

    A larger λ2 smooths more and a larger λ1 prunes more; both raise the
    residual. The search first finds the largest λ2 at which the tolerance
    can be met at all — judged by the fit at the smallest λ1 of
    ``lambda1_range`` (the least sparse, lowest-residual fit at that λ2):
    ``lambda2_range``'s top is tried first, then its bottom (if even that
    misses, nothing in the ranges is expected to reach the tolerance and the
    closest fit is returned with ``reached=False``), then bisection on log λ2
    until the bracket is within ``lambda2_factor``. At that λ2 it bisects
    λ1 (:func:`search_target`) for the sparsest fit within the tolerance.

    Parameters
    ----------
    fit_at : callable
        ``fit_at(lambda1, lambda2)`` fits and returns a result.
    tolerance : Tolerance or str
        See :func:`parse_tolerance`.
    lambda1_range, lambda2_range : (float, float)
        Brackets ``(low, high)``, 0 < low < high, in the units ``fit_at`` takes.
    metrics_of : callable, optional
        Result → point (``relative_residual``, ``rms_residual``, ``n_features``).
    max_fits : int
        At most this many fits in all (≥ 4).
    rtol : float
        λ1's bisection stops when its bracket is within 1 + rtol.
    lambda2_factor : float
        λ2's bisection stops when its bracket is within this factor (> 1).

    Returns
    -------
    TargetSearch
        Of the trials within the tolerance: the largest λ2, then the fewest
        features, then the largest λ1 (``lambda1``, ``lambda2``, ``reason``).
    """
    tol = tolerance if isinstance(tolerance, Tolerance) else parse_tolerance(tolerance)
    (l1_lo, l1_hi), (l2_lo, l2_hi) = map(float, lambda1_range), map(float, lambda2_range)
    for name, lo, hi in (("λ1", l1_lo, l1_hi), ("λ2", l2_lo, l2_hi)):
        if not (0 < lo < hi) or not math.isfinite(hi):
            raise ValueError(f"{name} bracket {lo}:{hi}: expected 0 < low < high")
    if max_fits < 4:
        raise ValueError(f"max_fits must be >= 4, got {max_fits}")
    if not lambda2_factor > 1:
        raise ValueError(f"lambda2_factor must be > 1, got {lambda2_factor}")
    get = metrics_of or (lambda r: r)
    trials: list[dict[str, Any]] = []
    results: list[Any] = []
    seen: dict[tuple[float, float], int] = {}

    def trial(l1: float, l2: float) -> Any:
        key = (l1, l2)
        if key not in seen:
            res = fit_at(l1, l2)
            trials.append({"lambda1": l1, "lambda2": l2, **dict(get(res))})
            results.append(res)
            seen[key] = len(trials) - 1
        return results[seen[key]]

    def feasible(l2: float) -> bool:
        trial(l1_lo, l2)
        return tol.holds(trials[seen[(l1_lo, l2)]])

    l2 = None
    if feasible(l2_hi):
        l2 = l2_hi
    elif feasible(l2_lo):
        a, b = math.log(l2_lo), math.log(l2_hi)     # a feasible, b not
        while len(trials) < max_fits // 2 and b - a > math.log(lambda2_factor):
            mid = 0.5 * (a + b)
            if feasible(math.exp(mid)):
                a = mid
            else:
                b = mid
        l2 = math.exp(a) if a > math.log(l2_lo) else l2_lo
    if l2 is not None:
        search_target(lambda l1: trial(l1, l2), tol, l1_lo, l1_hi,
                      metrics_of=get, max_fits=max(2, max_fits - len(trials) + 1), rtol=rtol)
    inside = [i for i, p in enumerate(trials) if tol.holds(p)]
    if inside:
        best = min(inside, key=lambda i: (-trials[i]["lambda2"], _num(trials[i].get("n_features")),
                                          -trials[i]["lambda1"]))
        p = trials[best]
        return TargetSearch(p["lambda1"], results[best], p, trials, True,
                            f"smoothest, then sparsest, fit within {tol}: λ2 = {p['lambda2']:.4g}, "
                            f"λ1 = {p['lambda1']:.4g}, {int(_num(p.get('n_features')))} features "
                            f"({len(trials)} fits)", lambda2=p["lambda2"])
    best, shown = _closest(trials, tol)
    p = trials[best]
    return TargetSearch(p["lambda1"], results[best], p, trials, False,
                        f"no λ1 in [{l1_lo:.3g}, {l1_hi:.3g}] and λ2 in [{l2_lo:.3g}, {l2_hi:.3g}] "
                        f"reaches {tol}: the closest fit has {shown} (loosen the tolerance; the "
                        "movement may hold detail finer than the features can fit)", lambda2=p["lambda2"])
