"""Baselines of the paper's Table 1: discrete DMPs and l2-regularised RBF regression.

Both follow the estimator conventions of :mod:`app.core.lsdp` (no work in
``__init__``, ``fit`` returns ``self``, fitted state ends in ``_``,
``predict(t, derivative=0)``, ``primitive_``).

DMP (discrete, Ijspeert et al. 2013)
------------------------------------
Per joint, with goal g, time constant τ (the demonstration's duration) and
phase x::

    τ² ÿ = α_z (β_z (g − y) − τ ẏ) + f(x)         transformation system
    τ ẋ  = −α_x x,   x(t_start) = 1                 canonical system
    f(x) = x · Σ_b w_b φ_b(x) / Σ_b φ_b(x),   φ_b(x) = exp(−h_b (x − c_b)²)

Defaults: α_z = 25, β_z = α_z / 4 (critically damped), α_x = ln(100) so the
phase has decayed to x = 0.01 at the end of the demonstration, ``n_basis = 10``
basis functions per joint with centres ``c_b = exp(−α_x · linspace(0, 1, b))``
(equally spaced in time) and ``h_b = 1 / (c_{b+1} − c_b)²`` (neighbours meet
at e⁻¹). The forcing term is not scaled by ``(g − y0)`` (a joint that barely
moves would make that scaling blow up). Imitation (:func:`dmp_imitate`)
estimates ẏ, ÿ of the demonstration by second-order finite differences
(``numpy.gradient``), forms the target forcing term
``f* = τ² ÿ − α_z (β_z (g − y) − τ ẏ)`` and solves a (tiny ridge-regularised)
least-squares problem for w. The rollout (:func:`dmp_rollout`) is open loop
from the demonstration's start position and velocity, integrated exactly for
the linear part (matrix exponential) with the forcing term held at each
sub-step's midpoint, ``substeps`` sub-steps per sample, and returned at any t
by quintic Hermite interpolation of (y, ẏ, ÿ) on the sample grid, so
``derivative=1, 2`` are the exact derivatives of ``derivative=0``.

RidgeRBF
--------
``k`` Gaussian RBFs with centres uniformly spaced over the demonstration
(``numpy.linspace``, both ends included) and one common width σ², fitted in
closed form::

    min_{c, θ}  ‖q − 1 cᵀ − Ψθ‖²_F + λ2 ‖Ψ̈θ‖²_F

with an unpenalised per-joint intercept c, solved as one least-squares problem
on the stacked matrix ``[[1, Ψ], [0, √λ2 Ψ̈]]`` (numerically safer than the
normal equations, same minimiser).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from app.core.fit.basis import rbf_design
from app.core.model.metrics import table1
from app.core.model.primitive import Primitive
from app.core.model.validation import array_provenance, check_joint_names, check_trajectory

__all__ = ["DMP", "RidgeRBF", "dmp_imitate", "dmp_rollout", "ridge_solve"]

FloatArray = NDArray[np.float64]

# quintic Hermite basis on s ∈ [0, 1]: rows = (y0, h v0, h² a0, y1, h v1, h² a1), columns = s⁰..s⁵
_QUINTIC = np.array(
    [
        [1, 0, 0, -10, 15, -6],
        [0, 1, 0, -6, 8, -3],
        [0, 0, 0.5, -1.5, 1.5, -0.5],
        [0, 0, 0, 10, -15, 6],
        [0, 0, 0, -4, 7, -3],
        [0, 0, 0, 0.5, -1, 0.5],
    ],
    dtype=np.float64,
)


def _provenance(t: FloatArray, demonstration: dict | None) -> list[dict]:
    """``Primitive.demonstrations`` of a one-demonstration fit: the array default updated by ``demonstration``."""
    rec = array_provenance(t.shape[0])
    if demonstration:
        rec.update(demonstration)
    return [rec]


def _finish_fit(
    est: DMP | RidgeRBF, prim: Primitive, t: FloatArray, q: FloatArray, start: float,
    lambda2: float | None, callback: Callable[[dict], Any] | None,
) -> None:
    """Fill ``prim.metrics`` (Table 1 on the training data), set ``est.primitive_`` and
    the one-entry ``est.history_``, then call ``callback`` with a copy of that entry.

    ``start`` is ``time.perf_counter()`` at the start of the fit. The cost is
    the squared residual norm, plus ``lambda2`` × the squared acceleration
    norm when ``lambda2`` is given (ridge; None for the DMP).
    """
    seconds = time.perf_counter() - start
    prim.metrics = table1(prim, t, q)
    prim.metrics["seconds"] = seconds
    est.primitive_ = prim
    residual = prim.metrics["residual_norm"]
    if lambda2 is None:
        cost = residual**2
    else:
        cost = float(residual**2 + lambda2 * prim.metrics["acceleration_norm"] ** 2)
    info = {"iteration": 1, "cost": cost, "residual": residual, "n_features": est.n_features_,
            "seconds": seconds, "lambda1": 0.0, "lambda2": 0.0 if lambda2 is None else lambda2}
    est.history_ = [info]
    if callback is not None:
        callback(dict(info))


# --------------------------------------------------------------------------- DMP core


def dmp_imitate(
    t: ArrayLike,
    q: ArrayLike,
    *,
    n_basis: int = 10,
    alpha_z: float = 25.0,
    beta_z: float | None = None,
    alpha_x: float | None = None,
    regularization: float = 1e-10,
    substeps: int = 10,
) -> dict[str, Any]:
    """Fit a discrete DMP to one demonstration by regression on the forcing term.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], strictly increasing (uniform for a faithful rollout).
    q : array_like, shape (N, n)
        Joint angles [rad].
    n_basis : int
        Basis functions per joint.
    alpha_z, beta_z : float
        Gains of the transformation system (β_z defaults to α_z / 4).
    alpha_x : float, optional
        Decay of the canonical system (default ln 100: x = 0.01 at the end).
    regularization : float
        Ridge term added to the normal equations of the weight regression,
        relative to their largest diagonal entry.
    substeps : int
        Integration sub-steps per sample used by :func:`dmp_rollout`.

    Returns
    -------
    dict
        The DMP parameters as stored in ``Primitive.dmp`` (see
        :mod:`app.core.model.primitive`): ``tau, alpha_z, beta_z, alpha_x,
        basis_centers (b,), basis_widths (b,), weights (b, n), start (n,),
        start_velocity (n,), goal (n,), dt, substeps, n_basis, t_start``.
    """
    t, q = check_trajectory(t, q, min_samples=3)
    if isinstance(n_basis, bool) or not isinstance(n_basis, (int, np.integer)) or n_basis < 1:
        raise ValueError(f"n_basis: expected a positive integer, got {n_basis!r}")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
    if not alpha_z > 0:
        raise ValueError(f"alpha_z: expected > 0, got {alpha_z}")
    beta_z = alpha_z / 4.0 if beta_z is None else float(beta_z)
    alpha_x = math.log(100.0) if alpha_x is None else float(alpha_x)
    if not alpha_x > 0:
        raise ValueError(f"alpha_x: expected > 0, got {alpha_x}")
    if regularization < 0:
        raise ValueError(f"regularization: expected >= 0, got {regularization}")
    tau = float(t[-1] - t[0])
    dt = tau / (t.shape[0] - 1)

    yd = np.gradient(q, t, axis=0, edge_order=2)
    ydd = np.gradient(yd, t, axis=0, edge_order=2)
    goal = q[-1].copy()
    centers = np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))
    widths = _phase_widths(centers)
    x = np.exp(-alpha_x * (t - t[0]) / tau)
    phi = _forcing_features(x, centers, widths)  # (N, b)
    target = tau**2 * ydd - alpha_z * (beta_z * (goal - q) - tau * yd)  # (N, n)
    gram = phi.T @ phi
    gram[np.diag_indices_from(gram)] += regularization * max(float(np.max(np.diag(gram))), 1e-300)
    weights = scipy.linalg.solve(gram, phi.T @ target, assume_a="pos")
    return {
        "n_basis": int(n_basis),
        "tau": tau,
        "alpha_z": float(alpha_z),
        "beta_z": float(beta_z),
        "alpha_x": alpha_x,
        "basis_centers": centers,
        "basis_widths": widths,
        "weights": weights,
        "start": q[0].copy(),
        "start_velocity": yd[0].copy(),
        "goal": goal,
        "dt": dt,
        "substeps": int(substeps),
        "t_start": float(t[0]),
    }


def _phase_widths(centers: FloatArray) -> FloatArray:
    if centers.shape[0] == 1:
        return np.array([1.0])
    gaps = np.abs(np.diff(centers))
    gaps = np.append(gaps, gaps[-1])
    return 1.0 / gaps**2


def _forcing_features(x: FloatArray, centers: FloatArray, widths: FloatArray) -> FloatArray:
    """``x φ_b(x) / Σ φ(x)``, shape (len(x), b)."""
    phi = np.exp(-widths * (x[:, None] - centers) ** 2)
    return x[:, None] * phi / np.maximum(phi.sum(axis=1, keepdims=True), 1e-300)


def _expm_small(m: FloatArray) -> FloatArray:
    """Matrix exponential of a small matrix: scaling and squaring with an 18-term Taylor series.

    (For the 3 × 3 ZOH matrix this is ~100× faster than ``scipy.linalg.expm`` and exact to
    rounding: after scaling ‖m‖ ≤ 0.5, the truncation error is below 0.5¹⁸/18! ≈ 6e-22.)
    """
    norm = float(np.max(np.sum(np.abs(m), axis=1)))
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    a = m / 2.0**squarings
    term = np.eye(m.shape[0])
    out = term.copy()
    for k in range(1, 19):
        term = term @ a / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def _rollout_grid(params: dict[str, Any], t_end: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Integrate the DMP on its sample grid from t_start up to at least ``t_end``.

    Returns the grid (M,) and y, ẏ, ÿ on it, each (M, n).
    """
    tau = float(params["tau"])
    az, bz, ax = float(params["alpha_z"]), float(params["beta_z"]), float(params["alpha_x"])
    dt, sub = float(params["dt"]), int(params["substeps"])
    t0 = float(params.get("t_start", 0.0))
    centers = np.asarray(params["basis_centers"], dtype=np.float64)
    widths = np.asarray(params["basis_widths"], dtype=np.float64)
    w = np.asarray(params["weights"], dtype=np.float64)
    g = np.asarray(params["goal"], dtype=np.float64)
    n_steps = max(int(math.ceil((t_end - t0) / dt - 1e-9)), 1)
    grid = t0 + dt * np.arange(n_steps + 1)

    h = dt / sub
    a_mat = np.array([[0.0, 1.0], [-az * bz / tau**2, -az / tau]])
    aug = np.zeros((3, 3))
    aug[:2, :2] = a_mat
    aug[1, 2] = 1.0
    e_h = _expm_small(aug * h)
    phi_h, gamma_h = e_h[:2, :2], e_h[:2, 2]
    # combine the sub-steps: s_{k+1} = Φ^S s_k + Σ_j Φ^{S-1-j} Γ u_{k,j}
    powers = [np.eye(2)]
    for _ in range(sub - 1):
        powers.append(phi_h @ powers[-1])
    phi_big = phi_h @ powers[-1]
    gains = np.stack([powers[sub - 1 - j] @ gamma_h for j in range(sub)])  # (S, 2)
    mid = grid[:-1, None] + h * (np.arange(sub) + 0.5)  # (M-1, S) sub-step midpoints
    x_mid = np.exp(-ax * (mid - t0) / tau)
    f_mid = _forcing_features(x_mid.ravel(), centers, widths) @ w  # ((M-1)·S, n)
    u = (az * bz * g + f_mid.reshape(mid.shape[0], sub, -1)) / tau**2  # (M-1, S, n)
    drive = np.einsum("sc,ksn->kcn", gains, u)  # (M-1, 2, n)

    state = np.empty((grid.shape[0], 2, g.shape[0]))
    state[0, 0] = params["start"]
    state[0, 1] = params["start_velocity"]
    for k in range(grid.shape[0] - 1):
        state[k + 1] = phi_big @ state[k] + drive[k]
    y, yd = state[:, 0], state[:, 1]
    x = np.exp(-ax * (grid - t0) / tau)
    f = _forcing_features(x, centers, widths) @ w
    ydd = (az * (bz * (g - y) - tau * yd) + f) / tau**2
    return grid, y, yd, ydd


def dmp_rollout(params: dict[str, Any], t: ArrayLike, derivative: int = 0) -> FloatArray:
    """Open-loop rollout of a DMP at arbitrary times.

    Parameters
    ----------
    params : dict
        DMP parameters from :func:`dmp_imitate` (or ``Primitive.dmp``).
    t : array_like, shape (N,)
        Times [s]; values before ``t_start`` are clamped to the start state,
        values after the training domain continue the rollout.
    derivative : {0, 1, 2}
        0 → y [rad], 1 → ẏ [rad/s], 2 → ÿ [rad/s²].

    Returns
    -------
    ndarray, shape (N, n)
    """
    if derivative not in (0, 1, 2):
        raise ValueError(f"derivative: expected 0, 1 or 2, got {derivative!r}")
    tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
    t0 = float(params.get("t_start", 0.0))
    tt = np.maximum(tt, t0)
    t_end = max(float(tt.max()) if tt.size else t0, t0 + float(params["tau"]))
    grid, y, yd, ydd = _rollout_grid(params, t_end)
    dt = float(params["dt"])
    idx = np.clip(((tt - t0) / dt).astype(np.int64), 0, grid.shape[0] - 2)
    s = ((tt - grid[idx]) / dt)[:, None]  # (N, 1) in [0, 1]
    # polynomial coefficients in s for each sample: (N, 6 powers, n)
    nodes = np.stack([y[idx], dt * yd[idx], dt**2 * ydd[idx],
                      y[idx + 1], dt * yd[idx + 1], dt**2 * ydd[idx + 1]], axis=1)  # (N, 6, n)
    coef = np.einsum("bp,Nbn->Npn", _QUINTIC, nodes)
    powers = np.arange(6)
    if derivative == 0:
        mono = s ** powers
    elif derivative == 1:
        mono = np.where(powers >= 1, powers * s ** np.maximum(powers - 1, 0), 0.0) / dt
    else:
        mono = np.where(powers >= 2, powers * (powers - 1) * s ** np.maximum(powers - 2, 0), 0.0) / dt**2
    return np.einsum("Np,Npn->Nn", mono, coef)


# --------------------------------------------------------------------------- estimators


class DMP:
    """Discrete DMP baseline (one demonstration, one DMP per joint).

    Parameters
    ----------
    n_basis : int
        Basis functions per joint (the paper: 10).
    alpha_z, beta_z, alpha_x, regularization, substeps
        See :func:`dmp_imitate`.
    joint_names : sequence of str, optional
        Names for the primitive (default q1 … qn; ``fit(joint_names=...)`` overrides).

    Attributes
    ----------
    params_ : dict
        The fitted DMP parameters.
    n_features_ : int
        ``n_basis``.
    primitive_ : Primitive
        ``method="dmp"``; metrics filled (acceleration/velocity norms by finite
        differences of the rollout at the sample times).
    history_ : list of dict
        One entry (the fit is a single regression).
    """

    def __init__(
        self,
        n_basis: int = 10,
        *,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float | None = None,
        regularization: float = 1e-10,
        substeps: int = 10,
        joint_names: Any = None,
    ) -> None:
        self.n_basis = n_basis
        self.joint_names = joint_names
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.regularization = regularization
        self.substeps = substeps

    def fit(
        self,
        t: ArrayLike,
        q: ArrayLike,
        callback: Callable[[dict], Any] | None = None,
        *,
        joint_names: Any = None,
        demonstration: dict | None = None,
    ) -> DMP:
        """Imitate one demonstration ``q (N, n)`` [rad] sampled at ``t (N,)`` [s] (N ≥ 3)."""
        start = time.perf_counter()
        t, q = check_trajectory(t, q, min_samples=3)
        self.params_ = dmp_imitate(
            t, q, n_basis=self.n_basis, alpha_z=self.alpha_z, beta_z=self.beta_z,
            alpha_x=self.alpha_x, regularization=self.regularization, substeps=self.substeps,
        )
        self.n_features_ = int(self.n_basis)
        n = q.shape[1]
        prim = Primitive(
            method="dmp", joint_names=check_joint_names(self.joint_names if joint_names is None else joint_names, n),
            t_start=float(t[0]), t_end=float(t[-1]), lambda1=0.0, lambda2=0.0,
            centers=np.zeros((n, 0)), widths=np.zeros((n, 0)), theta=np.zeros((0, n)),
            intercepts=np.zeros((n, 1)), coupling="joint", ranking=None, metrics={},
            demonstrations=_provenance(t, demonstration), dmp=self.params_,
            notes=["velocity and acceleration norms by finite differences of the rollout"],
        )
        _finish_fit(self, prim, t, q, start, None, callback)
        return self

    def predict(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Rollout (derivative 0), its velocity (1) or acceleration (2) at ``t``: (N, n)."""
        if not hasattr(self, "params_"):
            raise RuntimeError("DMP: call fit before predict")
        return dmp_rollout(self.params_, t, derivative=derivative)


def ridge_solve(
    t: FloatArray, q: FloatArray, centers: FloatArray, widths: FloatArray, lambda2: float
) -> tuple[FloatArray, FloatArray]:
    """Closed-form ``argmin ‖q − 1cᵀ − Ψθ‖² + λ2 ‖Ψ̈θ‖²``: returns ``(c (n,), θ (k, n))``."""
    psi = rbf_design(t, centers, widths, 0)
    psi2 = rbf_design(t, centers, widths, 2)
    n_samples, k = psi.shape
    a = np.zeros((2 * n_samples, k + 1))
    a[:n_samples, 0] = 1.0
    a[:n_samples, 1:] = psi
    a[n_samples:, 1:] = math.sqrt(lambda2) * psi2
    b = np.zeros((2 * n_samples, q.shape[1]))
    b[:n_samples] = q
    sol, *_ = scipy.linalg.lstsq(a, b, lapack_driver="gelsd")
    return sol[0], sol[1:]


class RidgeRBF:
    """l2-regularised RBF regression with an acceleration penalty (the paper's baseline).

    Parameters
    ----------
    n_features : int
        Number k of uniformly spaced Gaussian features (the paper: 10).
    width : float
        Common width: with ``penalty="relative"`` (default) σ² / T² (T = the
        demonstration's duration [s]), with ``"raw"`` σ² [s²]. Default 0.05
        (σ ≈ 0.22 T; on the 1 s serves the paper's σ² = 0.05 s²).
    lambda2 : float
        Weight of ``‖Ψ̈θ‖²_F``: relative λ2 / T⁴, or raw [s⁴]. Default 1e-4.
    penalty : {"relative", "raw"}
        How ``width`` and ``lambda2`` are given. Relative values make the
        fit the same for any duration (the same samples stretched in time);
        the closed form is linear in q, so it is unit-free either way.
    joint_names : sequence of str, optional
        Names for the primitive (default q1 … qn; ``fit(joint_names=...)`` overrides).

    Attributes
    ----------
    centers_ (k,), widths_ (k,), theta_ (k, n), intercept_ (n,), n_features_,
    width_ (σ² [s²]), lambda2_ (raw [s⁴]),
    primitive_ (``method="ridge"``, metrics filled analytically), history_.
    """

    def __init__(self, n_features: int = 10, width: float = 0.05, lambda2: float = 1e-4, *,
                 penalty: str = "relative", joint_names: Any = None) -> None:
        self.n_features = n_features
        self.joint_names = joint_names
        self.width = width
        self.lambda2 = lambda2
        self.penalty = penalty

    def fit(
        self,
        t: ArrayLike,
        q: ArrayLike,
        callback: Callable[[dict], Any] | None = None,
        *,
        joint_names: Any = None,
        demonstration: dict | None = None,
    ) -> RidgeRBF:
        """Fit one demonstration ``q (N, n)`` [rad] at ``t (N,)`` [s] in closed form (N ≥ 2)."""
        start = time.perf_counter()
        t, q = check_trajectory(t, q, min_samples=2)
        k = self.n_features
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"n_features: expected a positive integer, got {k!r}")
        if not (np.isfinite(self.width) and self.width > 0):
            raise ValueError(f"width: expected σ² > 0 in s², got {self.width!r}")
        if not (np.isfinite(self.lambda2) and self.lambda2 >= 0):
            raise ValueError(f"lambda2: expected >= 0, got {self.lambda2!r}")
        if self.penalty not in ("relative", "raw"):
            raise ValueError(f"penalty: expected 'relative' or 'raw', got {self.penalty!r}")
        n = q.shape[1]
        T = float(t[-1] - t[0])
        width, lambda2 = float(self.width), float(self.lambda2)
        if self.penalty == "relative":
            width, lambda2 = width * T ** 2, lambda2 * T ** 4
        self.width_, self.lambda2_ = width, lambda2
        self.centers_ = np.linspace(t[0], t[-1], int(k))
        self.widths_ = np.full(int(k), width)
        self.intercept_, self.theta_ = ridge_solve(t, q, self.centers_, self.widths_, lambda2)
        self.n_features_ = int(k)
        prim = Primitive(
            method="ridge", joint_names=check_joint_names(self.joint_names if joint_names is None else joint_names, n),
            t_start=float(t[0]), t_end=float(t[-1]), lambda1=0.0, lambda2=lambda2,
            centers=np.tile(self.centers_, (n, 1)), widths=np.tile(self.widths_, (n, 1)),
            theta=self.theta_, intercepts=self.intercept_[:, None], coupling="joint",
            ranking=None, metrics={}, demonstrations=_provenance(t, demonstration), dmp=None, notes=[],
        )
        _finish_fit(self, prim, t, q, start, lambda2, callback)
        return self

    def predict(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """q̂ (derivative 0), q̇ (1) or q̈ (2) at ``t``: (N, n)."""
        if not hasattr(self, "primitive_"):
            raise RuntimeError("RidgeRBF: call fit before predict")
        return self.primitive_.evaluate(t, derivative=derivative)
