"""The residual moving-block bootstrap that ranking stability and the θ spread resample with.

Residuals R = q − q̂ are resampled in circular blocks of L consecutive samples
(whole rows: all joints of one instant move together); L is the lag at which
the residuals' autocorrelation (pooled over the joints) first falls below 1/e,
at least ⌈N^{1/3}⌉ and at most N/4 (:func:`block_length`). See
:mod:`app.core.evaluate.stability` for why blocks and not (t, q) pairs.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.rank.topk import SubsetProblem

__all__ = ["block_length", "block_indices", "layout_rows", "resample_rows", "centre_blocks"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]


# --------------------------------------------------------------------------- block bootstrap


def block_length(R: ArrayLike) -> int:
    """Block length L for the moving-block bootstrap of residuals R (N, …) (module docstring)."""
    r = np.asarray(R, dtype=float)
    N = r.shape[0]
    r = r.reshape(N, -1)
    r = r - r.mean(axis=0)
    lo = max(1, math.ceil(N ** (1.0 / 3.0)))
    hi = max(lo, N // 4)
    var = float(np.sum(r * r))
    if var <= 0 or N < 4:
        return min(lo, max(N, 1))
    # pooled autocorrelation for lags 0 … hi via the FFT
    F = np.fft.rfft(r, n=2 * N, axis=0)
    acf = np.fft.irfft(np.sum(np.abs(F) ** 2, axis=1), n=2 * N)[: hi + 1] / var
    below = np.nonzero(acf < math.exp(-1.0))[0]
    L = int(below[0]) if below.size else hi
    return int(min(max(L, lo), hi))


def block_indices(rng: np.random.Generator, N: int, L: int, B: int) -> IntArray:
    """B circular moving-block resamples of the sample indices 0 … N−1; shape (B, N)."""
    nb = -(-N // L)
    starts = rng.integers(0, N, size=(B, nb))
    idx = (starts[:, :, None] + np.arange(L)[None, None, :]) % N
    return idx.reshape(B, nb * L)[:, :N]


def layout_rows(pr: SubsetProblem) -> int:
    """Number of stacked joint blocks in the problem's row layout (n for cLSDP, else 1)."""
    return pr.Y.shape[1] // pr.t.size


def resample_rows(Y: FloatArray, idx: FloatArray | IntArray, N: int) -> FloatArray:
    """Y (P, nb·N, c) with its time axis re-indexed by idx (B, N) → (B, P, nb·N, c)."""
    P, R, c = Y.shape
    nb = R // N
    Yr = Y.reshape(P, nb, N, c)
    out = Yr[:, :, idx, :]                                   # (P, nb, B, N, c)
    return np.moveaxis(out, 2, 0).reshape(idx.shape[0], P, nb * N, c)


def centre_blocks(Y: FloatArray, N: int) -> FloatArray:
    """Centre (…, P, nb·N, c) over time within each block."""
    sh = Y.shape
    Yr = Y.reshape(*sh[:-2], sh[-2] // N, N, sh[-1])
    return (Yr - Yr.mean(axis=-2, keepdims=True)).reshape(sh)
