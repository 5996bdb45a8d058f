"""Meeting a posture exactly: the least-change correction of a primitive's parameters.

A cLSDP primitive's posture at time t is linear in its parameters
z = [θ (p); c (n)]: q̂(t) = A z with A = [diag(s) Ψ(t) | I_n] (n × P, P = p + n).
Among all z' with A z' = q*, the one closest to z in the metric W⁻¹ is

    z' = z + W Aᵀ (A W Aᵀ)⁻¹ (q* − A z)

(closed form; A W Aᵀ is positive definite whenever W is, since A contains I_n).
Three metrics, i.e. three meanings of "least change":

``parameters``
    W = I: the minimum Euclidean change of θ and the intercepts (both in the
    units of q: a unit of θ_k moves q by a unit at a feature's peak).
``movement``
    W = (BᵀB / G)⁻¹ with B the map z → q̂ on a G-point phase grid: the
    smallest change of the whole movement (mean squared over time), so the
    correction is taken up near t and fades over the movement, instead of
    shifting every sample by an intercept.
``demonstrations``
    W = the demonstrations' covariance of z: the correction moves the
    parameters the way they vary between the demonstrations (ProMP's
    conditioning on a posture, Paraschos et al. 2013, with the cLSDP θ as weights).

A small ridge (10⁻⁶ of W's mean diagonal) keeps every W positive definite.
:func:`pin_gain` precomputes K = W Aᵀ (A W Aᵀ)⁻¹ once per policy, so a query's
correction is one (P × n) product.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve, solve

__all__ = ["METRICS", "MAX_MOVEMENT_PARAMETERS", "metric_matrix", "pin_gain", "pin_posture", "posture_row"]

FloatArray = NDArray[np.float64]
METRICS = ("parameters", "movement", "demonstrations")
#: Largest P = p + n for the ``movement`` metric (a P × P factorisation; larger models skip it).
MAX_MOVEMENT_PARAMETERS = 1500
_GRID = 200
_RIDGE = 1e-6


def posture_row(base: Any, t: float) -> FloatArray:
    """A = [diag(s) Ψ(t) | I] (n × P): q̂(t) = A z for base's features."""
    return np.hstack([base.design(np.array([float(t)]))[:, 0, :], np.eye(base.n_joints)])


def _movement_gram(base: Any) -> FloatArray:
    """BᵀB / G (P × P) with B: z → q̂ on a phase grid of G points (all joints stacked)."""
    grid = np.linspace(base.t_start, base.t_end, _GRID)
    blocks = base.design(grid)                               # (n, G, p)
    n = base.n_joints
    gram_theta = np.einsum("igp,igr->pr", blocks, blocks)    # Σ_i Ψ_iᵀ Ψ_i
    cross = blocks.sum(axis=1).T                             # (p, n): Σ_g Ψ_i(g) per joint
    top = np.hstack([gram_theta, cross])
    bottom = np.hstack([cross.T, _GRID * np.eye(n)])
    return np.vstack([top, bottom]) / _GRID


def metric_matrix(base: Any, kind: str, Z: FloatArray | None = None) -> tuple[str, FloatArray]:
    """The metric's W (``inverse=False``) or W⁻¹ for ``movement``: (form, matrix).

    Returns ``("W", W)`` for ``parameters`` / ``demonstrations`` and
    ``("inverse", W⁻¹)`` for ``movement`` (it is built as a Gram matrix).
    ``Z`` (d, P) are the demonstrations' parameters (``demonstrations`` only).
    """
    P = base.n_features + base.n_joints
    if kind == "parameters":
        return "W", np.eye(P)
    if kind == "movement":
        if P > MAX_MOVEMENT_PARAMETERS:
            raise ValueError(f"the movement metric handles at most {MAX_MOVEMENT_PARAMETERS} parameters, got {P}")
        G = _movement_gram(base)
        return "inverse", G + _RIDGE * float(np.trace(G)) / P * np.eye(P)
    if kind == "demonstrations":
        if Z is None or Z.shape[0] < 2:
            raise ValueError("the demonstrations metric needs the parameters of at least 2 demonstrations")
        S = np.cov(np.asarray(Z, dtype=float).T).reshape(P, P)
        scale = float(np.trace(S)) / P
        return "W", S + _RIDGE * (scale if scale > 0 else 1.0) * np.eye(P)
    raise ValueError(f"correction {kind!r}: expected one of {METRICS}")


def pin_gain(base: Any, t: float, kind: str = "parameters", Z: FloatArray | None = None
             ) -> tuple[FloatArray, FloatArray]:
    """K = W Aᵀ (A W Aᵀ)⁻¹ (P × n) and A (n × P) of the correction at time t."""
    A = posture_row(base, t)
    form, M = metric_matrix(base, kind, Z)
    WAt = solve(M, A.T, assume_a="pos") if form == "inverse" else M @ A.T
    K = WAt @ cho_solve(cho_factor(A @ WAt), np.eye(A.shape[0]))
    return K, A


def pin_posture(base: Any, z: FloatArray, t: float, posture: FloatArray, kind: str = "parameters",
                Z: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """The least-change correction of z = [θ; c] so that q̂(t) equals ``posture`` exactly.

    Parameters
    ----------
    base : Primitive
        The cLSDP primitive whose features z is on.
    z : ndarray, shape (p + n,)
    t : float
        The time [s] (t_start for the start posture).
    posture : ndarray, shape (n,)
        The requested q(t) [rad].
    kind : {"parameters", "movement", "demonstrations"}
        The metric (module docstring).
    Z : ndarray, shape (d, p + n), optional
        The demonstrations' parameters (``demonstrations``).

    Returns
    -------
    z_new : ndarray, shape (p + n,)
    residual : ndarray, shape (n,)
        posture − q̂(t) before the correction [rad].
    """
    K, A = pin_gain(base, t, kind, Z)
    r = np.asarray(posture, dtype=float) - A @ z
    return z + K @ r, r
