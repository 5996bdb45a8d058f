"""Keep the top k: a primitive re-expressed with a subset of its features.

The ranking of :mod:`app.core.rank.ranking` orders a primitive's features; this
module acts on an order. For a subset S of the features (centres μ and widths
σ² held fixed) θ is *re-fitted* on S alone by minimising the smooth part of
eq. (1),

    J_S(θ) = ‖Y − Ψ_S θ‖²_F + λ2 ‖Ψ̈_S θ‖²_F,

with an unpenalised intercept per joint (and per demonstration for cLSDP),
eliminated exactly by centring Ψ and Y over time. λ1 is dropped: the subset
itself is the sparsity, and λ1's shrinkage would only bias the kept
coefficients. λ2 is the primitive's own (``lambda2=`` overrides it; 0 gives
plain least squares).

The target Y is the demonstration(s) when they are at hand, otherwise the full
primitive's own trajectory on its time domain (``target = "primitive"``):
then "residual" means how far the k-feature primitive is from the full one.

Everything works on the k × k Gram matrices ``G0 = ΨᵀΨ``, ``G2 = Ψ̈ᵀΨ̈`` and
``b = ΨᵀY`` of a :class:`SubsetProblem` (built once): one re-fit is a k × k
solve, the whole *residual against k* curve along an order is one Cholesky
factorisation of the permuted Gram (the leading j × j block of a Cholesky
factor is the factor of the leading block, so every prefix's θ comes from one
triangular inverse and a cumulative sum), and exhaustive best subsets are
batched solves.

Orders
------
- ``"entry"``: the paper's, by entry λ1 along the regularisation path
  (``Primitive.ranking["order"]`` or recomputed).
- ``"contribution"``: backward elimination on the re-fitted residual —
  starting from all features, repeatedly drop the feature whose removal (with
  θ re-fitted on the rest) increases ‖Y − Ψ_Sθ‖²_F least; the order is the
  reverse of the removals (the last survivor first). Each step evaluates
  every candidate at once with the rank-one downdate of (G_S)⁻¹.

Shapes: a problem holds P independent design blocks with c output columns
each — P = 1, c = n for LSDP (features shared by the joints), P = n, c = 1
for a joint-coupled primitive whose joints have different features, and
P = 1, c = d for cLSDP (the n joint blocks stacked, one column per
demonstration).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.model.metrics import table1
from app.core.model.primitive import Primitive
from app.core.rank.ranking import regularisation_path

__all__ = [
    "ORDER_KINDS",
    "SubsetProblem",
    "SubsetFit",
    "KCurve",
    "subset_problem",
    "refit_subset",
    "residual_curve",
    "contribution_order",
    "best_subset",
    "feature_order",
    "keep_top_k",
    "order_report",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]

#: The orders "Keep top k" can follow (see the module docstring).
ORDER_KINDS = ("entry", "contribution")

_RIDGE = 1e-12  # relative jitter on the Gram diagonal (a duplicated feature stays solvable)


@dataclass
class SubsetProblem:
    """The data of all subset re-fits of one primitive (see the module docstring).

    Attributes
    ----------
    primitive : Primitive
        The full primitive (k features).
    t : ndarray, shape (N,)
        Sample times [s].
    Y : ndarray, shape (P, R, c)
        Centred targets [rad] of each design block (R rows).
    X, Xdd : ndarray, shape (P, R, k)
        Centred Ψ and (uncentred) Ψ̈ [1/s²] per block.
    G0, G2 : ndarray, shape (P, k, k)
        ``XᵀX`` and ``XddᵀXdd``.
    b : ndarray, shape (P, k, c)
        ``XᵀY``.
    yy : ndarray, shape (P, c)
        ``‖Y‖²`` per column.
    lambda2 : float
        The acceleration penalty of the re-fits [s⁴].
    means : ndarray, shape (n, d)
        Time means of the targets per joint (and demonstration) [rad].
    psi_mean : ndarray, shape (n, k)
        Time means of each joint's raw features (for the intercepts).
    target : {"demonstrations", "primitive"}
        What Y is.
    qs : list of ndarray (N, n)
        The targets themselves, one per demonstration (uncentred).
    """

    primitive: Primitive
    t: FloatArray
    Y: FloatArray
    X: FloatArray
    Xdd: FloatArray
    G0: FloatArray
    G2: FloatArray
    b: FloatArray
    yy: FloatArray
    lambda2: float
    means: FloatArray
    psi_mean: FloatArray
    target: str
    qs: list[FloatArray]

    @property
    def n_features(self) -> int:
        """k, the features of the full primitive."""
        return int(self.G0.shape[1])

    @property
    def G(self) -> FloatArray:
        """``G0 + λ2 G2`` (P, k, k), the Gram of J_S."""
        return self.G0 + self.lambda2 * self.G2

    def with_targets(self, Y: FloatArray) -> SubsetProblem:
        """The same features with other centred targets Y (P, R, c) (e.g. a resample)."""
        return replace(self, Y=Y, b=np.einsum("prk,prc->pkc", self.X, Y),
                       yy=np.einsum("prc,prc->pc", Y, Y))


@dataclass
class SubsetFit:
    """θ re-fitted on a subset of the features.

    Attributes
    ----------
    features : ndarray of int, shape (s,)
        Feature indices of the full primitive, in the order given.
    theta : ndarray, shape (s, m)
        Re-fitted coefficients (rows in ``features`` order).
    residual_norm : float
        ‖q − q̂‖_F [rad] (cLSDP: mean over demonstrations).
    acceleration_norm : float
        ‖Ψ̈θ‖_F [rad/s²] at the sample times (cLSDP: mean over demonstrations).
    """

    features: IntArray
    theta: FloatArray
    residual_norm: float
    acceleration_norm: float


@dataclass
class KCurve:
    """Residual and acceleration norms of the top-k re-fits for k = 0 … K along an order.

    Attributes
    ----------
    order : list of int
        The order followed (feature indices, most important first).
    order_kind : str
        ``"entry"``, ``"contribution"`` or ``"given"``.
    k : ndarray of int, shape (K + 1,)
        0, 1, …, K (k = 0 is the intercept alone).
    residual : ndarray, shape (K + 1,)
        ‖q − q̂‖_F of the top-k re-fit [rad] (cLSDP: mean over demonstrations).
    acceleration : ndarray, shape (K + 1,)
        ‖Ψ̈θ‖_F of the top-k re-fit [rad/s²].
    share : ndarray, shape (K,)
        Share of the fit explained by the feature at each rank: the drop of
        ‖Y − Ψθ‖²_F when it is added, over the total drop from k = 0 to K
        (sums to 1; a tiny negative value is possible with λ2 > 0).
    """

    order: list[int]
    order_kind: str
    k: IntArray
    residual: FloatArray
    acceleration: FloatArray
    share: FloatArray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"order": [int(i) for i in self.order], "order_kind": self.order_kind,
                "k": [int(v) for v in self.k], "residual": [float(v) for v in self.residual],
                "acceleration": [float(v) for v in self.acceleration],
                "share": [float(v) for v in self.share]}


# --------------------------------------------------------------------------- building the problem


def _default_grid(p: Primitive) -> FloatArray:
    counts = [d.get("n_samples") for d in p.demonstrations if isinstance(d.get("n_samples"), int)]
    N = int(max(counts)) if counts else 500
    return np.linspace(p.t_start, p.t_end, max(N, 2))


def subset_problem(
    primitive: Primitive,
    t: ArrayLike | None = None,
    qs: ArrayLike | Sequence[ArrayLike] | None = None,
    *,
    lambda2: float | None = None,
) -> SubsetProblem:
    """Build the Gram matrices of every subset re-fit of ``primitive``.

    Parameters
    ----------
    primitive : Primitive
        An RBF primitive (``lsdp``, ``clsdp``, ``ridge``) with k ≥ 1 features.
    t : array_like, shape (N,), optional
        Sample times [s] of the demonstration(s). Default: the primitive's
        domain at the demonstrations' sample count (500 if unknown).
    qs : array_like (N, n), or a list of d such arrays for cLSDP, optional
        The demonstration(s) [rad]. Default: the full primitive's own
        trajectory at ``t`` (``target = "primitive"``).
    lambda2 : float, optional
        Acceleration penalty of the re-fits (default the primitive's).

    Returns
    -------
    SubsetProblem

    Raises
    ------
    ValueError
        A DMP or a primitive without features, or data of the wrong shape.
    """
    p = primitive
    if p.method == "dmp" or p.n_features == 0:
        raise ValueError(f"a {p.method} primitive with {p.n_features} RBF features has nothing to rank")
    tt = _default_grid(p) if t is None else np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 2 or not np.all(np.isfinite(tt)):
        raise ValueError(f"t: expected a finite 1-D array of at least 2 times, got shape {tt.shape}")
    n, k, d = p.n_joints, p.n_features, p.n_demos
    if qs is None:
        target = "primitive"
        Q = [p.evaluate(tt, demo=j) for j in range(d)]
    else:
        target = "demonstrations"
        Q = [np.asarray(qs, dtype=float)] if p.coupling == "joint" and not isinstance(qs, (list, tuple)) \
            else [np.asarray(q, dtype=float) for q in qs]  # type: ignore[union-attr]
        if len(Q) != d:
            raise ValueError(f"expected {d} demonstration(s) for this {p.method} primitive, got {len(Q)}")
        for j, q in enumerate(Q):
            if q.shape != (tt.size, n):
                raise ValueError(f"demonstration {j}: expected shape ({tt.size}, {n}), got {q.shape}")
            if not np.all(np.isfinite(q)):
                raise ValueError(f"demonstration {j}: contains a non-finite value")
    lam2 = float(p.lambda2 if lambda2 is None else lambda2)
    if not (math.isfinite(lam2) and lam2 >= 0):
        raise ValueError(f"lambda2: expected a finite number >= 0, got {lambda2!r}")
    raw = p.design(tt)                                   # (n, N, k), times each joint's sign
    pdd = p.design(tt, 2)
    psi_mean = raw.mean(axis=1)                          # (n, k)
    Xc = raw - psi_mean[:, None, :]
    Qa = np.stack(Q, axis=2)                             # (N, n, d)
    means = Qa.mean(axis=0)                              # (n, d)
    Yc = Qa - means[None]                                # (N, n, d)
    N = tt.size
    if p.coupling == "demo":
        X = Xc.reshape(1, n * N, k)
        Xdd = pdd.reshape(1, n * N, k)
        Y = np.transpose(Yc, (1, 0, 2)).reshape(1, n * N, d)
    elif np.allclose(p.centers, p.centers[:1]) and np.allclose(p.widths, p.widths[:1]):
        X, Xdd, Y = Xc[:1], pdd[:1], Yc[:, :, 0][None]
    else:
        X, Xdd, Y = Xc, pdd, np.transpose(Yc[:, :, :1], (1, 0, 2))  # (n, N, 1)
    G0 = np.einsum("prk,prl->pkl", X, X)
    G2 = np.einsum("prk,prl->pkl", Xdd, Xdd)
    return SubsetProblem(
        primitive=p, t=tt, Y=Y, X=X, Xdd=Xdd, G0=G0, G2=G2,
        b=np.einsum("prk,prc->pkc", X, Y), yy=np.einsum("prc,prc->pc", Y, Y),
        lambda2=lam2, means=means, psi_mean=psi_mean, target=target, qs=Q,
    )


# --------------------------------------------------------------------------- re-fits


def _jitter(G: FloatArray) -> FloatArray:
    """``G + ε·mean(diag)·I`` over the last two axes."""
    diag = np.einsum("...ii->...i", G)
    eps = _RIDGE * np.maximum(diag.mean(axis=-1), 1e-300)
    return G + eps[..., None, None] * np.eye(G.shape[-1])


def _norms(pr: SubsetProblem, rr: FloatArray, aa: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Residual / acceleration norms from squared norms per (…, P, c)."""
    rr = np.maximum(rr, 0.0)
    aa = np.maximum(aa, 0.0)
    if pr.primitive.coupling == "demo":  # mean over demonstrations of each one's norm
        return np.sqrt(rr).sum(axis=-2).mean(axis=-1), np.sqrt(aa).sum(axis=-2).mean(axis=-1)
    return np.sqrt(rr.sum(axis=(-2, -1))), np.sqrt(aa.sum(axis=(-2, -1)))


def _quad(G: FloatArray, th: FloatArray) -> FloatArray:
    """``θ_cᵀ G θ_c`` per column: G (…, s, s), θ (…, s, c) → (…, c)."""
    return np.einsum("...ac,...ab,...bc->...c", th, G, th)


def _theta_matrix(pr: SubsetProblem, th: FloatArray) -> FloatArray:
    """Block coefficients (P, s, c) → the primitive's θ layout (s, m)."""
    if th.shape[0] == 1:
        return th[0]
    return th[:, :, 0].T  # per-joint blocks: column i is joint i


def _check_features(pr: SubsetProblem, features: ArrayLike) -> IntArray:
    idx = np.asarray(features, dtype=int).ravel()
    k = pr.n_features
    if idx.size and (idx.min() < 0 or idx.max() >= k):
        raise ValueError(f"features: indices must be in [0, {k}), got {idx.tolist()}")
    if np.unique(idx).size != idx.size:
        raise ValueError(f"features: repeated index in {idx.tolist()}")
    return idx


def refit_subset(pr: SubsetProblem, features: ArrayLike) -> SubsetFit:
    """θ re-fitted on the features ``features`` (indices into the full primitive).

    Returns
    -------
    SubsetFit
        Its θ (s, m) and the residual and acceleration norms on the targets.
    """
    idx = _check_features(pr, features)
    if idx.size == 0:
        zero = np.zeros((pr.Y.shape[0], pr.Y.shape[2]))
        res, acc = _norms(pr, pr.yy, zero)
        return SubsetFit(idx, np.zeros((0, pr.primitive.theta.shape[1])), float(res), float(acc))
    ix = np.ix_(np.arange(pr.G0.shape[0]), idx, idx)
    G0, G2 = pr.G0[ix], pr.G2[ix]
    b = pr.b[:, idx]
    th = np.linalg.solve(_jitter(G0 + pr.lambda2 * G2), b)           # (P, s, c)
    rr = pr.yy - 2.0 * np.einsum("pac,pac->pc", th, b) + _quad(G0, th)
    res, acc = _norms(pr, rr, _quad(G2, th))
    return SubsetFit(idx, _theta_matrix(pr, th), float(res), float(acc))


def residual_curve(pr: SubsetProblem, order: Sequence[int], order_kind: str = "given") -> KCurve:
    """Top-k re-fits along ``order`` for every k = 0 … K at once.

    One Cholesky factor L of the Gram permuted to ``order``: the prefix of
    length j has θ⁽ʲ⁾ = (L⁻ᵀ)[:j, :j] (L⁻¹ b)[:j], so all prefixes are one
    triangular inverse and a cumulative sum (O(P K³ c)).
    """
    idx = _check_features(pr, order)
    K = idx.size
    ix = np.ix_(np.arange(pr.G0.shape[0]), idx, idx)
    G0, G2 = pr.G0[ix], pr.G2[ix]
    b = pr.b[:, idx]                                           # (P, K, c)
    L = np.linalg.cholesky(_jitter(G0 + pr.lambda2 * G2))      # (P, K, K)
    Linv = np.linalg.inv(L)                                    # lower triangular
    z = Linv @ b                                               # (P, K, c)
    M = np.swapaxes(Linv, -1, -2)                              # L⁻ᵀ, upper triangular
    # Th[p, j, a, c] = θ of the prefix of length j+1 (zero for a > j)
    Th = np.cumsum(M[:, :, :, None] * z[:, None, :, :], axis=2)   # (P, a, i, c): cum over i
    Th = np.transpose(Th, (0, 2, 1, 3))                        # (P, j, a, c)
    rr = (pr.yy[:, None, :] - 2.0 * np.einsum("pjac,pac->pjc", Th, b)
          + np.einsum("pjac,pab,pjbc->pjc", Th, G0, Th))        # (P, K, c)
    aa = np.einsum("pjac,pab,pjbc->pjc", Th, G2, Th)
    rr = np.concatenate([pr.yy[:, None, :], rr], axis=1)       # k = 0 first
    aa = np.concatenate([np.zeros_like(pr.yy)[:, None, :], aa], axis=1)
    res, acc = _norms(pr, np.moveaxis(rr, 1, 0), np.moveaxis(aa, 1, 0))
    tot = np.maximum(rr, 0.0).sum(axis=(0, 2))                 # (K + 1,)
    drop = tot[0] - tot[-1]
    share = -np.diff(tot) / drop if drop > 0 else np.zeros(K)
    return KCurve([int(i) for i in idx], order_kind, np.arange(K + 1), res, acc, share)


def contribution_order(pr: SubsetProblem) -> list[int]:
    """Backward elimination on the re-fitted residual (module docstring); most important first.

    Every step scores all remaining candidates at once: with H = G_S⁻¹ and
    θ = H b_S, dropping feature r gives θ' = θ − H[:, r] θ_r / H_rr
    (the exact re-fit of J on S \\ {r}) and its residual from the Grams.
    """
    k = pr.n_features
    active = np.arange(k)
    H = np.linalg.inv(_jitter(pr.G))                            # (P, k, k)
    th = H @ pr.b                                              # (P, k, c)
    G0, b = pr.G0, pr.b
    removed: list[int] = []
    while active.size > 1:
        Hd = np.einsum("pii->pi", H)                           # (P, s)
        # cand[p, r, a, c] = θ after dropping r
        cand = th[:, None, :, :] - H.transpose(0, 2, 1)[:, :, :, None] * (th / Hd[:, :, None])[:, :, None, :]
        rr = (pr.yy[:, None, :] - 2.0 * np.einsum("prac,pac->prc", cand, b)
              + np.einsum("prac,pab,prbc->prc", cand, G0, cand))  # (P, s, c)
        r = int(np.argmin(rr.sum(axis=(0, 2))))
        keep = np.arange(active.size) != r
        th = cand[:, r][:, keep]
        hr = H[:, keep, r]
        H = H[:, keep][:, :, keep] - hr[:, :, None] * hr[:, None, :] / Hd[:, r][:, None, None]
        G0, b = G0[:, keep][:, :, keep], b[:, keep]
        removed.append(int(active[r]))
        active = active[keep]
    return [int(active[0])] + removed[::-1]


def best_subset(pr: SubsetProblem, size: int, *, max_subsets: int = 200_000,
                chunk: int = 20_000) -> SubsetFit | None:
    """The subset of ``size`` features with the least re-fitted residual, by trying every one.

    Returns None when there are more than ``max_subsets`` subsets.
    """
    k = pr.n_features
    if not 1 <= size <= k:
        raise ValueError(f"size: expected 1 … {k}, got {size}")
    if math.comb(k, size) > max_subsets:
        return None
    combos = np.array(list(itertools.combinations(range(k), size)), dtype=int)
    best_r, best_i = np.inf, 0
    for start in range(0, combos.shape[0], chunk):
        cb = combos[start:start + chunk]                       # (S, s)
        gi, gj = cb[:, :, None], cb[:, None, :]
        G0 = pr.G0[:, gi, gj]                                  # (P, S, s, s)
        G2 = pr.G2[:, gi, gj]
        b = pr.b[:, cb]                                        # (P, S, s, c)
        th = np.linalg.solve(_jitter(G0 + pr.lambda2 * G2), b)
        rr = (pr.yy[:, None] - 2.0 * np.einsum("pSac,pSac->pSc", th, b) + _quad(G0, th))
        tot = np.maximum(rr, 0).sum(axis=(0, 2))
        i = int(np.argmin(tot))
        if tot[i] < best_r:
            best_r, best_i = float(tot[i]), start + i
    return refit_subset(pr, combos[best_i])


# --------------------------------------------------------------------------- orders and the kept primitive


def feature_order(pr: SubsetProblem, kind: str = "entry") -> list[int]:
    """The order ``kind`` ("entry" or "contribution") of the problem's features.

    "entry" is the primitive's stored ranking order, or the regularisation
    path recomputed on these targets when it has none (or a partial one).
    """
    if kind not in ORDER_KINDS:
        raise ValueError(f"order: expected one of {ORDER_KINDS}, got {kind!r}")
    if kind == "contribution":
        return contribution_order(pr)
    k = pr.n_features
    r = pr.primitive.ranking or {}
    stored = r.get("entry_order", r.get("order") if r.get("order_kind", "entry") == "entry" else None)
    if stored is not None and sorted(int(i) for i in stored) == list(range(k)):
        return [int(i) for i in stored]
    return entry_ranking(pr).order


def entry_ranking(pr: SubsetProblem, lambda1: float | None = None) -> Any:
    """The regularisation-path :class:`~app.core.rank.ranking.Ranking` on the problem's targets."""
    if pr.X.shape[0] != 1:
        raise ValueError("the regularisation path needs features shared by the joints "
                         "(this primitive's joints have different features)")
    lam1 = float(pr.primitive.lambda1 if lambda1 is None else lambda1)
    return regularisation_path(pr.X[0], pr.Xdd[0], pr.Y[0], lambda1=lam1, lambda2=pr.lambda2)


def keep_top_k(
    pr: SubsetProblem,
    k: int,
    order: Sequence[int] | str = "entry",
    *,
    metrics: bool = True,
    path: bool = True,
    order_kind: str | None = None,
) -> Primitive:
    """The primitive re-expressed with only its ``k`` best-ranked features.

    Parameters
    ----------
    pr : SubsetProblem
        From :func:`subset_problem`.
    k : int
        Features to keep, 1 … K.
    order : "entry", "contribution" or a sequence of feature indices
        Which order "best-ranked" follows.
    metrics : bool
        Compute the Table-1 metrics on the targets (a few ms); False keeps
        only ``n_parameters``, ``n_features``, ``residual_norm`` and
        ``acceleration_norm`` from the Grams (for interactive use).
    order_kind : str, optional
        What a given sequence ``order`` is ("entry", "contribution"), for the
        provenance (default "given"); lets a caller that keeps both orders
        (the dashboard) skip recomputing them.
    path : bool
        Recompute the regularisation path over the kept features for the new
        primitive's ``ranking`` (about 10 ms); False stores the kept rank
        order with the original entry λ1's instead.

    Returns
    -------
    Primitive
        Features in rank order; θ re-fitted; its ``ranking`` is the
        regularisation path over the kept features (when the joints share
        features), with provenance ``ranking.kept`` = ``{"from_n_features",
        "features" (indices into the full primitive), "order_kind",
        "target"}``.
    """
    p = pr.primitive
    K = pr.n_features
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= int(k) <= K:
        raise ValueError(f"k: expected a whole number in 1 … {K}, got {k!r}")
    if isinstance(order, str):
        kind, full = order, feature_order(pr, order)
    else:
        kind, full = order_kind or "given", [int(i) for i in order]
    fit = refit_subset(pr, full[: int(k)])
    S = fit.features
    theta = fit.theta                                        # (s, m)
    if p.coupling == "demo":
        intercepts = pr.means - pr.psi_mean[:, S] @ theta
    else:
        intercepts = pr.means[:, :1] - (pr.psi_mean[:, S] * theta.T).sum(axis=1, keepdims=True)
    kept = {"from_n_features": K, "features": [int(i) for i in S], "order_kind": kind,
            "target": pr.target, "lambda2": pr.lambda2}
    ranking: dict[str, Any] | None
    if path and pr.X.shape[0] == 1:
        sub = replace(pr, X=pr.X[:, :, S], Xdd=pr.Xdd[:, :, S])
        ranking = {**entry_ranking(sub).to_dict(), "kept": kept}
    else:
        old = p.ranking or {}
        pos = {int(f): i for i, f in enumerate(old.get("order", []))}
        lam = old.get("entry_lambda1", [])
        entry = [float(lam[pos[int(f)]]) if int(f) in pos and pos[int(f)] < len(lam) else 0.0 for f in S]
        ranking = {"order": list(range(S.size)), "entry_lambda1": entry,
                   "source": str(old.get("source", "none")), "order_kind": "given", "kept": kept}
    n_par = S.size * (p.n_joints if p.coupling == "joint" else 1)
    notes = list(p.notes) + [
        f"top {S.size} of {K} features kept ({kind} order; θ re-fitted to the {pr.target})"]
    out = replace(p, centers=p.centers[:, S], widths=p.widths[:, S], theta=theta,
                  intercepts=intercepts, ranking=ranking, notes=notes,
                  metrics={"n_parameters": n_par, "n_features": int(S.size),
                           "residual_norm": fit.residual_norm,
                           "acceleration_norm": fit.acceleration_norm})
    if metrics:
        per = [table1(out, pr.t, q, demo=j) for j, q in enumerate(pr.qs)]
        keys = ("residual_norm", "velocity_norm", "acceleration_norm")
        out.metrics.update({key: float(np.mean([m[key] for m in per])) for key in keys})
        out.metrics["n_parameters"] = per[0]["n_parameters"]
        if p.coupling == "demo":
            out.metrics.update({f"{key}_per_demo": [m[key] for m in per] for key in keys})
    return out


def order_report(pr: SubsetProblem, size: int = 3, *, entry: Sequence[int] | None = None,
                 max_subsets: int = 200_000) -> dict[str, Any]:
    """Top-``size`` against last-``size`` and the exhaustive best for both orders.

    Returns
    -------
    dict
        ``size``, ``target``, ``entry`` / ``contribution``: {"top", "last"}
        each ``{"features", "residual_norm", "acceleration_norm"}``, and
        ``best`` (or None when there are too many subsets).
    """
    K = pr.n_features
    s = min(int(size), K)
    orders = {"entry": list(entry) if entry is not None else feature_order(pr, "entry"),
              "contribution": contribution_order(pr)}

    def row(f: SubsetFit | None) -> dict[str, Any] | None:
        if f is None:
            return None
        return {"features": [int(i) for i in f.features], "residual_norm": f.residual_norm,
                "acceleration_norm": f.acceleration_norm}

    out: dict[str, Any] = {"size": s, "n_features": K, "target": pr.target}
    for name, o in orders.items():
        out[name] = {"order": o, "top": row(refit_subset(pr, o[:s])), "last": row(refit_subset(pr, o[-s:]))}
    out["best"] = row(best_subset(pr, s, max_subsets=max_subsets))
    return out
