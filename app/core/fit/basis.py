"""Gaussian (squared-exponential) RBF features and their derivatives.

Notation (Koç & Peters, *Learning to Serve*, RA-L 2019)
-------------------------------------------------------
A feature is ``ψ(t; μ, σ²) = exp(−(t − μ)² / (2 σ²))`` with centre ``μ`` in
seconds and width ``σ²`` in s². With ``d = t − μ`` and ``s = σ²``:

=====================  ==========================================
``ψ``                  ``exp(−d²/(2s))``
``∂ψ/∂t``  (Ψ̇)         ``−(d/s) ψ``
``∂²ψ/∂t²`` (Ψ̈)        ``(d²/s² − 1/s) ψ``
``∂ψ/∂μ``              ``(d/s) ψ``   (= −Ψ̇)
``∂ψ/∂s``              ``d²/(2s²) ψ``
``∂ψ̈/∂μ``              ``(d³/s³ − 3d/s²) ψ``
``∂ψ̈/∂s``              ``(d⁴/(2s⁴) − 5d²/(2s³) + 1/s²) ψ``
=====================  ==========================================

Everything is vectorised by broadcasting; there are no Python loops over
samples or features. ``rbf_design`` is the shared evaluation routine used by
:class:`app.core.model.primitive.Primitive`; the ``*_blocks`` variants evaluate the
per-joint features of the coupled model (cLSDP), where every joint ``i`` has
its own centres ``centers[i]`` and widths ``widths[i]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "rbf_design",
    "rbf_param_derivatives",
    "rbf_design_blocks",
    "rbf_param_derivatives_blocks",
    "rbf_features",
]

FloatArray = NDArray[np.float64]


def _prepare(
    t: ArrayLike, centers: ArrayLike, widths: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    t = np.asarray(t, dtype=float)
    c = np.asarray(centers, dtype=float)
    w = np.asarray(widths, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be 1-D (N,), got shape {t.shape}")
    if c.shape != w.shape:
        raise ValueError(
            f"centers and widths must have the same shape, got {c.shape} and {w.shape}"
        )
    if np.any(~(w > 0)):
        raise ValueError("widths (σ², s²) must be positive and finite")
    return t, c, w


def _terms(t: FloatArray, c: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return ``d = t − μ``, ``1/s`` and ``ψ`` broadcast to ``c.shape[:-1] + (N, k)``."""
    d = t[:, None] - c[..., None, :]
    inv = 1.0 / w[..., None, :]
    psi = np.exp(-0.5 * d * d * inv)
    return d, inv, psi


def rbf_design(
    t: ArrayLike, centers: ArrayLike, widths: ArrayLike, derivative: int = 0
) -> FloatArray:
    """Design matrix Ψ (or its time derivatives) of Gaussian RBFs.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in seconds.
    centers : array_like, shape (k,)
        Centres μ in seconds.
    widths : array_like, shape (k,)
        Widths σ² in s² (must be > 0).
    derivative : {0, 1, 2}
        0 gives Ψ, 1 gives Ψ̇ (1/s), 2 gives Ψ̈ (1/s²).

    Returns
    -------
    ndarray, shape (N, k)
        ``out[a, j] = d^r/dt^r ψ(t[a]; centers[j], widths[j])``.

    Notes
    -----
    ``centers``/``widths`` may also carry leading batch dimensions, e.g.
    (n, k) for per-joint features; the result then has shape (n, N, k).
    """
    t, c, w = _prepare(t, centers, widths)
    d, inv, psi = _terms(t, c, w)
    if derivative == 0:
        return psi
    if derivative == 1:
        return -d * inv * psi
    if derivative == 2:
        return (d * d * inv - 1.0) * inv * psi
    raise ValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")


def rbf_param_derivatives(
    t: ArrayLike, centers: ArrayLike, widths: ArrayLike, derivative: int = 0
) -> tuple[FloatArray, FloatArray]:
    """Derivatives of Ψ, Ψ̇ or Ψ̈ (``derivative=0, 1, 2``) w.r.t. μ and σ².

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in seconds.
    centers, widths : array_like, shape (k,) (or (n, k))
        Centres μ (s) and widths σ² (s²).
    derivative : {0, 1, 2}
        Time-derivative order of the matrix being differentiated.

    Returns
    -------
    d_mu, d_sigma2 : ndarray, shape (N, k) (or (n, N, k))
        ``d_mu[a, j] = ∂/∂μ_j  d^rψ_j(t_a)/dt^r`` and likewise for σ²_j. Since
        each feature depends only on its own parameters, these are the only
        non-zero entries of the full Jacobian.
    """
    t, c, w = _prepare(t, centers, widths)
    if derivative not in (0, 1, 2):
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")
    d, inv, psi = _terms(t, c, w)
    u = d * inv  # d/s
    return _param_terms(u, u * u, inv, psi, derivative)


def _param_terms(u: FloatArray, u2: FloatArray, inv: FloatArray, psi: FloatArray,
                 derivative: int) -> tuple[FloatArray, FloatArray]:
    """``(∂/∂μ, ∂/∂σ²)`` of ``d^rψ/dt^r`` from ``u = d/s``, ``u2 = u²``, ``inv = 1/s`` and ψ."""
    if derivative == 0:
        return u * psi, 0.5 * u2 * psi
    if derivative == 1:
        # ψ̇ = −u ψ ; ∂u/∂μ = −1/s ; ∂u/∂s = −u/s
        return (inv - u2) * psi, (u * inv - 0.5 * u2 * u) * psi
    return (u2 - 3.0 * inv) * u * psi, (0.5 * u2 * u2 - 2.5 * u2 * inv + inv * inv) * psi


def rbf_design_blocks(
    t: ArrayLike, centers: ArrayLike, widths: ArrayLike, derivative: int = 0
) -> FloatArray:
    """Per-joint design matrices for the coupled model (cLSDP).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in seconds.
    centers, widths : array_like, shape (n, k)
        Centres μ (s) and widths σ² (s²): row i holds joint i's features.
    derivative : {0, 1, 2}
        0 gives Ψ, 1 gives Ψ̇ (1/s), 2 gives Ψ̈ (1/s²).

    Returns
    -------
    ndarray, shape (n, N, k)
        Block i is joint i's Ψ (or Ψ̇, Ψ̈). Stacking the blocks vertically
        (``reshape(n * N, k)``) gives the (Nn × k) matrix of Algorithm 2.
    """
    c = np.atleast_2d(np.asarray(centers, dtype=float))
    w = np.atleast_2d(np.asarray(widths, dtype=float))
    return rbf_design(t, c, w, derivative)


def rbf_param_derivatives_blocks(
    t: ArrayLike, centers: ArrayLike, widths: ArrayLike, derivative: int = 0
) -> tuple[FloatArray, FloatArray]:
    """Per-joint version of :func:`rbf_param_derivatives`; shapes (n, N, k)."""
    c = np.atleast_2d(np.asarray(centers, dtype=float))
    w = np.atleast_2d(np.asarray(widths, dtype=float))
    return rbf_param_derivatives(t, c, w, derivative)


def rbf_features(
    t: ArrayLike, centers: ArrayLike, widths: ArrayLike, gradients: bool = False
) -> tuple[FloatArray, ...]:
    """Ψ, Ψ̈ and (optionally) their μ- and σ²-derivatives in one pass.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in seconds.
    centers, widths : array_like, shape (k,) or (n, k)
        Centres μ (s) and widths σ² (s²).
    gradients : bool
        Also return the parameter derivatives.

    Returns
    -------
    tuple of ndarray, each of shape (N, k) (or (n, N, k))
        ``(Ψ, Ψ̈)`` or ``(Ψ, Ψ̈, ∂Ψ/∂μ, ∂Ψ/∂σ², ∂Ψ̈/∂μ, ∂Ψ̈/∂σ²)``; shares the
        exponentials between all of them (the fit's inner loop).
    """
    t, c, w = _prepare(t, centers, widths)
    d, inv, psi = _terms(t, c, w)
    u = d * inv
    u2 = u * u
    psi_dd = (u2 - inv) * psi
    if not gradients:
        return psi, psi_dd
    return (psi, psi_dd) + _param_terms(u, u2, inv, psi, 0) + _param_terms(u, u2, inv, psi, 2)
