"""LSDP and CoupledLSDP: learning sparse, ranked movement primitives.

Koç & Peters, *Learning to Serve*, RA-L 2019, Algorithms 1 and 2. Both
estimators minimise eq. (1)

    f(θ, β) = ‖Q − Ψ(β)θ − 1c‖²_F + λ1 ‖θ‖_21 + λ2 ‖Ψ̈(β)θ‖²_F

over the coefficients θ, the Gaussian features β = (μ, σ²) and unpenalised
intercepts c. ``intercept="fit"`` (default) eliminates c exactly by centring
both the data and Ψ's columns; ``intercept="mean"`` uses the paper's per-joint
means of q (METHOD-NOTES #7).

- :class:`LSDP` (one demonstration): Q is N × n (columns = joints), one set of
  k features is shared by all joints, θ is k × n and a row of θ is a feature
  (‖θ‖_21 groups the rows, METHOD-NOTES #5).
- :class:`CoupledLSDP` (d demonstrations): every joint i has its own
  (μ_i, σ²_i) for each of p features; the joints are stacked vertically
  (Q is Nn × d) and θ (p × d) is shared by all joints, so the number of
  parameters p does not depend on the number of joints.

Which λ's (``penalty``)
-----------------------
``penalty="relative"`` (default): the λ's are scale-free (:mod:`app.core.scaling`):
``lambda1`` is λ1 / λ1_max (λ1_max = the λ1 at which every start feature
leaves), ``lambda2`` is λ2 / T⁴ (T = duration [s]: the penalty in normalised
time). A fit is then the same for q in rad, deg, mm or m, for any duration
and (for the same curve) any sample rate. ``penalty="raw"``: the paper's
eq. (1) numbers (t in s, q in the data's units). The fitted ``lambda1_``,
``lambda2_`` and the model file's ``lambda1``/``lambda2`` are always raw
(eq. (1)); ``lambda1_relative_``, ``lambda2_relative_``, ``lambda1_max_`` and
the model file's ``penalties`` give the other side, exactly.

The algorithm
-------------
The fit runs in normalised units (u = (t − t0)/T, ‖Y‖_F = 1), so every
tolerance and bound is relative (:mod:`app.core.engine`). Start: a uniform
grid of Gaussians (σ = 1.5 × spacing) whose size adapts to the movement
(:mod:`app.core.start`: the grid grows while its ridge fit at λ2 is above
what the penalty allows), one Elastic Net solved to its optimality
conditions (:func:`app.core.enet.elastic_net`), Prune. Each iteration then
moves the survivors' (μ, log σ², θ) by Levenberg–Marquardt (:mod:`app.core.lm`;
``optimizer="l-bfgs-b"``/``"bfgs"`` run scipy's quasi-Newton methods instead),
solves the Elastic Net at the new features and prunes, and optionally
rescales the λ's (``rescale=True``, Algorithm 1 line 12, unstable:
METHOD-NOTES #4). It stops when eq. (1) changes by less than ``tol`` relative.
A fit that ends at its iteration cap, on a non-finite value, on a rejected
step or with every feature pruned says so in ``history_[-1]["stop"]``,
``stop_reason_`` and a :class:`FitWarning` that says what to change.

Design choices (measured, see tests/benchmarks/bench_lsdp.py)
--------------------------------------------------------------
- **Levenberg–Marquardt on (μ, log σ², θ)**: eq. (1) with a fixed support is
  a sum of squares plus a smooth group norm; the Gauss–Newton matrix is cheap
  to form from the features' derivatives and converges in tens of iterations
  where L-BFGS-B needed hundreds of evaluations (each with an inner Elastic
  Net projection). scipy's dense BFGS is O(P³) per iteration here
  (METHOD-NOTES #2); ``optimizer="bfgs"`` runs it (the benchmark's "plain
  pipeline").
- **log σ²**, bounded to σ ∈ [dt/2, 2T] (METHOD-NOTES #3).
- **Single-threaded BLAS** inside ``fit`` (threadpoolctl): the matrices are small.
- **Fixed penalties by default** (``rescale=False``).
- **cLSDP start**: shared features plus a private copy per joint (switched
  off for the others by a centre far before the data, the way a shared
  coefficient is switched off, METHOD-NOTES #8), so mirrored joints
  (q2 = −q1, whose sum cancels) are fitted too.

Default λ's (relative)
----------------------
LSDP: ``lambda1 = 1e-3``, ``lambda2 = 2.7e-6``; cLSDP: ``lambda1 = 5e-3``,
``lambda2 = 3e-6``. On the WAM serves (T ≈ 1 s, q in rad, N = 500) these are
close to the former raw defaults (λ1 = 0.1 / 1.0 raw, λ1_max ≈ 90–180):
λ2 sets where on the residual/acceleration frontier the fit lands, a small
λ1 keeps the group-lasso shrinkage from pushing the fit off it while
pruning what the adaptive start does not need.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from .basis import rbf_design
from .engine import (Engine, State, _cost_of, _feat, _flatten, _grads_beta,  # noqa: F401 (re-exported)
                     _stack)
from .lm import OFF_CENTRE
from .metrics import table1
from .primitive import Primitive
from .ranking import Ranking, regularisation_path
from .scaling import check_penalty_mode, lambda1_max, penalties_record
from .start import clsdp_start, lsdp_start
from .validation import array_provenance, check_joint_names, check_trajectory

__all__ = ["LSDP", "CoupledLSDP", "FitWarning", "resample_normalised"]

FloatArray = NDArray[np.float64]
Callback = Callable[[dict], Any]

#: Default relative penalties (λ1/λ1_max, λ2/T⁴) per estimator.
LSDP_DEFAULTS = (1e-3, 2.7e-6)
CLSDP_DEFAULTS = (5e-3, 3e-6)


class FitWarning(UserWarning):
    """A fit ended in a way the user should know about (cap, non-finite value, no features)."""


# --------------------------------------------------------------------------- validation
def _check_lambdas(lambda1: float, lambda2: float, tol: float, max_iter: int) -> None:
    for name, v in (("lambda1", lambda1), ("lambda2", lambda2)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter!r}")


_ADVICE = {
    "max_iter": "raise max_iter (or tol), or re-fit warm-started from this model (warm_start_from=...)",
    "stalled": "the feature step found no lower cost; try another start (init_jitter, random_state) "
               "or optimizer='lm'",
    "non-finite": "the last finite state is kept; check the data for extreme values or lower the λ's",
}


def _warn_stop(name: str, stop: str, history: list[dict], tol: float, max_iter: int) -> None:
    """A FitWarning for a fit that did not converge (what happened and what to change)."""
    if stop in ("converged", "callback", "all features pruned"):
        return
    if stop == "max_iter":
        change = ""
        if len(history) >= 2:
            a, b = history[-2]["cost"], history[-1]["cost"]
            change = f" (last relative change of eq. (1) {abs(a - b) / max(abs(a), 1e-300):.2g} > tol={tol:g})"
        msg = f"{name} stopped at max_iter={max_iter} before converging{change}; {_ADVICE['max_iter']}"
    else:
        msg = f"{name} stopped early ({stop}); {_ADVICE.get(stop, '')}"
    warnings.warn(msg, FitWarning, stacklevel=4)


def resample_normalised(grid: FloatArray, t: FloatArray, q: FloatArray) -> FloatArray:
    """Resample a demonstration onto ``grid`` in normalised time (linear interpolation).

    Both time axes are mapped to [0, 1] (first sample → 0, last → 1), so a
    demonstration of another length or duration is stretched onto the grid;
    this is how :class:`CoupledLSDP` puts demonstrations on one grid.

    Parameters
    ----------
    grid : ndarray, shape (M,)
        Target times [s], increasing.
    t : ndarray, shape (N,)
        The demonstration's times [s], strictly increasing.
    q : ndarray, shape (N, n)
        Its joint angles [rad].

    Returns
    -------
    ndarray, shape (M, n)
    """
    u_grid = (grid - grid[0]) / (grid[-1] - grid[0])
    u = (t - t[0]) / (t[-1] - t[0])
    return np.column_stack([np.interp(u_grid, u, q[:, i]) for i in range(q.shape[1])])


# --------------------------------------------------------------------------- estimators
class _BaseLSDP:
    """Shared options and helpers of :class:`LSDP` and :class:`CoupledLSDP`."""

    _defaults = LSDP_DEFAULTS
    _method = "lsdp"

    def __init__(
        self,
        lambda1: float | None = None,
        lambda2: float | None = None,
        *,
        penalty: str = "relative",
        tol: float = 1e-4,
        max_iter: int = 30,
        rescale: bool = False,
        init: str = "grid",
        n_init: int | None = None,
        init_slack: float = 0.05,
        init_width_factor: float = 1.5,
        init_jitter: float = 0.0,
        optimizer: str = "lm",
        theta_step: str = "varpro",
        beta_max_iter: int | None = 100,
        warm_max_iter: int | None = None,
        precondition: bool = False,
        beta_ftol: float = 1e-9,
        enet_max_iter: int = 2000,
        enet_tol: float = 1e-7,
        compute_ranking: bool = True,
        intercept: str = "fit",
        random_state: int | np.random.Generator | None = None,
        joint_names: Sequence[str] | None = None,
    ) -> None:
        self.lambda1 = self._defaults[0] if lambda1 is None else lambda1
        self.lambda2 = self._defaults[1] if lambda2 is None else lambda2
        self.penalty = penalty
        self.tol = tol
        self.max_iter = max_iter
        self.rescale = rescale
        self.init = init
        self.n_init = n_init
        self.init_slack = init_slack
        self.init_width_factor = init_width_factor
        self.init_jitter = init_jitter
        self.optimizer = optimizer
        self.theta_step = theta_step
        self.beta_max_iter = beta_max_iter
        self.warm_max_iter = warm_max_iter
        self.precondition = precondition
        self.beta_ftol = beta_ftol
        self.enet_max_iter = enet_max_iter
        self.enet_tol = enet_tol
        self.compute_ranking = compute_ranking
        self.intercept = intercept
        self.random_state = random_state
        self.joint_names = joint_names

    # ------------------------------------------------------------------ helpers
    def _validate_params(self) -> None:
        _check_lambdas(float(self.lambda1), float(self.lambda2), float(self.tol), int(self.max_iter))
        check_penalty_mode(self.penalty)
        if self.intercept not in ("fit", "mean"):
            raise ValueError(f"intercept must be 'fit' or 'mean', got {self.intercept!r}")
        if self.init not in ("grid", "per-sample"):
            raise ValueError(f"init must be 'grid' or 'per-sample', got {self.init!r}")
        if self.n_init is not None and int(self.n_init) < 1:
            raise ValueError(f"n_init must be >= 1 or None (adaptive), got {self.n_init!r}")
        if not self.init_width_factor > 0:
            raise ValueError(f"init_width_factor must be > 0, got {self.init_width_factor!r}")
        if not (np.isfinite(self.init_slack) and self.init_slack >= 0):
            raise ValueError(f"init_slack must be >= 0, got {self.init_slack!r}")
        if self.theta_step not in ("varpro", "joint", "fixed"):
            raise ValueError(f"theta_step must be 'varpro', 'joint' or 'fixed', got {self.theta_step!r}")
        if str(self.optimizer).lower() not in ("lm", "l-bfgs-b", "bfgs"):
            raise ValueError(f"optimizer must be 'lm', 'l-bfgs-b' or 'bfgs', got {self.optimizer!r}")

    def _penalties(self, t: FloatArray, q: Any) -> tuple[float, float, float, float, float]:
        """(raw λ1, raw λ2, relative λ1, relative λ2, λ1_max) for these data."""
        T = float(t[-1] - t[0])
        l1max = lambda1_max(t, q, self._method, self.intercept)
        if self.penalty == "relative":
            r1, r2 = float(self.lambda1), float(self.lambda2)
            return r1 * l1max, r2 * T ** 4, r1, r2, l1max
        l1, l2 = float(self.lambda1), float(self.lambda2)
        return l1, l2, (l1 / l1max if l1max > 0 else 0.0), l2 / T ** 4, l1max

    def _jitter(self, C: FloatArray, spacing: float) -> FloatArray:
        if self.init_jitter <= 0:
            return C
        rng = np.random.default_rng(self.random_state)
        on = C > 0.5 * OFF_CENTRE
        return np.where(on, C + rng.uniform(-1, 1, C.shape) * self.init_jitter * spacing, C)

    def _solve(self, t: FloatArray, Yb: FloatArray, q_scale: float, st0: Any,
               warm: bool, callback: Callback | None, lam_raw: tuple[float, float]
               ) -> tuple[State, list[dict], float, float, str]:
        """Run the engine on normalised data; returns the normalised state and raw λ's."""
        T = float(t[-1] - t[0])
        u = (t - t[0]) / T
        eng = Engine(self, u, Yb / q_scale, units=(q_scale, T))
        st, history, l1n, l2n, stop = eng.run(st0, callback, warm, lam_raw[0] / q_scale,
                                              lam_raw[1] / T ** 4)
        return st, history, l1n * q_scale, l2n * T ** 4, stop

    def _finish(self, stop: str, history: list[dict], penalties: dict, constant: bool) -> None:
        self.stop_reason_ = stop
        name = type(self).__name__
        if constant:
            warnings.warn(f"{name}: the data is constant (no joint moves); the primitive is that "
                          "constant, with no features", FitWarning, stacklevel=4)
        elif stop == "all features pruned" or self.n_features_ == 0:
            warnings.warn(
                f"{name}: every feature was pruned (λ1 = {self.lambda1_:.4g} raw, "
                f"{penalties['lambda1_relative']:.4g} × λ1_max = {penalties['lambda1_max']:.4g}); the "
                "primitive is constant. Lower lambda1 (relative λ1 < 1 keeps at least one feature)",
                FitWarning, stacklevel=4)
        else:
            _warn_stop(name, stop, history, float(self.tol), int(self.max_iter))

    def _ranking(self, X: FloatArray, Xdd: FloatArray, Y: FloatArray, lambda1: float,
                 lambda2: float) -> Ranking | None:
        """Regularisation-path ranking of the final features (None if disabled or k = 0)."""
        if not self.compute_ranking or X.shape[1] == 0:
            return None
        return regularisation_path(X, Xdd, Y, lambda1=lambda1, lambda2=lambda2)

    def _check_fitted(self) -> None:
        if not hasattr(self, "state_"):
            raise ValueError(f"this {type(self).__name__} is not fitted yet; call fit(t, q) first")

    def _warm_state(self, warm_start_from: Any, n: int, m: int, coupled: bool, t0: float,
                    T: float, q_scale: float) -> State:
        """The start from a fitted model or Primitive, in normalised units."""
        src = getattr(warm_start_from, "primitive_", warm_start_from)
        try:
            C = np.asarray(src.centers, float)
            S = np.asarray(src.widths, float)
            theta = np.asarray(src.theta, float)
        except AttributeError as exc:
            raise ValueError("warm_start_from must be a Primitive or a fitted LSDP/CoupledLSDP") from exc
        if C.ndim != 2 or C.shape[0] != n:
            raise ValueError(f"warm_start_from has centres for {C.shape[0] if C.ndim == 2 else '?'} "
                             f"joints, the data has {n}")
        if theta.shape != (C.shape[1], m):
            raise ValueError(f"warm_start_from has theta of shape {theta.shape}, expected "
                             f"({C.shape[1]}, {m}) for these data")
        if not coupled:
            C, S = C[:1], S[:1]
        Cn = (C - t0) / T
        Cn = np.where(Cn < 0.5 * OFF_CENTRE, OFF_CENTRE, Cn)
        return State(Cn, S / T ** 2, theta / q_scale)

    def _start_state(self, u: FloatArray, Yn: FloatArray, l1n: float, l2n: float, n_blocks: int, m: int
                     ) -> tuple[State, int]:
        """Cold start in normalised units: per-sample, or the (adaptive) grid."""
        center = self.intercept == "fit"
        if self.init == "per-sample":
            du = float(np.median(np.diff(u)))
            c = u.copy()
            s = np.full(c.shape, (10.0 * du * self.init_width_factor) ** 2)
            C, S, k = np.tile(c, (n_blocks, 1)), np.tile(s, (n_blocks, 1)), c.size
        elif self._method == "clsdp":
            C, S, k = clsdp_start(u, Yn, l1n, l2n, center, float(self.init_slack), self.n_init,
                                  float(self.init_width_factor), private=bool(self.private_start))
        else:
            c, s, k = lsdp_start(u, Yn[0], l1n, l2n, center, float(self.init_slack), self.n_init,
                                 float(self.init_width_factor))
            C, S = c[None], s[None]
        C = self._jitter(C, 1.0 / max(k - 1, 1))
        return State(C, S, np.zeros((C.shape[1], m))), k


def _is_constant(Y: FloatArray, q: FloatArray) -> tuple[bool, float]:
    """(data constant?, ‖Y‖_F) for centred data Y of q."""
    scale = float(np.sqrt(np.sum(Y * Y)))
    return scale <= 1e-12 * max(float(np.sqrt(np.sum(q * q))), 1e-300), scale


_PARAMS_DOC = """
    Parameters
    ----------
    lambda1 : float, optional
        Group-sparsity penalty. With ``penalty="relative"`` (default) the
        fraction of λ1_max (0 ≤ λ1 < 1 keeps at least one feature; default
        {l1:g}); with ``penalty="raw"`` eq. (1)'s λ1 [units of q × samples].
    lambda2 : float, optional
        Acceleration penalty. Relative: λ2 / T⁴ (T = duration [s]; default
        {l2:g}); raw: eq. (1)'s λ2 [s⁴].
    penalty : {{"relative", "raw"}}, default "relative"
        Which λ's are given (module docstring; :mod:`app.core.scaling`).
    tol : float, default 1e-4
        Stop when eq. (1) changes by less than ``tol`` relative.
    max_iter : int, default 30
        Maximum number of outer iterations (reaching it is warned about).
    rescale : bool, default False
        Algorithm 1 line 12: λ_i ← λ_i r_k²/r_{{k−1}}² (unstable, METHOD-NOTES #4).
    init : {{"grid", "per-sample"}}, default "grid"
        Over-parameterised start: a uniform grid, or one centre per sample.
    n_init : int or None, default None
        Grid size; None adapts it to the movement (:mod:`app.core.start`).
    init_slack : float, default 0.05
        The adaptive grid grows until its ridge cost at λ2 is within
        (1 + slack) of the densest candidate grid's.
    init_width_factor : float, default 1.5
        Initial σ = factor × grid spacing (for "per-sample": × 10 spacings).
    init_jitter : float, default 0.0
        Uniform perturbation of the initial centres (fraction of the spacing),
        drawn from ``random_state``.
    optimizer : {{"lm", "l-bfgs-b", "bfgs"}}, default "lm"
        Feature step: Levenberg–Marquardt on (μ, log σ², θ), or scipy's
        quasi-Newton methods on (μ, log σ²) (with ``theta_step``).
    theta_step : {{"varpro", "joint", "fixed"}}, default "varpro"
        Quasi-Newton optimizers only: what θ does while (μ, log σ²) are
        optimised (exact Elastic Net optimum, jointly optimised, or fixed as
        in the paper).
    beta_max_iter : int or None, default 100
        Cap on feature-step iterations per outer iteration.
    warm_max_iter : int or None, default None
        Outer iterations of a warm-started re-fit (None: until converged).
    precondition : bool, default False
        Quasi-Newton optimizers: scale the variables by the Gauss–Newton diagonal.
    beta_ftol : float, default 1e-9
        The feature step stops when it predicts a decrease below ``beta_ftol`` × f.
    enet_max_iter, enet_tol : int, float
        Coordinate-descent cap and tolerance of the Elastic Net.
    compute_ranking : bool, default True
        Compute the regularisation-path ranking after the fit.
    intercept : {{"fit", "mean"}}, default "fit"
        "fit": an unpenalised intercept per joint, eliminated exactly by
        centring Ψ's columns too; "mean": the paper's per-joint mean of q.
    random_state : int, Generator or None
        Seed for ``init_jitter``.
    joint_names : sequence of str, optional
        Names for the Primitive (default q1 … qn).
"""


class LSDP(_BaseLSDP):
    __doc__ = """Learning Sparse Demonstration Primitives (Algorithm 1), one demonstration.
""" + _PARAMS_DOC.format(l1=LSDP_DEFAULTS[0], l2=LSDP_DEFAULTS[1]) + """
    Attributes
    ----------
    n_features_ : int
        Surviving features k (the model has k × n parameters).
    centers_, widths_ : ndarray, shape (k,)
        μ [s] and σ² [s²] of the features.
    theta_ : ndarray, shape (k, n)
    intercepts_ : ndarray, shape (n,)
        Per-joint offsets: the fitted unpenalised intercept (``intercept="fit"``)
        or the per-joint mean of q (``"mean"``).
    lambda1_, lambda2_ : float
        The raw eq. (1) penalties used (after rescaling, if any).
    lambda1_relative_, lambda2_relative_, lambda1_max_ : float
        The same as λ1/λ1_max and λ2/T⁴, and λ1_max.
    n_init_ : int
        The start grid's size.
    history_ : list of dict
        One dict per iteration: iteration, cost, residual, relative_residual,
        n_features, seconds, lambda1, lambda2 (raw), stop (None, or why the
        fit ended).
    stop_reason_ : str
        "converged", "max_iter", "stalled", "non-finite", "callback",
        "all features pruned" or "constant data".
    primitive_ : Primitive
    ranking_ : Ranking or None
    """

    def fit(self, t: ArrayLike, q: ArrayLike, callback: Callback | None = None,
            warm_start_from: Any = None, demonstration: dict | None = None) -> "LSDP":
        """Fit to one demonstration.

        Parameters
        ----------
        t : array_like, shape (N,)
            Sample times [s], strictly increasing, N ≥ 2.
        q : array_like, shape (N, n)
            Joint positions (rad, or any unit: the relative λ's are unit-free).
        callback : callable, optional
            Called after every iteration with the ``history_`` dict; returning
            False stops the fit (the model is then the last completed state).
        warm_start_from : Primitive or fitted LSDP, optional
            Start from its centres, widths and θ instead of the grid (used to
            re-fit quickly after a change of λ1/λ2).
        demonstration : dict, optional
            Provenance stored in ``primitive_.demonstrations`` (keys source,
            recording_id, start, stop, n_samples).

        Returns
        -------
        self
        """
        # The matrices are small: multi-threaded BLAS only adds synchronisation overhead.
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(t, q, callback, warm_start_from, demonstration)

    def _fit(self, t: ArrayLike, q: ArrayLike, callback: Callback | None,
             warm_start_from: Any, demonstration: dict | None = None) -> "LSDP":
        """Implementation of :meth:`fit`."""
        self._validate_params()
        t, q = check_trajectory(t, q)
        N, n = q.shape
        names = check_joint_names(self.joint_names, n)
        t_start = time.perf_counter()
        mean = q.mean(axis=0)
        Y = q - mean
        constant, q_scale = _is_constant(Y, q)
        T = float(t[-1] - t[0])
        l1, l2, r1, r2, l1max = self._penalties(t, q)
        center = self.intercept == "fit"
        self.n_init_ = 0
        if constant:
            st = State(np.zeros((1, 0)), np.zeros((1, 0)), np.zeros((0, n)))
            stop = "constant data"
            history = [{"iteration": 1, "cost": 0.0, "residual": 0.0, "relative_residual": 0.0,
                        "n_features": 0, "seconds": 0.0, "lambda1": l1, "lambda2": l2, "stop": stop}]
            if callback is not None:
                callback(dict(history[0]))
            lam1, lam2 = l1, l2
        else:
            u = (t - t[0]) / T
            if warm_start_from is not None:
                st0 = self._warm_state(warm_start_from, n, n, False, float(t[0]), T, q_scale)
                warm = True
            else:
                st0, self.n_init_ = self._start_state(u, (Y / q_scale)[None], l1 / q_scale, l2 / T ** 4, 1, n)
                warm = False
            st_n, history, lam1, lam2, stop = self._solve(t, Y[None], q_scale, st0, warm, callback, (l1, l2))
            # back to the user's units: μ = t0 + T u, σ² = T² s, θ = ‖Y‖ θ̂
            st = State(t[0] + T * st_n.C, T * T * st_n.S, q_scale * st_n.theta)
        self.state_ = st
        self.history_ = history
        # intercept = mean(q) − mean_t(Ψ)θ  (the exact unpenalised intercept)
        if center and st.C.shape[1]:
            mean = mean - rbf_design(t, st.C[0], st.S[0]).mean(axis=0) @ st.theta
        self.intercepts_ = mean
        self.centers_ = st.C[0].copy()
        self.widths_ = st.S[0].copy()
        self.theta_ = st.theta.copy()
        self.n_features_ = int(st.C.shape[1])
        self.lambda1_, self.lambda2_ = lam1, lam2
        self.lambda1_max_ = l1max
        self.lambda1_relative_ = lam1 / l1max if l1max > 0 else 0.0
        self.lambda2_relative_ = lam2 / T ** 4
        pen = penalties_record(self.penalty, self.lambda1_relative_, self.lambda2_relative_, l1max, T)
        psi, pdd = _feat(t, st.C, st.S, center)
        self.ranking_ = self._ranking(*_flatten(psi, pdd), Y, lam1, lam2)
        cost, _, _ = _cost_of(Y[None] - psi @ st.theta, pdd @ st.theta, st.theta, lam1, lam2)
        self.fit_seconds_ = time.perf_counter() - t_start
        k = self.n_features_
        notes = [] if not self.rescale else ["penalties rescaled during the fit (rescale=True)"]
        if stop not in ("converged", "callback"):
            notes.append(f"fit ended: {stop}")
        prim = Primitive(
            method="lsdp", joint_names=names, t_start=float(t[0]), t_end=float(t[-1]),
            lambda1=lam1, lambda2=lam2,
            centers=np.tile(self.centers_, (n, 1)), widths=np.tile(self.widths_, (n, 1)),
            theta=self.theta_, intercepts=mean[:, None], coupling="joint",
            ranking=None if self.ranking_ is None else self.ranking_.to_dict(),
            demonstrations=[dict(demonstration) if demonstration is not None else array_provenance(N)],
            notes=notes,
        )
        _set_penalties(prim, pen)
        m = table1(prim, t, q)  # the Table-1 norms, as for every other estimator
        self.primitive_ = replace(prim, metrics={
            "n_parameters": k * n, "n_features": k, "residual_norm": m["residual_norm"],
            "relative_residual": m["residual_norm"] / q_scale if q_scale > 0 else 0.0,
            "velocity_norm": m["velocity_norm"], "acceleration_norm": m["acceleration_norm"],
            "cost": cost, "n_iterations": len(history), "fit_seconds": self.fit_seconds_,
            "stop": stop})
        self._finish(stop, history, pen, constant)
        return self

    def predict(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """q̂ (``derivative=0``), q̇ or q̈ at times ``t``; shape (N, n)."""
        self._check_fitted()
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t must be 1-D, got shape {t.shape}")
        out = rbf_design(t, self.centers_, self.widths_, derivative) @ self.theta_
        if derivative == 0:
            out = out + self.intercepts_
        return out


def _set_penalties(prim: Primitive, pen: dict) -> None:
    """Record which λ's were given (the model file's ``penalties``, if the schema has it)."""
    if hasattr(prim, "penalties"):
        prim.penalties = pen
    else:
        prim.notes = list(prim.notes) + [
            f"penalties given as {pen['mode']}: λ1 = {pen['lambda1_relative']:.6g} × λ1_max "
            f"({pen['lambda1_max']:.6g}), λ2 = {pen['lambda2_relative']:.6g} × T⁴ (T = {pen['time_scale']:.6g} s)"]


class CoupledLSDP(_BaseLSDP):
    __doc__ = """Coupled LSDP (Algorithm 2): d demonstrations, θ shared by all joints.

    Same parameters as :class:`LSDP` (default λ's {l1:g}, {l2:g} relative),
    plus ``private_start``. Every joint i has its own centres and widths for
    each of the p features; θ (p × d) has one column per demonstration, and
    the parameter count p is independent of the number of joints.

    private_start : bool, default True
        Start with a private copy of the grid per joint besides the shared
        one, so that joints that cancel (q2 = −q1) are fitted too.

    Attributes
    ----------
    n_features_ : int
        p, the rows of θ (the parameter count of the paper's Table 1).
    centers_, widths_ : ndarray, shape (n, p)
        A centre far before the data (1000 durations) switches that feature
        off for that joint.
    theta_ : ndarray, shape (p, d)
    intercepts_ : ndarray, shape (n, d)
    t_ : ndarray, shape (N,)
        The common time grid the demonstrations were fitted on.
    resampled_ : bool
        Whether the demonstrations had to be resampled to one grid.
    history_, stop_reason_, primitive_, ranking_, lambda1_ … : as for :class:`LSDP`.
    """.format(l1=CLSDP_DEFAULTS[0], l2=CLSDP_DEFAULTS[1])

    _defaults = CLSDP_DEFAULTS
    _method = "clsdp"

    def __init__(self, lambda1: float | None = None, lambda2: float | None = None, *,
                 private_start: bool = True, **kwargs: Any) -> None:
        self.private_start = private_start
        super().__init__(lambda1, lambda2, **kwargs)

    @staticmethod
    def _common_grid(t: Any, qs: Sequence[ArrayLike]) -> tuple[FloatArray, list[FloatArray], list[str], list[int]]:
        if isinstance(qs, np.ndarray) and qs.ndim == 2:
            raise ValueError("CoupledLSDP.fit expects a list of demonstrations [q1, q2, ...], "
                             "each (N_j, n); got one 2-D array")
        qs = list(qs)
        if len(qs) == 0:
            raise ValueError("CoupledLSDP.fit needs at least one demonstration")
        per_demo_t = isinstance(t, (list, tuple))
        if per_demo_t:
            ts = list(t)
            if len(ts) != len(qs):
                raise ValueError(f"got {len(ts)} time arrays for {len(qs)} demonstrations")
        else:
            ts = [t] * len(qs)
        pairs = [check_trajectory(tj, qj, name=f"q[{j}]", t_name=f"t[{j}]" if per_demo_t else "t")
                 for j, (tj, qj) in enumerate(zip(ts, qs))]
        n = pairs[0][1].shape[1]
        for j, (_, qj) in enumerate(pairs):
            if qj.shape[1] != n:
                raise ValueError(f"q[{j}] has {qj.shape[1]} joints, q[0] has {n}")
        lengths = [p[1].shape[0] for p in pairs]
        ref = int(np.argmax(lengths))
        t_ref = pairs[ref][0] - pairs[ref][0][0]
        same = all(p[0].shape == t_ref.shape and np.allclose(p[0] - p[0][0], t_ref) for p in pairs)
        notes: list[str] = []
        if same:
            return t_ref + pairs[ref][0][0], [p[1] for p in pairs], notes, lengths
        out = [resample_normalised(t_ref, tj, qj) for tj, qj in pairs]
        notes.append(
            f"demonstrations resampled to {t_ref.size} samples on [0, {t_ref[-1]:.6g}] s "
            f"(time-normalised, linear interpolation; original lengths {lengths})")
        return t_ref, out, notes, lengths

    def fit(self, t: Any, qs: Sequence[ArrayLike], callback: Callback | None = None,
            warm_start_from: Any = None, demonstrations: list[dict] | None = None) -> "CoupledLSDP":
        """Fit d demonstrations jointly.

        Parameters
        ----------
        t : array_like (N,) or list of arrays (N_j,)
            One time axis for all demonstrations, or one per demonstration [s].
            Demonstrations of different lengths/durations are resampled (in
            normalised time) to the grid of the longest one; ``primitive_.notes``
            says so.
        qs : list of array_like, each (N_j, n)
            Joint positions.
        callback, warm_start_from
            As for :meth:`LSDP.fit`.
        demonstrations : list of dict, optional
            Provenance per demonstration for ``primitive_.demonstrations``.

        Returns
        -------
        self
        """
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(t, qs, callback, warm_start_from, demonstrations)

    def _fit(self, t: Any, qs: Sequence[ArrayLike], callback: Callback | None,
             warm_start_from: Any, demonstrations: list[dict] | None = None) -> "CoupledLSDP":
        """Implementation of :meth:`fit`."""
        self._validate_params()
        tg, Q, notes, lengths = self._common_grid(t, qs)
        d = len(Q)
        if demonstrations is not None and len(demonstrations) != d:
            raise ValueError(f"demonstrations has {len(demonstrations)} entries for {d} demonstrations")
        N, n = Q[0].shape
        names = check_joint_names(self.joint_names, n)
        t_start = time.perf_counter()
        Qa = np.stack(Q, axis=2)                     # (N, n, d)
        means = Qa.mean(axis=0)                      # (n, d)
        Yb = np.transpose(Qa - means[None], (1, 0, 2)).copy()   # (n, N, d)
        constant, q_scale = _is_constant(Yb, Qa)
        T = float(tg[-1] - tg[0])
        l1, l2, r1, r2, l1max = self._penalties(tg, Q)
        center = self.intercept == "fit"
        self.n_init_ = 0
        if constant:
            st = State(np.zeros((n, 0)), np.zeros((n, 0)), np.zeros((0, d)))
            stop = "constant data"
            history = [{"iteration": 1, "cost": 0.0, "residual": 0.0, "relative_residual": 0.0,
                        "n_features": 0, "seconds": 0.0, "lambda1": l1, "lambda2": l2, "stop": stop}]
            if callback is not None:
                callback(dict(history[0]))
            lam1, lam2 = l1, l2
        else:
            u = (tg - tg[0]) / T
            if warm_start_from is not None:
                st0 = self._warm_state(warm_start_from, n, d, True, float(tg[0]), T, q_scale)
                warm = True
            else:
                st0, self.n_init_ = self._start_state(u, Yb / q_scale, l1 / q_scale, l2 / T ** 4, n, d)
                warm = False
            st_n, history, lam1, lam2, stop = self._solve(tg, Yb, q_scale, st0, warm, callback, (l1, l2))
            C = np.where(st_n.C < 0.5 * OFF_CENTRE, tg[0] + T * OFF_CENTRE, tg[0] + T * st_n.C)
            st = State(C, T * T * st_n.S, q_scale * st_n.theta)
        self.state_ = st
        self.history_ = history
        self.t_ = tg
        self.resampled_ = bool(notes)
        if center and st.C.shape[1]:
            # (n, p) mean over time of each joint's features, times θ (p, d)
            means = means - rbf_design(tg, st.C, st.S).mean(axis=1) @ st.theta
        self.intercepts_ = means
        self.centers_ = st.C.copy()
        self.widths_ = st.S.copy()
        self.theta_ = st.theta.copy()
        self.n_features_ = int(st.C.shape[1])
        self.lambda1_, self.lambda2_ = lam1, lam2
        self.lambda1_max_ = l1max
        self.lambda1_relative_ = lam1 / l1max if l1max > 0 else 0.0
        self.lambda2_relative_ = lam2 / T ** 4
        pen = penalties_record(self.penalty, self.lambda1_relative_, self.lambda2_relative_, l1max, T)
        psi, pdd = _feat(tg, st.C, st.S, center)
        self.ranking_ = self._ranking(*_flatten(psi, pdd), Yb.reshape(n * N, d), lam1, lam2)
        cost, _, _ = _cost_of(Yb - psi @ st.theta, pdd @ st.theta, st.theta, lam1, lam2)
        self.fit_seconds_ = time.perf_counter() - t_start
        if self.rescale:
            notes.append("penalties rescaled during the fit (rescale=True)")
        if stop not in ("converged", "callback"):
            notes.append(f"fit ended: {stop}")
        prim = Primitive(
            method="clsdp", joint_names=names, t_start=float(tg[0]), t_end=float(tg[-1]),
            lambda1=lam1, lambda2=lam2, centers=self.centers_, widths=self.widths_,
            theta=self.theta_, intercepts=means, coupling="demo",
            ranking=None if self.ranking_ is None else self.ranking_.to_dict(),
            demonstrations=[dict(p) for p in demonstrations] if demonstrations is not None else
            [array_provenance(L) for L in lengths],
            notes=notes,
        )
        _set_penalties(prim, pen)
        # the Table-1 norms per demonstration (on the common grid), as for every other estimator
        per = [table1(prim, tg, Q[j], demo=j) for j in range(d)]
        res_d, vel_d, acc_d = ([m[key] for m in per]
                               for key in ("residual_norm", "velocity_norm", "acceleration_norm"))
        self.primitive_ = replace(prim, metrics={
            "n_parameters": self.n_features_, "n_features": self.n_features_,
            "residual_norm": float(np.mean(res_d)), "velocity_norm": float(np.mean(vel_d)),
            "acceleration_norm": float(np.mean(acc_d)), "residual_norm_per_demo": res_d,
            "velocity_norm_per_demo": vel_d, "acceleration_norm_per_demo": acc_d,
            "relative_residual": float(np.sqrt(np.sum(np.square(res_d)))) / q_scale if q_scale > 0 else 0.0,
            "cost": cost, "n_iterations": len(history), "fit_seconds": self.fit_seconds_,
            "stop": stop})
        self._finish(stop, history, pen, constant)
        return self

    def predict(self, t: ArrayLike, demo: int = 0, derivative: int = 0) -> FloatArray:
        """Demonstration ``demo``'s q̂ (or q̇, q̈) at times ``t``; shape (N, n)."""
        self._check_fitted()
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t must be 1-D, got shape {t.shape}")
        d = self.theta_.shape[1]
        if not (0 <= int(demo) < d):
            raise ValueError(f"demo must be in 0..{d - 1}, got {demo}")
        blocks = rbf_design(t, self.centers_, self.widths_, derivative)   # (n, N, p)
        out = (blocks @ self.theta_[:, int(demo)]).T                       # (N, n)
        if derivative == 0:
            out = out + self.intercepts_[:, int(demo)]
        return out
