"""A policy over task conditions: θ interpolated between demonstrations (Koç & Peters 2019, §V).

cLSDP fits d demonstrations with one set of features (per joint centres μ_ik
and widths σ²_ik, joint signs s_i) and one parameter column per demonstration:
θ_j (p,) and intercepts c_j (n,)::

    q_ij(t) = c_ij + s_i Σ_k θ_kj ψ(t; μ_ik, σ²_ik)

The paper proposes to generalise "by interpolating between these regression
parameters". A :class:`Policy` does that: it regresses z_j = [θ_j; c_j]
(P = p + n values) on the demonstration's task condition C_j (m,)
(:mod:`app.policy.conditions`) with ridge or a GP (:mod:`app.policy.regression`),
and a query at a new condition c returns an ordinary one-demonstration cLSDP
:class:`~app.core.Primitive` on the same features (export, check, run and
improve it like any other).

Posture conditions are met exactly
----------------------------------
With the ``start`` (``end``) condition the predicted primitive is corrected to
pass exactly through the requested posture q* at t_start (t_end): the
least-change correction of the parameters, in closed form. q̂(t0) is linear in
z, q̂(t0) = A z with A = [diag(s) Ψ(t0) | I_n] (n × P); A Aᵀ = diag(s) Ψ Ψᵀ
diag(s) + I is positive definite, so the minimum-norm change

    Δz = Aᵀ (A Aᵀ)⁻¹ (q* − A z)

always exists and makes q̂(t0) = q* up to rounding. It changes θ and the
intercepts together, both in the units of q (a unit of θ_k moves q by a unit
at the feature's peak). That is the ``parameters`` metric; ``movement`` (the
smallest change of the whole movement) and ``demonstrations`` (the parameters
move as they vary between the demonstrations, ProMP-style) weight the same
closed form differently (:mod:`app.policy.correction`); ``auto`` picks the one
with the lowest leave-one-demonstration-out error, with the estimator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core import Primitive
from app.policy.conditions import Condition
from app.policy.correction import METRICS, MAX_MOVEMENT_PARAMETERS, pin_gain, pin_posture
from app.policy.regression import ESTIMATORS, ConditionRegressor
from app.policy.validate import PolicyError

__all__ = ["Policy", "Query", "OutOfRange", "fit_policy", "lodo_errors", "pin_posture", "relative_residual",
           "PHASE_GRID", "RANGE_MARGIN", "ESTIMATOR_CHOICES", "CORRECTION_CHOICES"]

FloatArray = NDArray[np.float64]
#: Points of the phase grid the leave-one-demonstration-out error and the std are taken on.
PHASE_GRID = 200
#: A context outside the demonstrations' range by more than this fraction of the range is refused.
RANGE_MARGIN = 0.25
ESTIMATOR_CHOICES = ("auto", *ESTIMATORS)
CORRECTION_CHOICES = ("auto", *METRICS)


def _targets(base: Primitive) -> FloatArray:
    """z_j = [θ_j; c_j] of every demonstration of a cLSDP primitive: (d, p + n)."""
    return np.column_stack([base.theta.T, base.intercepts.T])


def _trajectories(base: Primitive, Z: FloatArray, t: FloatArray) -> FloatArray:
    """q̂ (M, G, n) at times t (G,) for M parameter vectors Z (M, p + n) on base's features."""
    p = base.n_features
    blocks = base.design(t)                                  # (n, G, p), signs applied
    q = np.einsum("igp,mp->mgi", blocks, Z[:, :p])
    return q + Z[:, None, p:]


def relative_residual(q_hat: FloatArray, q: FloatArray) -> float:
    """‖q̂ − q‖_F / ‖q − mean_t q‖_F: the error relative to the movement's own variation."""
    den = float(np.linalg.norm(q - q.mean(axis=0)))
    num = float(np.linalg.norm(q_hat - q))
    return num / den if den > 0 else (0.0 if num == 0 else float("inf"))


@dataclass(frozen=True)
class OutOfRange:
    """One condition dimension of a context outside the demonstrations' range."""

    label: str
    value: float
    low: float
    high: float
    excess: float  # how far outside, as a fraction of the range (inf for a constant dimension)

    def describe(self) -> str:
        how = "any change" if not np.isfinite(self.excess) else f"{100 * self.excess:.0f} % of their range"
        return (f"{self.label} = {self.value:.6g} lies outside the demonstrations' "
                f"[{self.low:.6g}, {self.high:.6g}] by {how}")


@dataclass
class Query:
    """What a policy query returns.

    Attributes
    ----------
    primitive : Primitive
        A one-demonstration cLSDP primitive on the policy's features.
    context : ndarray, shape (m,)
    std : ndarray, shape (n,)
        Largest predictive std of each joint's q̂ over the movement [rad]
        (the parameters' std propagated through the features, parameters taken independent).
    correction : ndarray, shape (n,) or None
        For a posture condition: requested posture − the regression's q̂ before the correction [rad].
    outside : list of OutOfRange
    """

    primitive: Primitive
    context: FloatArray
    std: FloatArray
    correction: FloatArray | None
    outside: list[OutOfRange] = field(default_factory=list)


@dataclass(eq=False)
class Policy:
    """θ over task conditions, across the demonstrations of one cLSDP fit.

    Attributes
    ----------
    base : Primitive
        The cLSDP primitive (d demonstrations): features, θ (p, d), intercepts (n, d), signs.
    condition : Condition
        What c is (kind, labels, units).
    conditions : ndarray, shape (d, m)
        Each demonstration's condition.
    regressor : ConditionRegressor
        Fitted map c → z = [θ; c].
    selection : dict
        ``estimator`` (the one used), ``picked_by`` ("auto" or "given"), ``lodo``
        (leave-one-demonstration-out relative residual per estimator tried, mean and per demonstration).
    robot : str or None
        The robot the demonstrations were recorded on (its joint names are the base's).
    notes : list of str
    correction : {"parameters", "movement", "demonstrations"} or None
        Posture conditions: the metric of the least-change correction
        (:mod:`app.policy.correction`); None for other conditions.
    """

    base: Primitive
    condition: Condition
    conditions: FloatArray
    regressor: ConditionRegressor
    selection: dict[str, Any] = field(default_factory=dict)
    robot: str | None = None
    notes: list[str] = field(default_factory=list)
    correction: str | None = "parameters"
    _gain: Any = field(default=None, repr=False)

    @property
    def n_demos(self) -> int:
        return int(self.conditions.shape[0])

    @property
    def n_dims(self) -> int:
        """m, the condition's dimension."""
        return int(self.conditions.shape[1])

    @property
    def estimator(self) -> str:
        return self.regressor.estimator

    # ------------------------------------------------------------------ queries
    def check_context(self, c: Any) -> FloatArray:
        """``c`` as an (m,) float array (PolicyError for a wrong length or a non-finite value)."""
        arr = np.asarray(c, dtype=float).reshape(-1)
        if arr.shape[0] != self.n_dims:
            raise PolicyError(f"context has {arr.shape[0]} value(s), this policy's condition has {self.n_dims} "
                              f"({', '.join(self.condition.labels)})")
        if not np.all(np.isfinite(arr)):
            raise PolicyError("context contains NaN or infinity")
        return arr

    def outside(self, c: Any, margin: float = RANGE_MARGIN) -> list[OutOfRange]:
        """The dimensions where c lies outside the demonstrations' range by more than ``margin`` of it."""
        c = self.check_context(c)
        lo, hi = self.conditions.min(axis=0), self.conditions.max(axis=0)
        span = hi - lo
        dist = np.maximum(lo - c, 0.0) + np.maximum(c - hi, 0.0)
        scale = np.maximum(np.abs(lo), np.abs(hi))
        tiny = span <= 1e-9 * np.maximum(scale, 1.0)
        excess = np.where(tiny, np.where(dist > 1e-9 * np.maximum(scale, 1.0), np.inf, 0.0),
                          dist / np.where(tiny, 1.0, span))
        return [OutOfRange(self.condition.labels[i] if i < len(self.condition.labels) else f"c{i + 1}",
                           float(c[i]), float(lo[i]), float(hi[i]), float(excess[i]))
                for i in np.flatnonzero(excess > margin)]

    def predict(self, c: Any) -> tuple[FloatArray, FloatArray]:
        """Mean and std of z = [θ (p); intercepts (n)] at condition c: two (p + n,) arrays."""
        return self.regressor.predict(self.check_context(c))

    def query(self, c: Any, *, correct: bool = True) -> Query:
        """The primitive at condition c (an ordinary one-demonstration cLSDP primitive).

        Parameters
        ----------
        c : array_like, shape (m,)
        correct : bool
            For a start / end posture condition, make the primitive pass exactly
            through c at t_start / t_end (:func:`pin_posture`).
        """
        c = self.check_context(c)
        z, zs = self.regressor.predict(c)
        base, p = self.base, self.base.n_features
        correction = None
        if correct and self.condition.is_posture:
            K, A = self.pin()
            correction = c - A @ z
            z = z + K @ correction
        grid = np.linspace(base.t_start, base.t_end, PHASE_GRID)
        blocks = base.design(grid)                                     # (n, G, p)
        var = np.einsum("igp,p->gi", blocks ** 2, zs[:p] ** 2) + zs[p:] ** 2
        std = np.sqrt(var.max(axis=0))
        ctx = ", ".join(f"{v:.6g}" for v in c)
        prim = Primitive(
            method="clsdp", joint_names=base.joint_names, t_start=base.t_start, t_end=base.t_end,
            lambda1=base.lambda1, lambda2=base.lambda2, centers=base.centers, widths=base.widths,
            theta=z[:p, None], intercepts=z[p:, None], coupling="demo", signs=base.signs,
            ranking=base.ranking, penalties=base.penalties,
            metrics={"n_parameters": p, "n_features": p, "policy_std_max": std.tolist()},
            demonstrations=[{"source": f"policy query ({self.condition.spec} = [{ctx}])",
                             "policy_demonstrations": [str(d.get("source", "")) for d in base.demonstrations]}],
            notes=[*base.notes, f"predicted by a {self.estimator} policy over {self.condition.describe()} "
                   f"from {self.n_demos} demonstrations at [{ctx}]"]
            + ([f"corrected to {self.condition.kind} exactly at the requested posture (least change of the "
                f"{self.correction}, max |Δq| there "
                f"{float(np.abs(correction).max()):.3g} rad)"] if correction is not None else []),
        )
        return Query(primitive=prim, context=c, std=std, correction=correction, outside=self.outside(c))

    def samples(self, c: Any, k: int = 8, *, points: int = 100, seed: int = 0, correct: bool = True) -> FloatArray:
        """k joint trajectories drawn from the predictive distribution at c: (k, points, n) [rad].

        Each parameter is drawn independently from N(mean, std²) (the query's
        model of the uncertainty), then corrected like :meth:`query` (a posture
        condition is met by every sample); evaluated on ``points`` times over
        [t_start, t_end]. For showing the spread, not for statistics.
        """
        c = self.check_context(c)
        z, zs = self.regressor.predict(c)
        Zs = z + zs * np.random.default_rng(seed).standard_normal((int(k), z.shape[0]))
        if correct and self.condition.is_posture:
            K, A = self.pin()
            Zs = Zs + (c[None, :] - Zs @ A.T) @ K.T
        grid = np.linspace(self.base.t_start, self.base.t_end, int(points))
        return _trajectories(self.base, Zs, grid)

    def pin(self) -> tuple[FloatArray, FloatArray]:
        """The posture correction's gain K (P × n) and posture row A (n × P), computed once."""
        if self._gain is None:
            t_pin = self.base.t_start if self.condition.kind == "start" else self.base.t_end
            self._gain = pin_gain(self.base, t_pin, self.correction or "parameters", _targets(self.base))
        return self._gain

    def demonstration_parameters(self) -> FloatArray:
        """z_j = [θ_j; c_j] of every demonstration: (d, p + n)."""
        return _targets(self.base)


def corrections_for(base: Primitive, condition: Condition, correction: str) -> tuple[str | None, ...]:
    """The correction metrics to try: none for a non-posture condition, all (that fit) for ``auto``."""
    if not condition.is_posture:
        return (None,)
    if correction != "auto":
        return (correction,)
    big = base.n_features + base.n_joints > MAX_MOVEMENT_PARAMETERS
    few = base.n_demos < 3  # held out, one demonstration has no covariance to move along
    return tuple(k for k in METRICS if not (big and k == "movement") and not (few and k == "demonstrations"))


def lodo_errors(base: Primitive, C: FloatArray, refs: FloatArray, estimator: str, condition: Condition,
                *, alpha: float | None = None, kernel: dict[str, float] | None = None,
                corrections: tuple[str | None, ...] = ("parameters",)) -> dict[str | None, FloatArray]:
    """Leave-one-demonstration-out relative residual of each demonstration, per correction: {kind: (d,)}.

    The regression is refitted on the other d − 1 demonstrations' (C, z) and
    queried at the held-out one's condition (for a posture condition corrected
    to it with each metric in ``corrections``, the ``demonstrations`` metric from
    the others' parameters); its q̂ on the phase grid is compared with the
    held-out demonstration ``refs[j]`` (G, n) by :func:`relative_residual`. The
    features stay those of ``base`` (fitted on all d: this chooses the
    regression and the correction, not the features). ``kernel`` fixes the GP's
    hyper-parameters (by default those of the GP fitted on all d: leave-one-out
    with fixed hyper-parameters, Rasmussen & Williams §5.4.2), so each held-out
    fit is one Cholesky factorisation.
    """
    Z = _targets(base)
    if estimator == "gp" and kernel is None:
        kernel = ConditionRegressor("gp").fit(C, Z).kernel_params()
    d = Z.shape[0]
    grid = np.linspace(base.t_start, base.t_end, refs.shape[1])
    t_pin = base.t_start if condition.kind == "start" else base.t_end
    if not condition.is_posture:
        corrections = (None,)
    out = {k: np.empty(d) for k in corrections}
    fixed = {k: pin_gain(base, t_pin, k) for k in corrections if k in ("parameters", "movement")}
    for j in range(d):  # d small fits: the loop is over demonstrations, not samples
        keep = np.arange(d) != j
        reg = ConditionRegressor(estimator, alpha=alpha, kernel=kernel).fit(C[keep], Z[keep])
        z0, _ = reg.predict(C[j])
        for k in corrections:
            z = z0
            if k is not None:
                K, A = fixed[k] if k in fixed else pin_gain(base, t_pin, k, Z[keep])
                z = z0 + K @ (C[j] - A @ z0)
            out[k][j] = relative_residual(_trajectories(base, z[None], grid)[0], refs[j])
    return out


def fit_policy(base: Primitive, condition: Condition, C: Any, *, estimator: str = "auto",
               refs: Any = None, robot: str | None = None, alpha: float | None = None,
               correction: str = "auto") -> Policy:
    """Fit a policy from a cLSDP primitive and each demonstration's condition.

    Parameters
    ----------
    base : Primitive
        A cLSDP primitive (``method == "clsdp"``) of d ≥ 2 demonstrations.
    condition : Condition
        With labels (from :func:`~app.policy.conditions.conditions_of` or
        :func:`~app.policy.conditions.read_condition_csv`).
    C : array_like, shape (d, m)
        The demonstrations' conditions, in the order of θ's columns.
    estimator : {"auto", "ridge", "gp"}
        ``auto``: the one with the lower mean leave-one-demonstration-out error
        (:func:`lodo_errors`; ridge on a tie).
    refs : array_like, shape (d, G, n), optional
        The demonstrations on a phase grid of G points over [t_start, t_end]
        for that error (default: the base's own fits of them).
    robot : str, optional
    alpha : float, optional
        Ridge's α (default: by leave-one-out).
    correction : {"auto", "parameters", "movement", "demonstrations"}
        Posture conditions: the metric of the exact-posture correction
        (:mod:`app.policy.correction`); ``auto`` picks it with the estimator by
        the same leave-one-demonstration-out error.

    Returns
    -------
    Policy
    """
    if not isinstance(base, Primitive) or base.method != "clsdp":
        raise PolicyError("a policy needs a cLSDP primitive (method 'clsdp': one θ column per demonstration)")
    if estimator not in ESTIMATOR_CHOICES:
        raise PolicyError(f"estimator {estimator!r}: expected one of {ESTIMATOR_CHOICES}")
    if correction not in CORRECTION_CHOICES:
        raise PolicyError(f"correction {correction!r}: expected one of {CORRECTION_CHOICES}")
    if correction == "demonstrations" and base.n_demos < 3 and condition.is_posture:
        raise PolicyError("the demonstrations correction needs at least 3 demonstrations (2 held in, 1 out)")
    d = base.n_demos
    if d < 2:
        raise PolicyError(f"a policy needs at least 2 demonstrations, got {d}")
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or C.shape[0] != d:
        raise PolicyError(f"conditions have shape {C.shape}, expected ({d}, m): one row per demonstration")
    if C.shape[1] < 1:
        raise PolicyError("conditions have no dimension")
    if len(condition.labels) not in (0, C.shape[1]):
        raise PolicyError(f"the condition has {len(condition.labels)} labels for {C.shape[1]} dimensions")
    bad = np.argwhere(~np.isfinite(C))
    if bad.size:
        j, i = bad[0]
        raise PolicyError(f"condition of demonstration {j + 1}, dimension {i + 1}: {C[j, i]} is not a finite number")
    if condition.is_posture and C.shape[1] != base.n_joints:
        raise PolicyError(f"a {condition.kind} posture has {base.n_joints} values (one per joint), got {C.shape[1]}")
    if not condition.labels:
        condition = Condition(condition.kind, condition.frame, condition.time,
                              tuple(f"c{i + 1}" for i in range(C.shape[1])), condition.units)
    G = PHASE_GRID
    if refs is None:
        grid = np.linspace(base.t_start, base.t_end, G)
        refs = np.stack([base.evaluate(grid, demo=j) for j in range(d)])
    refs = np.asarray(refs, dtype=float)
    tried = ESTIMATORS if estimator == "auto" else (estimator,)
    full = {e: ConditionRegressor(e, alpha=alpha).fit(C, _targets(base)) for e in tried}
    kinds = corrections_for(base, condition, correction)
    lodo = {e: lodo_errors(base, C, refs, e, condition, alpha=alpha, corrections=kinds,
                           kernel=full[e].kernel_params() if e == "gp" else None) for e in tried}
    means = {(e, k): float(np.mean(v)) for e, per in lodo.items() for k, v in per.items()}
    chosen, chosen_k = min(means, key=lambda ek: (means[ek], tried.index(ek[0]), kinds.index(ek[1])))
    best = {e: min(kinds, key=lambda k: (means[(e, k)], kinds.index(k))) for e in tried}
    selection = {
        "estimator": chosen, "picked_by": "auto" if estimator == "auto" else "given", "correction": chosen_k,
        "correction_picked_by": None if chosen_k is None else ("auto" if correction == "auto" else "given"),
        "lodo": {e: {"mean": means[(e, best[e])], "per_demo": lodo[e][best[e]].tolist(), "correction": best[e],
                     **({"by_correction": {str(k): means[(e, k)] for k in kinds}} if kinds != (None,) else {})}
                 for e in tried}}
    return Policy(base=base, condition=condition, conditions=C.copy(), regressor=full[chosen], selection=selection,
                  robot=robot, correction=chosen_k)
