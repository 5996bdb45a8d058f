"""LSDP and CoupledLSDP: learning sparse, ranked movement primitives.

Koç & Peters, *Learning to Serve*, RA-L 2019, Algorithms 1 and 2. Both
estimators minimise eq. (1)

    f(θ, β) = ‖Q − Ψ(β)θ − 1c‖²_F + λ1 ‖θ‖_21 + λ2 ‖Ψ̈(β)θ‖²_F

over the coefficients θ, the Gaussian features β = (μ, σ²) and unpenalised
intercepts c. ``intercept="fit"`` (default) eliminates c exactly by centring
both the data and Ψ's columns; ``intercept="mean"`` uses the paper's per-joint
means of q (METHOD-NOTES #7: nearly the same fit on the serves, but the fitted
intercept is what lets a sparse signal be recovered with its true number of
features, see tests/test_lsdp.py).

- :class:`LSDP` (one demonstration): Q is N × n (columns = joints), one set of
  k features is shared by all joints, θ is k × n and a row of θ is a feature
  (‖θ‖_21 groups the rows, METHOD-NOTES #5).
- :class:`CoupledLSDP` (d demonstrations): every joint i has its own
  (μ_i, σ²_i) for each of p features; the joints are stacked vertically
  (Q is Nn × d) and θ (p × d) is shared by all joints, so the number of
  parameters p does not depend on the number of joints.

The algorithm (one *iteration* of ``history_``)
-----------------------------------------------
Start: an over-parameterised set of features (``init="grid"``: a uniform grid
of ``n_init`` centres with width σ = ``init_width_factor`` × spacing, the
default; ``init="per-sample"``: one centre at every sample, as in the paper),
then one Elastic Net (:func:`app.core.enet.elastic_net`, solved to its
optimality conditions) and Prune. Each iteration then

1. optimises the survivors' (μ, log σ²) with ``scipy.optimize.minimize`` and
   the analytic gradient, capped at 100·P iterations for P optimised numbers
   (the paper's cap) and at ``beta_max_iter`` per outer iteration. What θ does
   meanwhile is ``theta_step``: ``"varpro"`` (LSDP default) keeps θ at its
   exact Elastic Net optimum for the current features (variable projection;
   the gradient is the partial one by the envelope theorem), ``"joint"``
   (cLSDP default) optimises the surviving θ rows together with (μ, log σ²)
   (eq. (1) is smooth there), ``"fixed"`` holds θ (the paper);
2. solves the Elastic Net for θ at the new features (warm-started) and prunes
   the rows that are zero at the optimum;
3. optionally rescales λ_i ← λ_i · r_k² / r_{k−1}² (``rescale=True``);
4. stops when |f_k − f_{k−1}| < ``tol`` or after ``max_iter`` iterations.

Every recorded state therefore has θ optimal for its features (so the feature
count is meaningful, METHOD-NOTES #1) and, with fixed λ's, f never increases
(a step that would increase it is rejected).

Design choices (measured on the WAM serves, see tests/benchmarks/bench_lsdp.py)
-------------------------------------------------------------------------------
- **L-BFGS-B, not BFGS.** scipy's BFGS keeps a dense P × P inverse Hessian and
  its update is O(P³) per iteration in practice (METHOD-NOTES #2: 59 ms at
  P = 840, 880 ms at P = 2268); L-BFGS-B stores a few vectors (O(P) memory,
  O(mP) work per iteration) and also takes bounds. ``optimizer="bfgs"`` runs
  the dense one (used by the benchmark's "plain pipeline").
- **log σ²**, so widths stay positive without the line search stalling
  (METHOD-NOTES #3); L-BFGS-B additionally bounds σ to [dt/2, 2T].
- **Coarse start.** One centre per sample gives ~500 nearly identical columns
  (condition number ~1e20). For LSDP the default start is a grid of 11 wide
  features (σ = 1.5 × spacing ≈ 0.15 s): the sparsity of a fit depends on its
  start (METHOD-NOTES #9), and starting just above the target count with wide
  features lets a *small* λ1 (little shrinkage, so the fit stays on the
  residual/acceleration frontier) give ≤ 10 features. cLSDP starts from 30.
- **Single-threaded BLAS** inside ``fit`` (threadpoolctl): the matrices are
  small and multi-threaded OpenBLAS made L-BFGS-B steps ~30× slower.
- **Preconditioning** (``precondition``, cLSDP default): the quasi-Newton
  variables are scaled by the Gauss–Newton Hessian diagonal; for cLSDP's
  ~400 mixed-unit variables this halves the cost reached per iteration.
- **Fixed penalties by default** (``rescale=False``): the rescaling of
  Algorithm 1, line 12, is unstable both ways on real data (METHOD-NOTES #4).

Default λ's
-----------
LSDP: ``lambda1 = 0.1``, ``lambda2 = 2.7e-6`` (eq. (1) scale: t in s, q in
rad, N = 500 samples over 1 s). λ2 sets where on the residual/acceleration
frontier the fit lands: uniform wide RBFs with λ2 ≈ 3e-6 sit on the frontier
at residual ≈ 0.5 on these serves, and 2.7e-6 keeps the roughest serve
(robot_14) below residual 0.6. λ1 is kept small because the group-lasso
shrinkage is what pushes a fit off the frontier (λ1 = 1 gave ratios up to
1.15, λ1 = 0.1 gives ≤ 1.03); sparsity (8–10 features) comes from the
11-feature start plus pruning. λ1 grows with N (the squared residual does);
λ2 does not (METHOD-NOTES #6). cLSDP: ``lambda1 = 1.0``, ``lambda2 = 3e-6``:
a row of θ must now pay for itself across 5 demonstrations and 7 joints, and
this gives ~26 parameters at mean residual ~0.53.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from .basis import rbf_design, rbf_features
from .enet import ENetResult, elastic_net, newton_active
from .metrics import table1
from .primitive import Primitive
from .ranking import Ranking, regularisation_path
from .validation import array_provenance, check_joint_names, check_trajectory

__all__ = ["LSDP", "CoupledLSDP", "resample_normalised"]

FloatArray = NDArray[np.float64]
Callback = Callable[[dict], Any]


# --------------------------------------------------------------------------- validation
def _check_lambdas(lambda1: float, lambda2: float, tol: float, max_iter: int) -> None:
    for name, v in (("lambda1", lambda1), ("lambda2", lambda2)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter!r}")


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


# --------------------------------------------------------------------------- the engine
@dataclass
class _State:
    """Features and coefficients of a (blocked) model.

    ``C``, ``S`` have shape (B, k): B = 1 block for LSDP, B = n joints for
    cLSDP. ``theta`` is (k, m) with m = n joints (LSDP) or d demos (cLSDP).
    """

    C: FloatArray
    S: FloatArray
    theta: FloatArray

    def select(self, keep: NDArray[np.bool_]) -> "_State":
        """The features (columns of C, S; rows of θ) where ``keep`` (k,) is True, copied."""
        return _State(self.C[:, keep].copy(), self.S[:, keep].copy(), self.theta[keep].copy())


def _feat(t: FloatArray, C: FloatArray, S: FloatArray, center: bool,
          gradients: bool = False) -> tuple[FloatArray, ...]:
    """rbf_features with Ψ centred over time per block when ``center``.

    Centring Ψ's columns (and the data) is the exact elimination of an
    unpenalised intercept per output column and block: min_c ‖Y − Ψθ − 1c‖²
    = ‖Y_c − Ψ_c θ‖². Ψ̈ is not centred (a constant has no acceleration), and
    the parameter derivatives need no centring because the residual is
    centred already.
    """
    out = rbf_features(t, C, S, gradients=gradients)
    if not center:
        return out
    psi = out[0] - out[0].mean(axis=-2, keepdims=True)
    return (psi,) + tuple(out[1:])


def _flatten(psi: FloatArray, pdd: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Blocked Ψ, Ψ̈ (B, N, k) stacked vertically to (B·N, k) (Algorithm 2's matrices)."""
    B, N, k = psi.shape
    return psi.reshape(B * N, k), pdd.reshape(B * N, k)


def _stack(t: FloatArray, st: _State, center: bool = True) -> tuple[FloatArray, FloatArray]:
    """Stacked (B·N, k) Ψ (centred if ``center``) and Ψ̈ of ``st``'s features."""
    return _flatten(*_feat(t, st.C, st.S, center))


def _cost_of(R: FloatArray, A: FloatArray, theta: FloatArray, lambda1: float,
             lambda2: float) -> tuple[float, float, float]:
    """(cost of eq. (1), residual norm, acceleration norm) from R = Y − Ψθ and A = Ψ̈θ."""
    rr = float(np.sum(R * R))
    aa = float(np.sum(A * A))
    l1 = float(np.sum(np.linalg.norm(theta, axis=1)))
    return rr + lambda1 * l1 + lambda2 * aa, float(np.sqrt(rr)), float(np.sqrt(aa))


def _cost_parts(t: FloatArray, Yb: FloatArray, st: _State, lambda1: float, lambda2: float,
                center: bool = True) -> tuple[float, float, float]:
    """Return (cost of eq. (1), residual norm, acceleration norm) at ``st``."""
    psi, pdd = _feat(t, st.C, st.S, center)
    return _cost_of(Yb - psi @ st.theta, pdd @ st.theta, st.theta, lambda1, lambda2)


def _grads_beta(t: FloatArray, Yb: FloatArray, C: FloatArray, S: FloatArray,
                lambda1: float, lambda2: float, theta_of: Callable[[FloatArray, FloatArray], FloatArray],
                center: bool = True) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Eq. (1) and its gradient w.r.t. μ, log σ² (and θ) at the given features.

    ``theta_of(psi, pdd)`` returns the θ to use (fixed, or the Elastic Net
    optimum for these features, i.e. variable projection).
    """
    # fused evaluation: the six derivative arrays of basis.rbf_features are
    # never formed, only their contractions with the residual terms
    d = t[:, None] - C[:, None, :]                 # (B, N, k)
    inv = 1.0 / S[:, None, :]
    u = d * inv
    psi = np.exp(-0.5 * d * u)
    u2 = u * u
    pdd = (u2 - inv) * psi
    psi_c = psi - psi.mean(axis=1, keepdims=True) if center else psi
    theta = theta_of(psi_c, pdd)
    R = Yb - psi_c @ theta        # (B, N, m)
    A = pdd @ theta               # (B, N, m)
    nrm = np.linalg.norm(theta, axis=1)
    f = float(np.sum(R * R) + lambda2 * np.sum(A * A) + lambda1 * np.sum(nrm))
    P = psi * (R @ (-2.0 * theta.T))             # ψ ∘ (−2 R θᵀ)
    Qm = psi * (A @ ((2.0 * lambda2) * theta.T))  # ψ ∘ (2λ2 A θᵀ)
    uP = u * P
    W = u * Qm
    inv2 = inv[:, 0, :]
    # ∂ψ/∂μ = uψ, ∂ψ̈/∂μ = (u² − 3/s) uψ
    gC = uP.sum(axis=1) + (u2 * W).sum(axis=1) - 3.0 * inv2 * W.sum(axis=1)
    # ∂ψ/∂s = ½u²ψ, ∂ψ̈/∂s = (½u⁴ − 5/2 u²/s + 1/s²) ψ
    gS = (0.5 * (u * uP).sum(axis=1) + ((0.5 * u2 - 2.5 * inv) * u2 * Qm).sum(axis=1)
          + inv2 * inv2 * Qm.sum(axis=1)) * S
    k = psi_c.shape[2]
    gT = (psi_c.reshape(-1, k).T @ (-2.0 * R.reshape(-1, R.shape[2]))
          + pdd.reshape(-1, k).T @ ((2.0 * lambda2) * A.reshape(-1, A.shape[2])))
    safe = np.where(nrm > 0, nrm, 1.0)
    gT += lambda1 * np.where(nrm[:, None] > 0, theta / safe[:, None], 0.0)
    return f, gC, gS, gT


def _objective(t: FloatArray, Yb: FloatArray, lambda1: float, lambda2: float,
               B: int, k: int, m: int, mode: str, theta0: FloatArray, center: bool = True
               ) -> tuple[Callable[[FloatArray], tuple[float, FloatArray]], dict[str, FloatArray]]:
    """Eq. (1) and its analytic gradient as a function of the optimised vector x.

    ``mode="joint"``: x = [μ (B·k), log σ² (B·k), θ (k·m)];
    ``mode="fixed"``: x = [μ, log σ²] with θ = ``theta0`` held fixed (the paper);
    ``mode="varpro"``: x = [μ, log σ²] with θ = θ*(μ, σ²), the exact Elastic Net
    optimum for those features (variable projection; by the envelope theorem
    the gradient is the partial gradient at θ*).

    Returns ``(fun, warm)``: ``fun(x) -> (f, ∂f/∂x)``, and the dict whose
    ``"theta"`` is the θ of the last ``fun`` call in ``"varpro"`` mode (the
    warm start of the next projection).
    """
    nb = B * k
    Y2 = Yb.reshape(-1, m)
    warm = {"theta": theta0.copy()}
    ones = np.ones(k)

    def project(psi: FloatArray, pdd: FloatArray) -> FloatArray:
        X = psi.reshape(-1, k)
        Xdd = pdd.reshape(-1, k)
        G = X.T @ X + lambda2 * (Xdd.T @ Xdd)
        b = X.T @ Y2
        th, _, _ = newton_active(G, b, warm["theta"], lambda1, ones, tol=1e-10, max_steps=8)
        warm["theta"] = th
        return th

    def fun(x: FloatArray) -> tuple[float, FloatArray]:
        C = x[:nb].reshape(B, k)
        S = np.exp(x[nb:2 * nb].reshape(B, k))
        if mode == "joint":
            th = x[2 * nb:].reshape(k, m)
            f, gC, gS, gT = _grads_beta(t, Yb, C, S, lambda1, lambda2, lambda p, d: th, center)
            return f, np.concatenate([gC.ravel(), gS.ravel(), gT.ravel()])
        if mode == "fixed":
            f, gC, gS, _ = _grads_beta(t, Yb, C, S, lambda1, lambda2, lambda p, d: theta0, center)
        else:
            f, gC, gS, _ = _grads_beta(t, Yb, C, S, lambda1, lambda2, project, center)
        return f, np.concatenate([gC.ravel(), gS.ravel()])

    return fun, warm


class _Engine:
    """Algorithm 1/2 on blocked data Yb (B, N, m); shared by both estimators."""

    def __init__(self, est: "_BaseLSDP", t: FloatArray, Yb: FloatArray) -> None:
        self.est = est
        self.t = t
        self.Yb = Yb
        self.B, self.N, self.m = Yb.shape
        self.Y2 = Yb.reshape(self.B * self.N, self.m)
        self.center = est.intercept == "fit"
        T = float(t[-1] - t[0])
        dt = float(np.min(np.diff(t)))
        self.logS_bounds = (np.log((0.5 * dt) ** 2), np.log((2.0 * T) ** 2))

    def enet(self, st: _State, lambda1: float, lambda2: float, warm: bool) -> tuple[_State, ENetResult]:
        """Elastic Net for θ at ``st``'s features (warm-started from ``st.theta`` if ``warm``), then prune."""
        X, Xdd = _stack(self.t, st, self.center)
        res = elastic_net(X, Xdd, self.Y2, lambda1, lambda2,
                          theta0=st.theta if warm else None,
                          max_iter=self.est.enet_max_iter, tol=self.est.enet_tol)
        st = _State(st.C, st.S, res.theta)
        return st.select(res.active), res

    def _scaling(self, st: _State, lambda2: float, joint: bool) -> FloatArray:
        """sqrt of the Gauss–Newton Hessian diagonal of eq. (1) at ``st``."""
        psi, pdd, pm, ps, dm, ds = rbf_features(self.t, st.C, st.S, gradients=True)
        th2 = np.sum(st.theta * st.theta, axis=1)                 # (k,)
        hC = 2.0 * th2 * (np.sum(pm * pm, axis=1) + lambda2 * np.sum(dm * dm, axis=1))
        hS = 2.0 * th2 * st.S ** 2 * (np.sum(ps * ps, axis=1) + lambda2 * np.sum(ds * ds, axis=1))
        parts = [hC.ravel(), hS.ravel()]
        if joint:
            g = 2.0 * (np.sum(psi * psi, axis=(0, 1)) + lambda2 * np.sum(pdd * pdd, axis=(0, 1)))
            parts.append(np.repeat(g, self.m))
        h = np.concatenate(parts)
        pos = h[h > 0]
        floor = float(np.median(pos)) * 1e-6 if pos.size else 1.0
        return np.sqrt(np.maximum(h, floor))

    def beta_step(self, st: _State, lambda1: float, lambda2: float) -> _State:
        """Quasi-Newton step on the features (μ, log σ²) (and θ for ``theta_step="joint"``).

        A result whose cost is not finite or above the start's is rejected
        (the start is returned, with θ re-projected for ``"varpro"``).
        """
        B, k = st.C.shape
        if k == 0:
            return st
        m = self.m
        nb = B * k
        mode = self.est.theta_step
        joint = mode == "joint"
        fun, warm = _objective(self.t, self.Yb, lambda1, lambda2, B, k, m, mode, st.theta, self.center)
        logS = np.clip(np.log(st.S), *self.logS_bounds)
        x0 = np.concatenate([st.C.ravel(), logS.ravel()] + ([st.theta.ravel()] if joint else []))
        P = x0.size
        maxiter = 100 * P
        if self.est.beta_max_iter is not None:
            maxiter = min(maxiter, int(self.est.beta_max_iter))
        f0 = fun(x0)[0]
        # Diagonal (Gauss–Newton) preconditioning: optimise y = D·x with D² the
        # GN Hessian diagonal at the start, so μ (s), log σ² and θ (rad) are on
        # comparable scales; quasi-Newton methods are not scale invariant in
        # their first steps and this cuts the evaluations substantially.
        D = self._scaling(st, lambda2, joint) if self.est.precondition else np.ones(P)
        lo, hi = self.logS_bounds

        def fun_y(y: FloatArray) -> tuple[float, FloatArray]:
            fv, g = fun(y / D)
            return fv, g / D

        y0 = x0 * D
        if self.est.optimizer.lower() == "l-bfgs-b":
            # bounds only on the log σ² block (scaled like the variables)
            bounds = ([(None, None)] * nb
                      + list(zip(lo * D[nb:2 * nb], hi * D[nb:2 * nb]))
                      + ([(None, None)] * (k * m) if joint else []))
            r = minimize(fun_y, y0, jac=True, method="L-BFGS-B", bounds=bounds,
                         options={"maxiter": maxiter, "maxfun": 2 * maxiter,
                                  "ftol": self.est.beta_ftol, "gtol": 1e-12, "maxcor": 20})
        else:  # "bfgs" (checked by _validate_params)
            r = minimize(fun_y, y0, jac=True, method="BFGS",
                         options={"maxiter": maxiter, "gtol": 1e-8})
        r.x = r.x / D
        x = r.x if np.isfinite(r.fun) and r.fun <= f0 else x0
        C = x[:nb].reshape(B, k)
        S = np.exp(np.clip(x[nb:2 * nb], *self.logS_bounds)).reshape(B, k)
        if joint:
            theta = x[2 * nb:].reshape(k, m)
        elif mode == "varpro":
            fun(x)  # make sure θ belongs to x (the last call may have been a trial point)
            theta = warm["theta"]
        else:
            theta = st.theta
        return _State(C, S, np.array(theta, copy=True))

    def run(self, st: _State, callback: Callback | None, warm: bool) -> tuple[_State, list[dict], float, float]:
        """The outer loop from ``st``: returns (final state, history, final λ1, final λ2)."""
        est = self.est
        lambda1, lambda2 = float(est.lambda1), float(est.lambda2)
        t0 = time.perf_counter()
        history: list[dict] = []
        st, _ = self.enet(st, lambda1, lambda2, warm=warm)
        f_prev, r_prev, _ = _cost_parts(self.t, self.Yb, st, lambda1, lambda2, self.center)
        n_iter = int(est.max_iter) if not warm or est.warm_max_iter is None else min(
            int(est.max_iter), int(est.warm_max_iter))
        for it in range(1, n_iter + 1):
            if st.C.shape[1] == 0:  # everything pruned: report the (constant) model once
                info = {"iteration": it, "cost": f_prev, "residual": r_prev, "n_features": 0,
                        "seconds": time.perf_counter() - t0, "lambda1": lambda1, "lambda2": lambda2}
                history.append(info)
                if callback is not None:
                    callback(dict(info))
                break
            cand = self.beta_step(st, lambda1, lambda2)
            cand, _ = self.enet(cand, lambda1, lambda2, warm=True)
            f, r, _ = _cost_parts(self.t, self.Yb, cand, lambda1, lambda2, self.center)
            if not est.rescale and f > f_prev:  # never accept an increase with fixed λ's
                f, r = f_prev, r_prev
            else:
                st = cand
            info = {"iteration": it, "cost": f, "residual": r,
                    "n_features": int(st.C.shape[1]),
                    "seconds": time.perf_counter() - t0,
                    "lambda1": lambda1, "lambda2": lambda2}
            history.append(info)
            stop = abs(f - f_prev) < est.tol
            if callback is not None and callback(dict(info)) is False:
                break
            if est.rescale and r_prev > 0:
                ratio = (r / r_prev) ** 2
                lambda1 *= ratio
                lambda2 *= ratio
                f, _, _ = _cost_parts(self.t, self.Yb, st, lambda1, lambda2, self.center)
            f_prev, r_prev = f, r
            if stop:
                break
        return st, history, lambda1, lambda2


# --------------------------------------------------------------------------- estimators
class _BaseLSDP:
    """Shared options and helpers of :class:`LSDP` and :class:`CoupledLSDP`."""

    def __init__(
        self,
        lambda1: float = 0.1,
        lambda2: float = 2.7e-6,
        *,
        tol: float = 1e-3,
        max_iter: int = 30,
        rescale: bool = False,
        init: str = "grid",
        n_init: int = 11,
        init_width_factor: float = 1.5,
        init_jitter: float = 0.0,
        optimizer: str = "l-bfgs-b",
        theta_step: str = "varpro",
        beta_max_iter: int | None = 100,
        warm_max_iter: int | None = 1,
        precondition: bool = False,
        beta_ftol: float = 1e-10,
        enet_max_iter: int = 2000,
        enet_tol: float = 1e-7,
        compute_ranking: bool = True,
        intercept: str = "fit",
        random_state: int | np.random.Generator | None = None,
        joint_names: Sequence[str] | None = None,
    ) -> None:
        self.lambda1 = lambda1
        self.lambda2 = lambda2
        self.tol = tol
        self.max_iter = max_iter
        self.rescale = rescale
        self.init = init
        self.n_init = n_init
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
        if self.intercept not in ("fit", "mean"):
            raise ValueError(f"intercept must be 'fit' or 'mean', got {self.intercept!r}")
        if self.init not in ("grid", "per-sample"):
            raise ValueError(f"init must be 'grid' or 'per-sample', got {self.init!r}")
        if self.init == "grid" and int(self.n_init) < 1:
            raise ValueError(f"n_init must be >= 1, got {self.n_init!r}")
        if not self.init_width_factor > 0:
            raise ValueError(f"init_width_factor must be > 0, got {self.init_width_factor!r}")
        if self.theta_step not in ("varpro", "joint", "fixed"):
            raise ValueError(f"theta_step must be 'varpro', 'joint' or 'fixed', got {self.theta_step!r}")
        if str(self.optimizer).lower() not in ("l-bfgs-b", "bfgs"):
            raise ValueError(f"optimizer must be 'l-bfgs-b' or 'bfgs', got {self.optimizer!r}")

    def _initial_features(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Initial centres (k,) [s] and widths σ² (k,) [s²]."""
        t0, t1 = float(t[0]), float(t[-1])
        if self.init == "per-sample":
            c = t.copy()
            spacing = float(np.median(np.diff(t)))
            # one centre per sample; σ = 10 sample spacings (paper-style start)
            s = np.full(c.shape, (10.0 * spacing * self.init_width_factor) ** 2)
        else:
            k = int(self.n_init)
            c = np.linspace(t0, t1, k) if k > 1 else np.array([(t0 + t1) / 2])
            spacing = (t1 - t0) / max(k - 1, 1)
            s = np.full(k, (spacing * self.init_width_factor) ** 2)
        if self.init_jitter > 0:
            rng = np.random.default_rng(self.random_state)
            spacing = (t1 - t0) / max(c.size - 1, 1)
            c = c + rng.uniform(-1, 1, c.shape) * self.init_jitter * spacing
        return c, s

    def _ranking(self, X: FloatArray, Xdd: FloatArray, Y: FloatArray, lambda1: float,
                 lambda2: float) -> Ranking | None:
        """Regularisation-path ranking of the final features (None if disabled or k = 0)."""
        if not self.compute_ranking or X.shape[1] == 0:
            return None
        return regularisation_path(X, Xdd, Y, lambda1=lambda1, lambda2=lambda2)

    def _check_fitted(self) -> None:
        if not hasattr(self, "state_"):
            raise ValueError(f"this {type(self).__name__} is not fitted yet; call fit(t, q) first")

    def _warm_state(self, warm_start_from: Any, n: int, m: int, coupled: bool) -> _State:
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
        return _State(C.copy(), S.copy(), theta.copy())


class LSDP(_BaseLSDP):
    """Learning Sparse Demonstration Primitives (Algorithm 1), one demonstration.

    Parameters
    ----------
    lambda1 : float, default 0.1
        Group-sparsity penalty of eq. (1) (rad² scale; grows with N).
    lambda2 : float, default 2.7e-6
        Acceleration penalty of eq. (1) (s⁴; independent of N).
    tol : float, default 1e-3
        Stop when |f_k − f_{k−1}| < tol (absolute change of eq. (1)).
    max_iter : int, default 30
        Maximum number of outer iterations.
    rescale : bool, default False
        Algorithm 1 line 12: λ_i ← λ_i r_k²/r_{k−1}² (unstable, METHOD-NOTES #4).
    init : {"grid", "per-sample"}, default "grid"
        Over-parameterised start: ``n_init`` uniform centres, or one per sample.
    n_init : int, default 11
        Grid size for ``init="grid"``.
    init_width_factor : float, default 1.5
        Initial σ = factor × grid spacing (for "per-sample": × 10 spacings).
    init_jitter : float, default 0.0
        Uniform perturbation of the initial centres (fraction of the spacing),
        drawn from ``random_state``.
    optimizer : {"l-bfgs-b", "bfgs"}, default "l-bfgs-b"
        Quasi-Newton method for the feature step (see module docstring).
    theta_step : {"varpro", "joint", "fixed"}, default "varpro"
        What θ does while (μ, log σ²) are optimised: follows its exact Elastic
        Net optimum (variable projection), is optimised jointly, or is held
        fixed (the paper).
    beta_max_iter : int or None, default 100
        Cap on quasi-Newton iterations per outer iteration (the paper's 100·P
        always applies as well; the outer loop continues where it stopped).
    warm_max_iter : int or None, default 1
        Outer iterations of a warm-started re-fit (``warm_start_from``): the
        start is already adapted, so a re-fit after a λ change only needs the
        Elastic Net at the new λ's and a short polish of the features.
    precondition : bool, default False (True for CoupledLSDP)
        Scale the quasi-Newton variables by the Gauss–Newton Hessian diagonal.
    beta_ftol, enet_max_iter, enet_tol : float, int, float
        Inner tolerances.
    compute_ranking : bool, default True
        Compute the regularisation-path ranking after the fit.
    intercept : {"fit", "mean"}, default "fit"
        "fit": an unpenalised intercept per joint, eliminated exactly by
        centring Ψ's columns too; "mean": the paper's per-joint mean of q.
    random_state : int, Generator or None
        Seed for ``init_jitter``.
    joint_names : sequence of str, optional
        Names for the Primitive (default q1 … qn).

    Attributes
    ----------
    n_features_ : int
        Surviving features k (the model has k × n parameters).
    centers_, widths_ : ndarray, shape (k,)
        μ [s] and σ² [s²] of the features.
    theta_ : ndarray, shape (k, n)
    intercepts_ : ndarray, shape (n,)
        Per-joint offsets [rad]: the fitted unpenalised intercept
        (``intercept="fit"``) or the per-joint mean of q (``"mean"``).
    history_ : list of dict
        One dict per iteration: iteration, cost, residual, n_features,
        seconds, lambda1, lambda2.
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
            Joint positions [rad].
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
        # The matrices are small (k ≲ 50): multi-threaded BLAS only adds
        # synchronisation overhead (measured 30x slower L-BFGS-B steps), so the
        # whole fit runs single-threaded.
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
        eng = _Engine(self, t, Y[None])
        if warm_start_from is not None:
            st = self._warm_state(warm_start_from, n, n, coupled=False)
            warm = True
        else:
            c, s = self._initial_features(t)
            st = _State(c[None], s[None], np.zeros((c.size, n)))
            warm = False
        st, history, lam1, lam2 = eng.run(st, callback, warm)
        self.state_ = st
        self.history_ = history
        center = self.intercept == "fit"
        # intercept = mean(q) − mean_t(Ψ)θ  (the exact unpenalised intercept)
        if center and st.C.shape[1]:
            mean = mean - rbf_design(t, st.C[0], st.S[0]).mean(axis=0) @ st.theta
        self.intercepts_ = mean
        self.centers_ = st.C[0].copy()
        self.widths_ = st.S[0].copy()
        self.theta_ = st.theta.copy()
        self.n_features_ = int(st.C.shape[1])
        self.lambda1_, self.lambda2_ = lam1, lam2
        psi, pdd = _feat(t, st.C, st.S, center)
        self.ranking_ = self._ranking(*_flatten(psi, pdd), Y, lam1, lam2)
        cost, _, _ = _cost_of(Y[None] - psi @ st.theta, pdd @ st.theta, st.theta, lam1, lam2)
        self.fit_seconds_ = time.perf_counter() - t_start
        k = self.n_features_
        prim = Primitive(
            method="lsdp", joint_names=names, t_start=float(t[0]), t_end=float(t[-1]),
            lambda1=lam1, lambda2=lam2,
            centers=np.tile(self.centers_, (n, 1)), widths=np.tile(self.widths_, (n, 1)),
            theta=self.theta_, intercepts=mean[:, None], coupling="joint",
            ranking=None if self.ranking_ is None else self.ranking_.to_dict(),
            demonstrations=[dict(demonstration) if demonstration is not None else array_provenance(N)],
            notes=[] if not self.rescale else ["penalties rescaled during the fit (rescale=True)"],
        )
        m = table1(prim, t, q)  # the Table-1 norms, as for every other estimator
        self.primitive_ = replace(prim, metrics={
            "n_parameters": k * n, "n_features": k, "residual_norm": m["residual_norm"],
            "velocity_norm": m["velocity_norm"], "acceleration_norm": m["acceleration_norm"],
            "cost": cost, "n_iterations": len(history), "fit_seconds": self.fit_seconds_})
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


class CoupledLSDP(_BaseLSDP):
    """Coupled LSDP (Algorithm 2): d demonstrations, θ shared by all joints.

    Same parameters as :class:`LSDP`, with other defaults: ``lambda1 = 1.0``,
    ``lambda2 = 3e-6``, ``n_init = 30``, ``theta_step = "joint"``,
    ``max_iter = 4``, ``precondition = True``. Every joint i has its own
    centres and widths for each of the p features; θ (p × d) has one column
    per demonstration, and the parameter count p is independent of the
    number of joints.

    Attributes
    ----------
    n_features_ : int
        p, the rows of θ (the parameter count of the paper's Table 1).
    centers_, widths_ : ndarray, shape (n, p)
    theta_ : ndarray, shape (p, d)
    intercepts_ : ndarray, shape (n, d)
    t_ : ndarray, shape (N,)
        The common time grid the demonstrations were fitted on.
    resampled_ : bool
        Whether the demonstrations had to be resampled to one grid.
    history_, primitive_, ranking_ : as for :class:`LSDP`.
    """

    def __init__(self, lambda1: float = 1.0, lambda2: float = 3e-6, **kwargs: Any) -> None:
        kwargs.setdefault("n_init", 30)
        kwargs.setdefault("theta_step", "joint")
        kwargs.setdefault("max_iter", 4)
        kwargs.setdefault("precondition", True)
        kwargs.setdefault("warm_max_iter", 1)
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
            Joint positions [rad].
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
        eng = _Engine(self, tg, Yb)
        if warm_start_from is not None:
            st = self._warm_state(warm_start_from, n, d, coupled=True)
            warm = True
        else:
            c, s = self._initial_features(tg)
            st = _State(np.tile(c, (n, 1)), np.tile(s, (n, 1)), np.zeros((c.size, d)))
            warm = False
        st, history, lam1, lam2 = eng.run(st, callback, warm)
        self.state_ = st
        self.history_ = history
        self.t_ = tg
        self.resampled_ = bool(notes)
        center = self.intercept == "fit"
        if center and st.C.shape[1]:
            # (n, p) mean over time of each joint's features, times θ (p, d)
            means = means - rbf_design(tg, st.C, st.S).mean(axis=1) @ st.theta
        self.intercepts_ = means
        self.centers_ = st.C.copy()
        self.widths_ = st.S.copy()
        self.theta_ = st.theta.copy()
        self.n_features_ = int(st.C.shape[1])
        self.lambda1_, self.lambda2_ = lam1, lam2
        psi, pdd = _feat(tg, st.C, st.S, center)
        self.ranking_ = self._ranking(*_flatten(psi, pdd), Yb.reshape(n * N, d), lam1, lam2)
        cost, _, _ = _cost_of(Yb - psi @ st.theta, pdd @ st.theta, st.theta, lam1, lam2)
        self.fit_seconds_ = time.perf_counter() - t_start
        prim = Primitive(
            method="clsdp", joint_names=names, t_start=float(tg[0]), t_end=float(tg[-1]),
            lambda1=lam1, lambda2=lam2, centers=self.centers_, widths=self.widths_,
            theta=self.theta_, intercepts=means, coupling="demo",
            ranking=None if self.ranking_ is None else self.ranking_.to_dict(),
            demonstrations=[dict(p) for p in demonstrations] if demonstrations is not None else
            [array_provenance(L) for L in lengths],
            notes=notes + ([] if not self.rescale else ["penalties rescaled during the fit (rescale=True)"]),
        )
        # the Table-1 norms per demonstration (on the common grid), as for every other estimator
        per = [table1(prim, tg, Q[j], demo=j) for j in range(d)]
        res_d, vel_d, acc_d = ([m[key] for m in per]
                               for key in ("residual_norm", "velocity_norm", "acceleration_norm"))
        self.primitive_ = replace(prim, metrics={
            "n_parameters": self.n_features_, "n_features": self.n_features_,
            "residual_norm": float(np.mean(res_d)), "velocity_norm": float(np.mean(vel_d)),
            "acceleration_norm": float(np.mean(acc_d)), "residual_norm_per_demo": res_d,
            "velocity_norm_per_demo": vel_d, "acceleration_norm_per_demo": acc_d,
            "cost": cost, "n_iterations": len(history), "fit_seconds": self.fit_seconds_})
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
