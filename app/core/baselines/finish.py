"""What both baselines do at the end of a fit: provenance, Table-1 metrics, history, callback."""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from app.core.model.metrics import table1
from app.core.model.primitive import Primitive
from app.core.model.validation import array_provenance

FloatArray = NDArray[np.float64]


def provenance(t: FloatArray, demonstration: dict | None) -> list[dict]:
    """``Primitive.demonstrations`` of a one-demonstration fit: the array default updated by ``demonstration``."""
    rec = array_provenance(t.shape[0])
    if demonstration:
        rec.update(demonstration)
    return [rec]


def finish_fit(
    est: Any, prim: Primitive, t: FloatArray, q: FloatArray, start: float,
    lambda2: float | None, callback: Callable[[dict], Any] | None,
) -> None:
    """Fill ``prim.metrics`` (Table 1 on the training data), set ``est.primitive_`` and
    the one-entry ``est.history_``, then call ``callback`` with a copy of that entry.

    ``est`` is the baseline being fitted (a DMP or a RidgeRBF).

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
