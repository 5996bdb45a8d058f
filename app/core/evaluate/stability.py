"""Is the order real? Ranking stability under resampling, and what one θ does.

Resampling schemes
------------------
- **One demonstration** (LSDP and the other joint-coupled methods; also a
  cLSDP of one demonstration): a *residual moving-block bootstrap*. The
  primitive's fit q̂(t) is kept and its residuals R = q − q̂ are resampled in
  circular blocks of L consecutive samples (whole rows: all joints of one
  instant move together), q* = q̂ + R*. Resampling (t, q) pairs themselves
  would scramble the movement; blocks keep the residuals' time correlation.
  L is the lag at which the residuals' autocorrelation (pooled over the
  joints) first falls below 1/e, at least ⌈N^{1/3}⌉ and at most N/4
  (:func:`block_length`).
- **cLSDP over d ≥ 2 demonstrations**: the demonstrations are resampled with
  replacement (d of d); θ's columns follow their demonstrations.

For each resample the ranking is recomputed:

- ``mode="refit"`` (default): the estimator is re-fitted, warm-started from
  the primitive (features may move or be pruned), and its regularisation-path
  order is mapped back to the original features by matching centres and
  widths (:func:`match_features`; a feature without a match counts as not
  ranked);
- ``mode="fixed"``: the features are held fixed and only the path (or the
  contribution order) is recomputed on the resampled data — cheaper, and it
  answers "would these data rank these features the same way".

Figures: how often each feature lands in the top k, the share of resamples
whose top-s *set* equals the reference's for every s, the share whose top-k
*order* is the same, and a plain-language :func:`verdict`.

The block bootstrap is in :mod:`app.core.evaluate.resample`, the θ spread and
the perturbation family (:func:`~app.core.evaluate.perturb.theta_std`,
:func:`~app.core.evaluate.perturb.perturb_family`) in :mod:`app.core.evaluate.perturb`.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from app.core.evaluate.resample import centre_blocks, layout_rows, resample_rows, block_indices, block_length
from app.core.model.primitive import Primitive
from app.core.rank.topk import SubsetProblem, contribution_order, entry_ranking, feature_order, subset_problem

__all__ = [
    "Stability",
    "match_features",
    "ranking_stability",
    "verdict",
    "STABLE",
    "UNDETERMINED",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]

#: Share of resamples with the same top-k set above which the top k are "stable".
STABLE = 0.9
#: ... and below which the order is "not determined by these demonstrations".
UNDETERMINED = 0.5

Progress = Callable[[int, int], "bool | None"]



# --------------------------------------------------------------------------- matching features


def match_features(ref: Primitive, other: Primitive, *, max_cost: float = 1.0) -> IntArray:
    """For each feature of ``other``, the index of the matching feature of ``ref`` (−1: none).

    Cost of a pair: the mean over joints of |Δμ| / σ_ref plus |½ log(σ²/σ²_ref)|;
    an optimal assignment (Hungarian) with pairs above ``max_cost`` rejected.
    """
    C0, S0 = ref.centers, ref.widths
    C1, S1 = other.centers, other.widths
    out = np.full(C1.shape[1], -1, dtype=int)
    if C0.shape[1] == 0 or C1.shape[1] == 0:
        return out
    sd0 = np.sqrt(S0)
    cost = (np.abs(C1[:, None, :] - C0[:, :, None]) / sd0[:, :, None]).mean(axis=0) \
        + (0.5 * np.abs(np.log(S1[:, None, :] / S0[:, :, None]))).mean(axis=0)     # (k0, k1)
    rows, cols = linear_sum_assignment(cost)
    ok = cost[rows, cols] <= max_cost
    out[cols[ok]] = rows[ok]
    return out


# --------------------------------------------------------------------------- stability


@dataclass
class Stability:
    """How stable the ranking is under resampling (see the module docstring).

    Attributes
    ----------
    scheme : {"residual-blocks", "demonstrations"}
    mode : {"refit", "fixed"}
    order_kind : {"entry", "contribution"}
    reference : list of int
        The primitive's order (feature indices, most important first).
    ranks : ndarray of int, shape (B, k)
        ``ranks[b, j]`` = position of feature j in resample b's order
        (k … when it has no match / was pruned).
    top_k : int
    top_k_frequency : ndarray, shape (k,)
        Share of resamples in which feature j is among the top k (per feature index).
    set_agreement : ndarray, shape (k,)
        Entry s−1: share of resamples whose top-s set equals the reference's.
    order_agreement : float
        Share of resamples whose top-k order equals the reference's.
    stable_k : int
        Largest s < k whose set agreement is ≥ :data:`STABLE` (0: none).
    n_requested : int
    block_length : int or None
    seed : int or None
    cancelled : bool
    seconds : float
        Wall time [s].
    notes : list of str
        Remarks shown with the verdict (e.g. too few demonstrations).
    cpu_seconds : float
        CPU time of this process [s] (a figure that does not depend on the machine's load).
    """

    scheme: str
    mode: str
    order_kind: str
    reference: list[int]
    ranks: IntArray
    top_k: int
    top_k_frequency: FloatArray
    set_agreement: FloatArray
    order_agreement: float
    stable_k: int
    n_requested: int
    block_length: int | None
    seed: int | None
    cancelled: bool = False
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)
    cpu_seconds: float = 0.0

    @property
    def n_resamples(self) -> int:
        """Resamples actually done."""
        return int(self.ranks.shape[0])

    @property
    def verdict(self) -> str:
        """Plain-language verdict (:func:`verdict`)."""
        return verdict(self)

    def to_dict(self) -> dict[str, Any]:
        """The ``ranking.stability`` entry of the model file (validated on load)."""
        return {
            "scheme": self.scheme, "mode": self.mode, "order_kind": self.order_kind,
            "n_resamples": self.n_resamples, "top_k": int(self.top_k),
            "block_length": None if self.block_length is None else int(self.block_length),
            "seed": None if self.seed is None else int(self.seed),
            "reference": [int(i) for i in self.reference],
            "top_k_frequency": [float(v) for v in self.top_k_frequency],
            "set_agreement": [float(v) for v in self.set_agreement],
            "order_agreement": float(self.order_agreement), "stable_k": int(self.stable_k),
            "verdict": self.verdict, "cancelled": bool(self.cancelled),
            "seconds": float(self.seconds), "cpu_seconds": float(self.cpu_seconds),
        }


def _pct(x: float) -> str:
    return f"{100.0 * x:.0f} %"


def verdict(st: Stability) -> str:
    """One sentence: is the top k stable, partly stable, or not determined (thresholds 0.9 / 0.5).

    When the top-k set is not stable but a neighbouring top-s set is (s = k ± 1
    or k + 2: features trading places across the boundary), the verdict says so
    instead of asking for more demonstrations.
    """
    k, B = st.top_k, st.n_resamples
    if B == 0:
        return "no resamples done"
    extra = "".join(f" ({note})" for note in st.notes)
    a = float(st.set_agreement[k - 1]) if k >= 1 else 0.0
    if a >= STABLE:
        tail = f"; their order in {_pct(st.order_agreement)}" if st.order_agreement < STABLE else ", order too"
        more = f"; so is the top-{st.stable_k} set" if st.stable_k > k else ""
        return f"top {k} stable in {_pct(a)} of {B} resamples{tail}{more}{extra}"
    freq = st.top_k_frequency
    movers = [int(j) for j in np.argsort(-np.abs(freq - 0.5)) if 0.1 < freq[j] < 0.9][:3]
    movers_txt = ", ".join(f"#{j}" for j in sorted(movers))
    K = len(st.set_agreement)
    near = [s for s in (k + 1, k - 1, k + 2) if 1 <= s < K and st.set_agreement[s - 1] >= STABLE]
    but = f", but the top-{near[0]} set is stable in {_pct(float(st.set_agreement[near[0] - 1]))}" if near else ""
    if a >= UNDETERMINED:
        return (f"top {k} partly stable: the same {k} features in {_pct(a)} of {B} resamples"
                + (f"; {movers_txt} move in and out" if movers else "") + but + extra)
    if near:
        return (f"top {k} not determined (the same {k} in only {_pct(a)} of {B} resamples"
                + (f"; {movers_txt} trade places" if movers else "") + f"){but}" + extra)
    return (f"order not determined by these demonstrations: record more (the same top {k} in only "
            f"{_pct(a)} of {B} resamples)" + extra)


def _summarise(ranks: IntArray, reference: Sequence[int], top_k: int) -> tuple[FloatArray, FloatArray, float, int]:
    k = ranks.shape[1]
    ref = np.asarray(reference, dtype=int)
    if ranks.shape[0] == 0:
        return np.zeros(k), np.zeros(k), 0.0, 0
    freq = (ranks < top_k).mean(axis=0)
    ref_ranks = ranks[:, ref]                                  # (B, k): rank of the reference's s-th
    running_max = np.maximum.accumulate(ref_ranks, axis=1)     # max rank among the first s
    s = np.arange(1, k + 1)
    set_agree = (running_max < s[None, :]).mean(axis=0)
    order_agree = float(np.all(ref_ranks[:, :top_k] == np.arange(top_k)[None, :], axis=1).mean())
    # the largest s < k whose top-s set is stable (s = k is the whole set: trivially the same)
    ok = np.nonzero(set_agree[:-1] >= STABLE)[0]
    stable_k = int(ok[-1] + 1) if ok.size else 0
    return freq, set_agree, order_agree, stable_k


def _ranks_from_order(order: Sequence[int], k: int, mapping: IntArray | None = None) -> IntArray:
    """Position of each original feature (k,) in ``order`` (features of the resample; k: absent)."""
    o = np.asarray(order, dtype=int).ravel()
    j = o if mapping is None else np.asarray(mapping, dtype=int)[o]
    out = np.full(k, k, dtype=int)
    hit = j >= 0
    out[j[hit]] = np.arange(o.size)[hit]
    return np.minimum(out, k)


#: Options of the warm-started re-fit of each resample: one outer iteration
#: (the estimators' warm default) with at most 20 quasi-Newton steps on the
#: features — a polish from the primitive's features, not a fit from scratch.
REFIT_OPTIONS: dict[str, Any] = {"beta_max_iter": 20}


def _estimator_for(p: Primitive, options: dict[str, Any] | None) -> Any:
    from app.core.lsdp import LSDP, CoupledLSDP

    cls = CoupledLSDP if p.method == "clsdp" else LSDP
    opts = dict(REFIT_OPTIONS if options is None else options)
    # the model file's λ's are eq. (1)'s raw numbers; estimators with scale-free λ's take them as such
    if "penalty" in inspect.signature(cls.__init__).parameters:
        opts.setdefault("penalty", "raw")
    return cls(lambda1=p.lambda1, lambda2=p.lambda2, joint_names=list(p.joint_names), **opts)


def ranking_stability(
    primitive: Primitive,
    t: ArrayLike,
    qs: ArrayLike | Sequence[ArrayLike],
    *,
    n_resamples: int = 50,
    top_k: int = 3,
    mode: str = "refit",
    order: str = "entry",
    seed: int | None = 0,
    callback: Progress | None = None,
    refit_options: dict[str, Any] | None = None,
) -> Stability:
    """The ranking recomputed on resampled data (module docstring).

    Parameters
    ----------
    primitive : Primitive
        An LSDP or cLSDP primitive (``mode="fixed"`` also takes ridge models).
    t : array_like, shape (N,)
        Sample times of the demonstration(s) [s].
    qs : array_like (N, n), or a list of d arrays for cLSDP
        The demonstration(s) the primitive was fitted to [rad].
    n_resamples : int
    top_k : int
        The k of "top k" (clipped to the number of features).
    mode : {"refit", "fixed"}
    order : {"entry", "contribution"}
        Which order's stability.
    seed : int or None
    callback : callable(done, total) -> bool | None, optional
        Called after every resample; False stops early (the result then
        covers the resamples done and ``cancelled`` is True).
    refit_options : dict, optional
        Estimator options of the re-fits (default :data:`REFIT_OPTIONS`).

    Returns
    -------
    Stability
    """
    p = primitive
    if mode not in ("refit", "fixed"):
        raise ValueError(f"mode: expected 'refit' or 'fixed', got {mode!r}")
    if order not in ("entry", "contribution"):
        raise ValueError(f"order: expected 'entry' or 'contribution', got {order!r}")
    if mode == "refit" and p.method not in ("lsdp", "clsdp"):
        raise ValueError(f"mode 'refit' re-fits LSDP/cLSDP primitives; use mode 'fixed' for {p.method!r}")
    if int(n_resamples) < 1:
        raise ValueError(f"n_resamples: expected >= 1, got {n_resamples!r}")
    t0, c0 = time.perf_counter(), time.process_time()
    data = subset_problem(p, t, qs)
    k = data.n_features
    kk = max(1, min(int(top_k), k))
    N = data.t.size
    d = p.n_demos
    rng = np.random.default_rng(seed)
    notes: list[str] = []
    reference = feature_order(data, order)
    fit = subset_problem(p, data.t, None)
    L: int | None = None
    if p.coupling == "demo" and d >= 2:
        scheme = "demonstrations"
        if d < 4:
            notes.append(f"only {d} demonstrations: too few to judge")
        draws = [rng.integers(0, d, size=d) for _ in range(int(n_resamples))]
    else:
        scheme = "residual-blocks"
        R = data.Y - fit.Y
        nb = layout_rows(data)
        L = block_length(np.moveaxis(R.reshape(R.shape[0], nb, N, -1), 2, 0))
        draws = list(block_indices(rng, N, L, int(n_resamples)))
    rows: list[IntArray] = []
    cancelled = False
    est = _estimator_for(p, refit_options) if mode == "refit" else None
    for b, draw in enumerate(draws):
        if scheme == "demonstrations":
            idx = np.asarray(draw)
            Q = [data.qs[i] for i in idx]
            if mode == "fixed":
                sub = data.with_targets(data.Y[:, :, idx])
            else:
                warm = replace(p, theta=p.theta[:, idx], intercepts=p.intercepts[:, idx])
                new = est.fit(data.t, Q, warm_start_from=warm).primitive_  # type: ignore[union-attr]
        else:
            Rs = centre_blocks(resample_rows(R, np.asarray(draw)[None], N)[0], N)
            if mode == "fixed":
                sub = data.with_targets(fit.Y + Rs)
            else:
                q_hat = [p.evaluate(data.t, demo=j) for j in range(d)]
                Q = _add_residuals(q_hat, Rs, data, N)
                new = est.fit(data.t, Q if p.coupling == "demo" else Q[0],  # type: ignore[union-attr]
                              warm_start_from=p).primitive_
        if mode == "fixed":
            o = contribution_order(sub) if order == "contribution" else entry_ranking(sub).order
            rows.append(_ranks_from_order(o, k))
        else:
            mapping = match_features(p, new)
            if order == "contribution":
                o = contribution_order(subset_problem(new, data.t, Q if p.coupling == "demo" else Q[0]))
            else:
                o = (new.ranking or {}).get("order") or []
            rows.append(_ranks_from_order(o, k, mapping))
        if callback is not None and callback(b + 1, len(draws)) is False:
            cancelled = b + 1 < len(draws)
            break
    ranks = np.array(rows, dtype=int).reshape(-1, k)
    freq, agree, order_agree, stable_k = _summarise(ranks, reference, kk)
    return Stability(scheme, mode, order, [int(i) for i in reference], ranks, kk, freq, agree,
                     order_agree, stable_k, int(n_resamples), L, seed, cancelled,
                     time.perf_counter() - t0, notes, time.process_time() - c0)


def _add_residuals(q_hat: list[FloatArray], Rs: FloatArray, data: SubsetProblem, N: int) -> list[FloatArray]:
    """q̂ + R* back in (N, n) per demonstration from the problem's row layout."""
    P, rows, c = Rs.shape
    n = data.primitive.n_joints
    if data.primitive.coupling == "demo":                    # (1, n·N, d): joint-major rows
        Rq = Rs[0].reshape(n, N, c)
        return [q_hat[j] + Rq[:, :, j].T for j in range(c)]
    if P == 1:                                               # (1, N, n)
        return [q_hat[0] + Rs[0]]
    return [q_hat[0] + Rs[:, :, 0].T]                        # (n, N, 1)
