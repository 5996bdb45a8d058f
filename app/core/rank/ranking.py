"""Ranking the learned features by the regularisation path of eq. (1).

For the final features (Ψ, Ψ̈ fixed) the Elastic Net of eq. (1) is solved for
a decreasing sequence of λ1 at the fitted λ2 (Lasso transform, see
:mod:`app.core.fit.enet`). A feature's *entry λ1* is the largest λ1 at which its
row of θ becomes non-zero; the rank order sorts the features by entry λ1
(first to enter = most important).

Which path
----------
- One output column (an LSDP of one joint, a cLSDP of one demonstration):
  the exact piecewise-linear LARS-Lasso path, ``sklearn.linear_model.lars_path
  (method="lasso")``; ``source = "lars_path"``.
- Several output columns (the usual case: 7 joints for LSDP, d demos for
  cLSDP): the *multi-task* (group) Lasso path over a log grid of λ1 from λ1_max
  (where the first feature enters) down to half the fitted λ1, followed
  exactly on the k × k Gram by :func:`app.core.rank.path.group_lasso_path`
  (reduced Newton on the active rows' norms, warm-started along the path);
  each feature's entry λ1 is the root of its optimality measure ‖g_j(λ)‖ − λ
  between the points it was solved at, not a grid point; ``source =
  "multitask_lasso_path"``.

**The dashboard shows the multi-task path** (the ``Ranking`` stored in
``Primitive.ranking``), because it is the path of eq. (1) itself: its group
penalty makes a feature enter for all joints (or demonstrations) at once,
exactly as the fit prunes it. Per-column LARS paths (METHOD-NOTES #10) rank
per joint and their orders differ (8 of the top 10 shared); neither equals
the order of ‖θ_k‖.

Both work on the k × k problem with the same XᵀX and XᵀY as the 2N × k
augmented one (see :func:`app.core.fit.enet.elastic_net`, ``compress=True``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from sklearn.linear_model import lars_path

from app.core.fit.enet import as_problem, compress_gram, gram
from app.core.rank.path import group_lasso_path
from app.core.fit.threads import one_blas_thread
from app.core.model.ranking_file import (  # noqa: F401 (re-exported: the model file's ranking keys)
    ORDER_KINDS,
    STABILITY_SCHEMES,
    ProvenanceError,
    validate_provenance,
)

__all__ = ["Ranking", "regularisation_path", "validate_provenance", "ORDER_KINDS", "STABILITY_SCHEMES"]

FloatArray = NDArray[np.float64]


@dataclass
class Ranking:
    """Entry order of the features along the regularisation path.

    Attributes
    ----------
    order : list of int
        Feature indices, first to enter first.
    entry_lambda1 : list of float
        Entry λ1 (eq. (1) scale) of each feature, in the order of ``order``.
    source : str
        ``"multitask_lasso_path"`` or ``"lars_path"``.
    lambda1_grid : ndarray, shape (L,)
        λ1 at the path's points (decreasing).
    x_norm : ndarray, shape (L,)
        ‖θ(λ1)‖_21 / max ‖θ‖_21 — the usual x axis of a path plot, in [0, 1].
    curves : ndarray, shape (k, L)
        ‖θ_j(λ1)‖_2 per feature j (a coefficient-norm curve per feature).
    entry_x_norm : ndarray, shape (k,)
        x_norm at each feature's entry (per feature index, not per rank).
    fitted_lambda1 : float
        The λ1 the model was fitted with.
    """

    order: list[int]
    entry_lambda1: list[float]
    source: str
    lambda1_grid: FloatArray
    x_norm: FloatArray
    curves: FloatArray
    entry_x_norm: FloatArray
    fitted_lambda1: float
    extra: dict = field(default_factory=dict)

    @property
    def rank(self) -> NDArray[np.int_]:
        """rank[j] = position of feature j in ``order`` (0 = first)."""
        r = np.empty(len(self.order), dtype=int)
        r[np.asarray(self.order, dtype=int)] = np.arange(len(self.order))
        return r

    def to_dict(self) -> dict:
        """JSON-ready dict for ``Primitive.ranking`` (plot data included)."""
        return {
            "order": [int(i) for i in self.order],
            "entry_lambda1": [float(v) for v in self.entry_lambda1],
            "source": self.source,
            "order_kind": "entry",
            "fitted_lambda1": float(self.fitted_lambda1),
            "lambda1_grid": [float(v) for v in self.lambda1_grid],
            "x_norm": [float(v) for v in self.x_norm],
            "curves": [[float(v) for v in row] for row in self.curves],
            "entry_x_norm": [float(v) for v in self.entry_x_norm],
        }


def regularisation_path(
    Psi: FloatArray,
    Psi_dd: FloatArray,
    Y: FloatArray,
    *,
    lambda1: float,
    lambda2: float,
    n_grid: int = 60,
    low: float = 0.5,
) -> Ranking:
    """Regularisation path of eq. (1) over fixed features and the entry order.

    Parameters
    ----------
    Psi : ndarray, shape (N, k)
        Final features Ψ (for cLSDP the stacked Nn × p matrix).
    Psi_dd : ndarray, shape (N, k)
        Their second time derivatives Ψ̈ [1/s²].
    Y : ndarray, shape (N, m) or (N,)
        Centred targets.
    lambda1, lambda2 : float
        The fitted penalties (eq. (1) scale); λ2 is held fixed along the path.
    n_grid : int
        Points of the log λ1 grid (multi-output case).
    low : float
        The grid ends at ``low * lambda1``.

    Returns
    -------
    Ranking
    """
    Psi, Psi_dd, Y = as_problem(Psi, Psi_dd, Y)
    k = Psi.shape[1]
    m = Y.shape[1]
    with one_blas_thread():
        G, b, _ = gram(Psi, Psi_dd, Y, lambda2)
        if m == 1:
            Xc, Yc = compress_gram(G, b)
            n_rows = Xc.shape[0]
            alphas, _, coefs = lars_path(Xc, Yc[:, 0], method="lasso")
            lam = 2.0 * n_rows * alphas
            coefs = coefs[:, :, None]                       # (k, L, 1)
            source = "lars_path"
            norms = np.abs(coefs[:, :, 0])                  # (k, L)
            # LARS knots are exact: a feature enters at the knot before its
            # first non-zero point (0 for a feature that never enters)
            nonzero = norms > 0
            first = np.argmax(nonzero, axis=1)
            entry = np.where(nonzero.any(axis=1), lam[np.maximum(first - 1, 0)], 0.0)
        else:
            source = "multitask_lasso_path"
            lam_max = float(np.max(np.linalg.norm(2.0 * b, axis=1))) if k else 0.0
            if lam_max > 0.0:
                lo = max(min(low * lambda1, lam_max * 0.999), lam_max * 1e-6)
                lam = np.geomspace(lam_max, lo, n_grid)
                norms, entry, _ = group_lasso_path(G, b, lam)
            else:                                           # Y ⟂ every feature: nothing enters
                lam = np.zeros(1)
                norms, entry = np.zeros((k, 1)), np.zeros(k)
    order = sorted(range(k), key=lambda j: (-entry[j], -float(norms[j, -1])))
    tot = norms.sum(axis=0)
    x_norm = tot / max(float(tot.max()), 1e-300)
    # x_norm at entry: interpolate along the (increasing) path
    if lam.size > 1:
        floor = max(float(lam[lam > 0].min()) if np.any(lam > 0) else 1.0, 1e-300) * 1e-3
        entry_x = np.interp(-np.log(np.maximum(entry, floor)), -np.log(np.maximum(lam, floor)), x_norm)
    else:
        entry_x = np.zeros(k)
    return Ranking(
        order=[int(j) for j in order],
        entry_lambda1=[float(entry[j]) for j in order],
        source=source,
        lambda1_grid=lam,
        x_norm=x_norm,
        curves=norms,
        entry_x_norm=entry_x,
        fitted_lambda1=float(lambda1),
    )
