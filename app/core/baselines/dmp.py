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

The l2-regularised RBF regression (:class:`~app.core.baselines.ridge.RidgeRBF`)
is in :mod:`app.core.baselines.ridge`, the rollout in :mod:`app.core.model.rollout`.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from app.core.baselines.finish import finish_fit, provenance
from app.core.model.primitive import Primitive
from app.core.model.rollout import _forcing_features, _phase_widths, dmp_rollout
from app.core.model.validation import check_joint_names, check_trajectory

__all__ = ["DMP", "dmp_imitate", "dmp_rollout"]

FloatArray = NDArray[np.float64]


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
            demonstrations=provenance(t, demonstration), dmp=self.params_,
            notes=["velocity and acceleration norms by finite differences of the rollout"],
        )
        finish_fit(self, prim, t, q, start, None, callback)
        return self

    def predict(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Rollout (derivative 0), its velocity (1) or acceleration (2) at ``t``: (N, n)."""
        if not hasattr(self, "params_"):
            raise RuntimeError("DMP: call fit before predict")
        return dmp_rollout(self.params_, t, derivative=derivative)

