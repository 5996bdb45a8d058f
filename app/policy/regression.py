"""The map from task conditions c (m,) to per-demonstration parameters z (P,): ridge or a GP.

Both estimators are scikit-learn's, fitted on standardised data:

- inputs: x̃ = (c − mean) / scale per dimension (scale = the conditions'
  standard deviation; 1 for a dimension that does not vary);
- targets: z̃ = (z − mean) / s with one scale s for all P targets (the RMS
  of the centred targets), so θ and intercepts keep their relative sizes
  (they are in the same units: a unit of θ moves q by a unit at a feature's peak).

``ridge``: :class:`sklearn.linear_model.RidgeCV` (α by its efficient
leave-one-out error over a log grid, unless ``alpha`` is given). Its
predictive std is σ_t √(1 + h(x)) with σ_t the leave-one-out RMS error of
target t and h(x) = 1/d + x̃ᵀ (X̃ᵀX̃ + αI)⁻¹ x̃ (x̃ centred) the leverage of x.

``gp``: :class:`sklearn.gaussian_process.GaussianProcessRegressor` with
kernel a² · RBF(ℓ) + WhiteKernel(σ_n²) (isotropic on the standardised inputs,
hyper-parameters by marginal likelihood), prior mean = the demonstrations'
mean, so far from the data it falls back to the mean demonstration with a
large std.

:meth:`ConditionRegressor.to_dict` writes the fitted parameters (ridge: α,
coefficients, intercept, σ_t, the leverage matrix; GP: a², ℓ, σ_n² and the
training inputs/targets), never a pickle; :meth:`from_dict` rebuilds the same
predictor (the GP refits with its hyper-parameters fixed: the same Cholesky).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ConditionRegressor", "ESTIMATORS", "RIDGE_ALPHAS"]

FloatArray = NDArray[np.float64]
ESTIMATORS = ("ridge", "gp")
#: α grid of ridge's leave-one-out choice (standardised inputs and targets).
RIDGE_ALPHAS = tuple(float(a) for a in np.logspace(-6, 3, 19))


def _scale(A: FloatArray) -> FloatArray:
    s = A.std(axis=0)
    return np.where(s > 1e-12 * max(1.0, float(np.abs(A).max(initial=0.0))), s, 1.0)


@dataclass(eq=False)
class ConditionRegressor:
    """Ridge or GP regression from conditions (d, m) to targets (d, P); scikit-learn's estimators.

    Parameters
    ----------
    estimator : {"ridge", "gp"}
    alpha : float, optional
        Ridge's α on the standardised data (default: chosen by leave-one-out).
    kernel : dict, optional
        GP only: fixed hyper-parameters ``amplitude``, ``length_scale``,
        ``noise_level`` (default: by marginal likelihood).
    """

    estimator: str = "gp"
    alpha: float | None = None
    kernel: dict[str, float] | None = None
    x_mean_: FloatArray = field(default=None, repr=False)  # type: ignore[assignment]
    x_scale_: FloatArray = field(default=None, repr=False)  # type: ignore[assignment]
    y_mean_: FloatArray = field(default=None, repr=False)  # type: ignore[assignment]
    y_scale_: float = 1.0
    params_: dict[str, Any] = field(default_factory=dict, repr=False)
    _model: Any = field(default=None, repr=False)

    def fit(self, C: Any, Z: Any) -> ConditionRegressor:
        """Fit on d conditions C (d, m) and their targets Z (d, P); returns self."""
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator {self.estimator!r}: expected one of {ESTIMATORS}")
        C = np.asarray(C, dtype=float)
        Z = np.asarray(Z, dtype=float)
        if C.ndim != 2 or Z.ndim != 2 or C.shape[0] != Z.shape[0]:
            raise ValueError(f"conditions {C.shape} and targets {Z.shape}: expected (d, m) and (d, P)")
        if C.shape[0] < 1:
            raise ValueError("no conditions to fit")
        if not (np.all(np.isfinite(C)) and np.all(np.isfinite(Z))):
            raise ValueError("conditions or targets contain NaN or infinity")
        self.x_mean_, self.x_scale_ = C.mean(axis=0), _scale(C)
        self.y_mean_ = Z.mean(axis=0)
        Yc = Z - self.y_mean_
        rms = float(np.sqrt(np.mean(Yc ** 2)))
        self.y_scale_ = rms if rms > 0 else 1.0
        X = (C - self.x_mean_) / self.x_scale_
        Y = Yc / self.y_scale_
        if self.estimator == "ridge":
            self.params_ = self._fit_ridge(X, Y)
        else:
            self.params_ = self._fit_gp(X, Y)
        return self

    # ------------------------------------------------------------------ the two estimators
    def _fit_ridge(self, X: FloatArray, Y: FloatArray) -> dict[str, Any]:
        from sklearn.linear_model import Ridge, RidgeCV

        d, m = X.shape
        if self.alpha is None and d >= 3:
            model = RidgeCV(alphas=RIDGE_ALPHAS, store_cv_results=True).fit(X, Y)
            alpha = float(model.alpha_)
            k = int(np.argmin(np.abs(np.asarray(RIDGE_ALPHAS) - alpha)))
            loo = np.asarray(model.cv_results_)[:, :, k]  # (d, P) squared leave-one-out errors
        else:
            alpha = 1.0 if self.alpha is None else float(self.alpha)  # too few rows to choose α
            model = Ridge(alpha=alpha).fit(X, Y)
            loo = self._ridge_loo(X, Y, alpha) if d >= 2 else np.zeros_like(Y)
        noise = np.sqrt(np.mean(loo, axis=0))
        Xc = X - X.mean(axis=0)
        precision = np.linalg.inv(Xc.T @ Xc + alpha * np.eye(m))
        return {"alpha": alpha, "coef": np.asarray(model.coef_, dtype=float).reshape(Y.shape[1], m),
                "intercept": np.asarray(model.intercept_, dtype=float).reshape(Y.shape[1]),
                "noise_std": noise, "precision": precision, "x_centre": X.mean(axis=0), "n_train": d}

    @staticmethod
    def _ridge_loo(X: FloatArray, Y: FloatArray, alpha: float) -> FloatArray:
        """Squared leave-one-out errors (d, P) of ridge with an intercept, in closed form."""
        d, m = X.shape
        A = np.column_stack([np.ones(d), X])
        D = np.diag([0.0] + [alpha] * m)
        H = A @ np.linalg.pinv(A.T @ A + D) @ A.T
        R = Y - H @ Y
        h = np.clip(np.diag(H), None, 1 - 1e-9)
        return (R / (1 - h)[:, None]) ** 2

    def _fit_gp(self, X: FloatArray, Y: FloatArray) -> dict[str, Any]:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        if self.kernel is not None:
            fixed = self.kernel
            kernel = (ConstantKernel(fixed["amplitude"], "fixed") * RBF(fixed["length_scale"], "fixed")
                      + WhiteKernel(fixed["noise_level"], "fixed"))
            gp = GaussianProcessRegressor(kernel=kernel, optimizer=None, normalize_y=False)
        else:
            kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(1.0, (1e-2, 1e3))
                      + WhiteKernel(1e-2, (1e-8, 1e1)))
            gp = GaussianProcessRegressor(kernel=kernel, normalize_y=False, n_restarts_optimizer=2,
                                          random_state=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(X, Y)
        k = gp.kernel_
        params = {"amplitude": float(k.k1.k1.constant_value), "length_scale": float(k.k1.k2.length_scale),
                  "noise_level": float(k.k2.noise_level), "X": X, "Y": Y,
                  "log_marginal_likelihood": float(gp.log_marginal_likelihood_value_)}
        self._model = gp
        return params

    def kernel_params(self) -> dict[str, float]:
        """GP: the fitted hyper-parameters (to fix them in another fit, e.g. leave-one-out)."""
        return {k: float(self.params_[k]) for k in ("amplitude", "length_scale", "noise_level")}

    def _gp(self) -> Any:
        """The GP with its fitted hyper-parameters (rebuilt, hyper-parameters fixed, after a load)."""
        if self._model is None:
            p = self.params_
            again = ConditionRegressor("gp", kernel=self.kernel_params())
            again._fit_gp(p["X"], p["Y"])
            self._model = again._model
        return self._model

    # ------------------------------------------------------------------ prediction
    def predict(self, C: Any) -> tuple[FloatArray, FloatArray]:
        """Mean and predictive std of the targets at conditions C (M, m) or (m,).

        Returns
        -------
        mean, std : ndarray, shape (M, P) (or (P,) for a single condition)
            In the targets' units.
        """
        C = np.asarray(C, dtype=float)
        single = C.ndim == 1
        C2 = np.atleast_2d(C)
        X = (C2 - self.x_mean_) / self.x_scale_
        p = self.params_
        if self.estimator == "ridge":
            mean = X @ p["coef"].T + p["intercept"]
            Xc = X - p["x_centre"]
            h = 1.0 / p["n_train"] + np.einsum("ij,jk,ik->i", Xc, p["precision"], Xc)
            std = np.sqrt(1.0 + h)[:, None] * p["noise_std"][None, :]
        else:
            mean, s = self._gp().predict(X, return_std=True)
            mean = np.asarray(mean).reshape(X.shape[0], -1)
            std = np.asarray(s).reshape(X.shape[0], -1)
            if std.shape[1] == 1 and mean.shape[1] > 1:
                std = np.repeat(std, mean.shape[1], axis=1)
        mean = self.y_mean_ + self.y_scale_ * mean
        std = self.y_scale_ * std
        return (mean[0], std[0]) if single else (mean, std)

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """The fitted parameters as plain JSON-ready lists and numbers."""
        p = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.params_.items()}
        return {"estimator": self.estimator, "alpha_given": self.alpha, "x_mean": self.x_mean_.tolist(),
                "x_scale": self.x_scale_.tolist(), "y_mean": self.y_mean_.tolist(),
                "y_scale": float(self.y_scale_), "params": p}

    @classmethod
    def from_dict(cls, data: dict[str, Any], m: int, P: int, d: int) -> ConditionRegressor:
        """Rebuild from :meth:`to_dict` with m inputs, P targets and d training rows (checked)."""
        from app.policy.validate import PolicyError, array, number, require

        est = require(data, "estimator", "regression")
        if est not in ESTIMATORS:
            raise PolicyError(f"field 'regression.estimator': {est!r}, expected one of {ESTIMATORS}")
        out = cls(estimator=est)
        given = data.get("alpha_given")
        out.alpha = None if given is None else number(given, "regression.alpha_given", minimum=0.0)
        out.x_mean_ = array(require(data, "x_mean", "regression"), "regression.x_mean", (m,))
        out.x_scale_ = array(require(data, "x_scale", "regression"), "regression.x_scale", (m,), positive=True)
        out.y_mean_ = array(require(data, "y_mean", "regression"), "regression.y_mean", (P,))
        out.y_scale_ = number(require(data, "y_scale", "regression"), "regression.y_scale", minimum=0.0,
                              positive=True)
        p = require(data, "params", "regression")
        if not isinstance(p, dict):
            raise PolicyError("field 'regression.params': expected an object")
        w = "regression.params"
        if est == "ridge":
            out.params_ = {
                "alpha": number(require(p, "alpha", w), f"{w}.alpha", minimum=0.0),
                "coef": array(require(p, "coef", w), f"{w}.coef", (P, m)),
                "intercept": array(require(p, "intercept", w), f"{w}.intercept", (P,)),
                "noise_std": array(require(p, "noise_std", w), f"{w}.noise_std", (P,), nonneg=True),
                "precision": array(require(p, "precision", w), f"{w}.precision", (m, m)),
                "x_centre": array(require(p, "x_centre", w), f"{w}.x_centre", (m,)),
                "n_train": int(number(require(p, "n_train", w), f"{w}.n_train", minimum=1.0)),
            }
        else:
            out.params_ = {
                "amplitude": number(require(p, "amplitude", w), f"{w}.amplitude", minimum=0.0, positive=True),
                "length_scale": number(require(p, "length_scale", w), f"{w}.length_scale", minimum=0.0,
                                       positive=True),
                "noise_level": number(require(p, "noise_level", w), f"{w}.noise_level", minimum=0.0,
                                      positive=True),
                "X": array(require(p, "X", w), f"{w}.X", (d, m)),
                "Y": array(require(p, "Y", w), f"{w}.Y", (d, P)),
                "log_marginal_likelihood": p.get("log_marginal_likelihood"),
            }
        return out
