"""Table-1 metrics of one primitive: parameters, velocity / acceleration / residual norms, peaks.

Definitions (t in seconds, q in radians, all norms Frobenius over the N × n
window of samples):

* **parameters** (:func:`n_parameters`) — non-zero parameters as the paper
  counts them: LSDP ``k × n`` (k non-zero rows of θ; intercepts not counted),
  cLSDP ``k`` (non-zero rows of θ, independent of the DoF), l2-regularised
  regression ``(k + 1) × n`` (features plus the intercept) and DMP
  ``(n_basis + 1) × n`` (weights plus the goal), which is the paper's "11 × 7"
  for both baselines. :func:`parameter_label` gives the "k × n" text.
* **velocity norm** ‖q̂̇‖_F = ‖Ψ̇θ‖_F and **acceleration norm** ‖q̂̈‖_F = ‖Ψ̈θ‖_F
  at the sample times: analytic (``Primitive.evaluate(derivative=1, 2)``) for
  the RBF models; for a DMP by second-order finite differences of the rollout
  positions at the sample times (``numpy.gradient``, edge order 2) — the
  paper's convention for DMPs (its rollouts' accelerations are measured, not
  modelled). ``derivative_method`` in :func:`table1` says which was used.
* **residual norm** ‖q − q̂‖_F.
* **peaks** — max |q̇| and |q̈| per joint.

The smoothness frontier is in :mod:`app.core.evaluate.frontier`, the joint-limit
checks (:func:`~app.core.evaluate.joint_limits.check_limits`) in
:mod:`app.core.evaluate.joint_limits`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.model.primitive import Primitive

__all__ = [
    "n_parameters",
    "parameter_label",
    "trajectory",
    "velocity_norm",
    "acceleration_norm",
    "residual_norm",
    "peak_velocity",
    "peak_acceleration",
    "table1",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- parameter counts


def _nonzero_rows(theta: FloatArray) -> int:
    if theta.size == 0:
        return 0
    return int(np.count_nonzero(np.any(theta != 0, axis=1)))


def n_parameters(primitive: Primitive) -> int:
    """Number of non-zero parameters as counted in the paper's Table 1 (see module doc)."""
    n = primitive.n_joints
    if primitive.method == "dmp":
        return (primitive.n_features + 1) * n
    k = _nonzero_rows(primitive.theta)
    if primitive.method == "clsdp":
        return k
    if primitive.method == "ridge":
        return (k + 1) * n
    return k * n


def parameter_label(primitive: Primitive) -> str:
    """The count as the paper prints it: ``"k × n"`` or ``"p"`` for cLSDP."""
    n = primitive.n_joints
    if primitive.method == "clsdp":
        return str(n_parameters(primitive))
    return f"{n_parameters(primitive) // n} × {n}"


# --------------------------------------------------------------------------- trajectory metrics


def _times(t: ArrayLike, min_samples: int = 3) -> FloatArray:
    tt = np.asarray(t, dtype=np.float64)
    if tt.ndim != 1 or tt.shape[0] < min_samples:
        raise ValueError(f"t: expected a 1-D array of at least {min_samples} times, got shape {tt.shape}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise ValueError("t: times must be finite and strictly increasing")
    return tt


def _primitive_times(primitive: Primitive, t: ArrayLike) -> FloatArray:
    """``t`` checked for ``primitive``: N ≥ 3 for a DMP (second-order finite differences), else N ≥ 2."""
    return _times(t, 3 if primitive.method == "dmp" else 2)


def trajectory(primitive: Primitive, t: ArrayLike, demo: int = 0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(q̂, q̇, q̈)`` at the sample times ``t`` as the metrics use them, each (N, n).

    ``t`` (N,) [s], strictly increasing, N ≥ 3 for a DMP (N ≥ 2 otherwise);
    ``demo`` selects a cLSDP primitive's demonstration. Units rad, rad/s,
    rad/s². Analytic for RBF models; finite differences of the rollout for a DMP.
    """
    tt = _primitive_times(primitive, t)
    qh = primitive.evaluate(tt, 0, demo)
    if primitive.method == "dmp":
        qd = np.gradient(qh, tt, axis=0, edge_order=2)
        qdd = np.gradient(qd, tt, axis=0, edge_order=2)
    else:
        qd = primitive.evaluate(tt, 1, demo)
        qdd = primitive.evaluate(tt, 2, demo)
    return qh, qd, qdd


def velocity_norm(primitive: Primitive, t: ArrayLike, demo: int = 0) -> float:
    """‖q̂̇‖_F at the sample times [rad/s] (analytic; finite differences for a DMP)."""
    return float(np.linalg.norm(trajectory(primitive, t, demo)[1]))


def acceleration_norm(primitive: Primitive, t: ArrayLike, demo: int = 0) -> float:
    """‖q̂̈‖_F at the sample times [rad/s²] (analytic; finite differences for a DMP)."""
    return float(np.linalg.norm(trajectory(primitive, t, demo)[2]))


def residual_norm(primitive: Primitive, t: ArrayLike, q: ArrayLike, demo: int = 0) -> float:
    """‖q − q̂‖_F [rad] over the samples ``q (N, n)`` at ``t (N,)``."""
    tt = _primitive_times(primitive, t)
    qq = np.asarray(q, dtype=np.float64)
    if qq.shape != (tt.shape[0], primitive.n_joints):
        raise ValueError(f"q: expected shape ({tt.shape[0]}, {primitive.n_joints}), got {qq.shape}")
    return float(np.linalg.norm(qq - primitive.evaluate(tt, 0, demo)))


def peak_velocity(primitive: Primitive, t: ArrayLike, demo: int = 0) -> FloatArray:
    """max_t |q̂̇_i(t)| per joint [rad/s], shape (n,)."""
    return np.max(np.abs(trajectory(primitive, t, demo)[1]), axis=0)


def peak_acceleration(primitive: Primitive, t: ArrayLike, demo: int = 0) -> FloatArray:
    """max_t |q̂̈_i(t)| per joint [rad/s²], shape (n,)."""
    return np.max(np.abs(trajectory(primitive, t, demo)[2]), axis=0)


def table1(primitive: Primitive, t: ArrayLike, q: ArrayLike, demo: int = 0) -> dict[str, Any]:
    """All Table-1 metrics of one primitive on one demonstration.

    Returns
    -------
    dict
        ``n_parameters`` (int), ``parameters`` (label), ``residual_norm``,
        ``velocity_norm``, ``acceleration_norm``, ``peak_velocity`` (n floats),
        ``peak_acceleration`` (n floats), ``derivative_method``
        ("analytic" or "finite differences").
    """
    qq = np.asarray(q, dtype=np.float64)
    qh, qd, qdd = trajectory(primitive, t, demo)
    if qq.shape != qh.shape:
        raise ValueError(f"q: expected shape {qh.shape}, got {qq.shape}")
    return {
        "n_parameters": n_parameters(primitive),
        "parameters": parameter_label(primitive),
        "residual_norm": float(np.linalg.norm(qq - qh)),
        "velocity_norm": float(np.linalg.norm(qd)),
        "acceleration_norm": float(np.linalg.norm(qdd)),
        "peak_velocity": np.max(np.abs(qd), axis=0).tolist(),
        "peak_acceleration": np.max(np.abs(qdd), axis=0).tolist(),
        "derivative_method": "finite differences" if primitive.method == "dmp" else "analytic",
    }
