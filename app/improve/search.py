"""Black-box policy search over a parameter subset: CMA-ES and PI^BB, batched and seeded.

Both minimise ``cost(z)`` over search coordinates z ∈ R^P (z = 0 is the
parent; see :mod:`app.improve.subset`), one *update* at a time: sample a
population of λ rollouts, cost them in one batch, update the distribution.

- **CMA-ES** (``method="cma"``): the ``cma`` package's
  ``CMAEvolutionStrategy`` (ask / tell), σ0 = ``sigma`` in z units, its
  default population 4 + ⌊3 ln P⌋ unless given, seeded.
- **PI^BB** (``method="pibb"``): reward-weighted averaging with decaying
  exploration, as in dmpbbo's ``UpdaterCovarDecay`` with PI-BB weighting:
  samples z_j ~ N(m, σ² I); costs c_j are mapped to weights
  ``w_j ∝ exp(−h (c_j − min c) / (max c − min c))`` (eliteness h, default 10);
  ``m ← Σ_j w_j z_j``; the covariance shrinks every update,
  ``σ² ← decay² σ²`` (default decay 0.9).

A rollout whose cost is NaN (failed) is never the best: CMA-ES is told a
cost worse than every finite one of its population, PI^BB gives it weight 0.
The learning curve has one row per rollout (rollout index, cost, best cost
so far); the best never rises.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["METHODS", "SearchOptions", "SearchResult", "run_search"]

FloatArray = NDArray[np.float64]

#: ``--method`` values.
METHODS = ("cma", "pibb")

#: ``cost_fn(Z (B, P)) -> (costs (B,), solved (B,) bool)``.
CostFn = Callable[[FloatArray], tuple[FloatArray, NDArray[np.bool_]]]
#: ``progress(info) -> bool | None``: False stops the search (cancel).
Progress = Callable[[dict[str, Any]], "bool | None"]


@dataclass(frozen=True)
class SearchOptions:
    """Options of :func:`run_search`.

    Attributes
    ----------
    method : {"cma", "pibb"}
    rollouts : int
        Budget: total rollouts (the last update may be cut short to fit).
    seed : int
        Seeds the search's random numbers (same seed → same result).
    sigma : float
        Initial exploration in z units (1 = the subset's scales).
    popsize : int or None
        Rollouts per update (CMA-ES default 4 + 3 ln P, PI^BB 10).
    eliteness : float
        PI^BB's h.
    decay : float
        PI^BB's covariance decay factor per update (σ ← decay · σ).
    stop_when_solved : bool
        Stop after the first update in which a rollout solves the task.
    """

    method: str = "cma"
    rollouts: int = 300
    seed: int = 0
    sigma: float = 1.0
    popsize: int | None = None
    eliteness: float = 10.0
    decay: float = 0.9
    stop_when_solved: bool = False

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"--method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if isinstance(self.rollouts, bool) or not isinstance(self.rollouts, int) or self.rollouts < 1:
            raise ValueError(f"--rollouts: expected a whole number >= 1, got {self.rollouts!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"--seed: expected a whole number >= 0, got {self.seed!r}")
        if not (math.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma: expected a number > 0, got {self.sigma!r}")
        if self.popsize is not None and (not isinstance(self.popsize, int) or self.popsize < 2):
            raise ValueError(f"popsize: expected a whole number >= 2, got {self.popsize!r}")
        if not 0 < self.decay <= 1:
            raise ValueError(f"decay: expected a factor in (0, 1], got {self.decay!r}")


@dataclass
class SearchResult:
    """Outcome of :func:`run_search`.

    Attributes
    ----------
    best_z : ndarray (P,)
        Search coordinates of the best rollout (zeros if none was finite).
    best_cost : float
        Its cost (the parent's when no rollout beat it; NaN if nothing was finite).
    costs : ndarray (R,)
        Cost of every rollout in order (NaN for failed ones).
    best_curve : ndarray (R,)
        Best cost so far after each rollout (never rises).
    first_solved : int or None
        1-based index of the first rollout that solved the task.
    updates : int
    cancelled : bool
    """

    best_z: FloatArray
    best_cost: float
    costs: FloatArray
    best_curve: FloatArray
    first_solved: int | None
    updates: int
    cancelled: bool = False
    history: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_rollouts(self) -> int:
        return int(self.costs.size)

    def curve_rows(self) -> list[tuple[int, float, float]]:
        """(rollout, cost, best_cost) per rollout (1-based), the CSV of ``--log``."""
        return [(i + 1, float(c), float(b)) for i, (c, b) in enumerate(zip(self.costs, self.best_curve,
                                                                            strict=True))]


def run_search(cost_fn: CostFn, size: int, options: SearchOptions, *, parent_cost: float = math.inf,
               progress: Progress | None = None) -> SearchResult:
    """Minimise ``cost_fn`` over R^size from z = 0 (module docstring)."""
    opts = options
    rng = np.random.default_rng(opts.seed)
    costs: list[float] = []
    curve: list[float] = []
    best_cost = float(parent_cost) if math.isfinite(parent_cost) else math.inf
    best_z = np.zeros(size)
    first_solved: int | None = None
    updates, cancelled = 0, False
    history: list[dict[str, Any]] = []

    es: Any = None
    if opts.method == "cma":
        import cma

        pop = opts.popsize or 4 + int(3 * math.log(max(size, 1)))
        es = cma.CMAEvolutionStrategy(np.zeros(size), opts.sigma,
                                      {"seed": opts.seed + 1, "popsize": pop, "verbose": -9,
                                       "CMA_diagonal": False, "maxfevals": math.inf, "tolfun": 0,
                                       "tolx": 0, "tolstagnation": 10**9, "tolflatfitness": 10**9})
    else:
        pop = opts.popsize or 10
        mean, sigma = np.zeros(size), float(opts.sigma)

    while len(costs) < opts.rollouts and not cancelled:
        room = opts.rollouts - len(costs)
        if es is not None:
            Z = np.array(es.ask())
        else:
            Z = mean + sigma * rng.standard_normal((pop, size))
        take = min(room, Z.shape[0])
        c, solved = cost_fn(Z[:take])
        c = np.asarray(c, float)
        for j in range(take):
            cj = float(c[j])
            costs.append(cj)
            if math.isfinite(cj) and cj < best_cost:
                best_cost, best_z = cj, Z[j].copy()
            curve.append(best_cost)
            if first_solved is None and bool(solved[j]):
                first_solved = len(costs)
        updates += 1
        finite = np.isfinite(c)
        if take == Z.shape[0]:
            if es is not None:
                worst = float(c[finite].max()) if finite.any() else 0.0
                span = float(np.ptp(c[finite])) if finite.sum() > 1 else 1.0
                es.tell(list(Z), list(np.where(finite, c, worst + max(span, 1.0))))
            elif finite.any():
                cf = c[finite]
                lo, hi = float(cf.min()), float(cf.max())
                w = np.zeros(take)
                w[finite] = np.exp(-opts.eliteness * (cf - lo) / (hi - lo)) if hi > lo else 1.0
                w /= w.sum()
                mean = w @ Z
                sigma *= opts.decay
        history.append({"update": updates, "rollouts": len(costs), "best_cost": best_cost,
                        "update_best": float(np.nanmin(c)) if finite.any() else math.nan})
        if progress is not None:
            info = {"rollouts": len(costs), "budget": opts.rollouts, "update": updates, "best_cost": best_cost,
                    "progress": 100.0 * len(costs) / opts.rollouts, "best_z": best_z,
                    "costs": c, "best_curve": curve[-take:], "first_solved": first_solved}
            if progress(info) is False:
                cancelled = True
        if opts.stop_when_solved and first_solved is not None:
            break
    return SearchResult(best_z=best_z, best_cost=best_cost if math.isfinite(best_cost) else math.nan,
                        costs=np.array(costs), best_curve=np.array(curve), first_solved=first_solved,
                        updates=updates, cancelled=cancelled, history=history)
