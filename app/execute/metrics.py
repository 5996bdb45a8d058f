"""Figures of an execution: tracking error and peak effort against the limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TrackingMetrics", "tracking_metrics"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrackingMetrics:
    """Tracking error and effort of one execution.

    Attributes
    ----------
    rms, max : ndarray (n,)
        RMS and max |q − q_cmd| per joint, rad.
    rms_all, max_all : float
        Over all joints and samples, rad.
    peak_effort : ndarray (n,)
        max |τ| per joint, N·m.
    effort_ratio : float
        max over joints of peak |τ| / limit (≥ 1: the limit was reached; NaN
        when no limit or no effort is known).
    saturated : float
        Fraction of samples with some joint at its effort limit.
    """

    rms: FloatArray
    max: FloatArray
    rms_all: float
    max_all: float
    peak_effort: FloatArray
    effort_ratio: float
    saturated: float


def tracking_metrics(q_cmd: ArrayLike, q: ArrayLike, effort: ArrayLike | None = None,
                     effort_limits: ArrayLike | None = None) -> TrackingMetrics:
    """Tracking figures from commanded and measured positions (N, n), effort (N, n) N·m and its limits (n,).

    Samples with a NaN measurement (no state yet) are left out.
    """
    qc = np.asarray(q_cmd, dtype=np.float64)
    qm = np.asarray(q, dtype=np.float64)
    err = qm - qc
    ok = np.isfinite(err).all(axis=1)
    e = err[ok]
    n = qc.shape[1]
    if e.size == 0:
        rms = mx = np.full(n, np.nan)
    else:
        rms, mx = np.sqrt(np.mean(e * e, axis=0)), np.max(np.abs(e), axis=0)
    eff = np.full_like(qc, np.nan) if effort is None else np.asarray(effort, dtype=np.float64)
    lim = np.full(n, np.inf) if effort_limits is None else np.asarray(effort_limits, dtype=np.float64)
    known = np.isfinite(eff).all(axis=1)
    peak = np.max(np.abs(eff[known]), axis=0) if known.any() else np.full(n, np.nan)
    finite = np.isfinite(lim) & (lim > 0)
    ratio = float(np.max(peak[finite] / lim[finite])) if finite.any() and known.any() else float("nan")
    sat = float(np.mean((np.abs(eff[known][:, finite]) >= lim[finite] * (1 - 1e-9)).any(axis=1))) \
        if finite.any() and known.any() else float("nan")
    return TrackingMetrics(rms, mx, float(np.sqrt(np.mean(e * e))) if e.size else float("nan"),
                           float(np.max(np.abs(e))) if e.size else float("nan"), peak, ratio, sat)
