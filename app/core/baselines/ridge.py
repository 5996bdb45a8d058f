"""The l2-regularised RBF regression baseline of the paper's Table 1.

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

from app.core.baselines.finish import finish_fit, provenance
from app.core.fit.basis import rbf_design
from app.core.model.primitive import Primitive
from app.core.model.validation import check_joint_names, check_trajectory

__all__ = ["RidgeRBF", "ridge_solve"]

FloatArray = NDArray[np.float64]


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
            ranking=None, metrics={}, demonstrations=provenance(t, demonstration), dmp=None, notes=[],
        )
        finish_fit(self, prim, t, q, start, lambda2, callback)
        return self

    def predict(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """q̂ (derivative 0), q̇ (1) or q̈ (2) at ``t``: (N, n)."""
        if not hasattr(self, "primitive_"):
            raise RuntimeError("RidgeRBF: call fit before predict")
        return self.primitive_.evaluate(t, derivative=derivative)
