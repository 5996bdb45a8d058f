"""The DMP rollout: a discrete DMP's parameters → q, q̇, q̈ at any t (what ``Primitive.evaluate`` plays).

Open loop from the demonstration's start position and velocity, integrated
exactly for the linear part (matrix exponential) with the forcing term held at
each sub-step's midpoint, ``substeps`` sub-steps per sample, and returned at
any t by quintic Hermite interpolation of (y, ẏ, ÿ) on the sample grid, so
``derivative=1, 2`` are the exact derivatives of ``derivative=0``. The model
(:class:`~app.core.baselines.dmp.DMP`, :func:`~app.core.baselines.dmp.dmp_imitate`)
is described in :mod:`app.core.baselines.dmp`; the rollout lives here, beside
the primitive, so that both the primitive and the baselines reach it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["dmp_rollout"]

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

