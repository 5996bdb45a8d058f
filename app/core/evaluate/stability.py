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

Perturbation
------------
:func:`theta_std` gives the standard deviation of θ used by
:func:`perturb_family`: the spread of θ re-fitted (on all the primitive's
features, centres and widths fixed, the smooth part of eq. (1) as in
:mod:`app.core.rank.topk`) to residual block-bootstrap resamples of the
demonstration(s). The re-fit is linear in the data, so B resamples cost one
matrix product: δθ_b = G⁻¹ Xᵀ R*_b.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from app.core.evaluate.joint_limits import LimitReport, check_limits
from app.core.model.primitive import Primitive
from app.core.rank.topk import SubsetProblem, contribution_order, entry_ranking, feature_order, subset_problem

__all__ = [
    "Stability",
    "ThetaStd",
    "PerturbFamily",
    "block_length",
    "block_indices",
    "theta_std",
    "perturb_family",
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


def _layout_rows(pr: SubsetProblem) -> int:
    """Number of stacked joint blocks in the problem's row layout (n for cLSDP, else 1)."""
    return pr.Y.shape[1] // pr.t.size


def _resample_rows(Y: FloatArray, idx: FloatArray | IntArray, N: int) -> FloatArray:
    """Y (P, nb·N, c) with its time axis re-indexed by idx (B, N) → (B, P, nb·N, c)."""
    P, R, c = Y.shape
    nb = R // N
    Yr = Y.reshape(P, nb, N, c)
    out = Yr[:, :, idx, :]                                   # (P, nb, B, N, c)
    return np.moveaxis(out, 2, 0).reshape(idx.shape[0], P, nb * N, c)


def _centre(Y: FloatArray, N: int) -> FloatArray:
    """Centre (…, P, nb·N, c) over time within each block."""
    sh = Y.shape
    Yr = Y.reshape(*sh[:-2], sh[-2] // N, N, sh[-1])
    return (Yr - Yr.mean(axis=-2, keepdims=True)).reshape(sh)


# --------------------------------------------------------------------------- θ spread and perturbation


@dataclass
class ThetaStd:
    """Standard deviation of θ (see the module docstring).

    Attributes
    ----------
    std : ndarray, shape (k, m)
        Per coefficient [rad per unit feature].
    source : str
        How it was obtained (shown to the user).
    n_resamples : int
    block_length : int or None
    """

    std: FloatArray
    source: str
    n_resamples: int
    block_length: int | None


def theta_std(
    primitive: Primitive,
    t: ArrayLike | None,
    qs: ArrayLike | Sequence[ArrayLike] | None,
    *,
    n_resamples: int = 200,
    seed: int | None = 0,
    fallback: float = 0.1,
) -> ThetaStd:
    """Standard deviation of every θ entry from a residual block bootstrap.

    Parameters
    ----------
    primitive : Primitive
    t, qs : as for :func:`app.core.rank.topk.subset_problem`
        The demonstration(s). Without them there is no residual to resample:
        the spread is then ``fallback`` × |θ| per entry, and ``source`` says so.
    n_resamples : int
    seed : int or None

    Returns
    -------
    ThetaStd
    """
    p = primitive
    if qs is None:
        return ThetaStd(fallback * np.abs(p.theta), f"no demonstration at hand: {fallback:g} × |θ|", 0, None)
    data = subset_problem(p, t, qs)
    fit = subset_problem(p, data.t, None)
    R = data.Y - fit.Y                                       # (P, nb·N, c), centred
    N = data.t.size
    nb = _layout_rows(data)
    L = block_length(np.moveaxis(R.reshape(R.shape[0], nb, N, -1), 2, 0))
    rng = np.random.default_rng(seed)
    idx = block_indices(rng, N, L, int(n_resamples))
    Rs = _centre(_resample_rows(R, idx, N), N)               # (B, P, rows, c)
    Xt_R = np.einsum("prk,bprc->bpkc", data.X, Rs)
    G = data.G
    diag = np.einsum("pii->pi", G).mean(axis=1)
    G = G + 1e-12 * diag[:, None, None] * np.eye(G.shape[1])
    d_theta = np.linalg.solve(G[None], Xt_R)                 # (B, P, k, c)
    sd = d_theta.std(axis=0)                                 # (P, k, c)
    std = sd[0] if sd.shape[0] == 1 else sd[:, :, 0].T
    return ThetaStd(std, f"residual block bootstrap of θ (B = {int(n_resamples)}, blocks of {L} samples)",
                    int(n_resamples), int(L))


@dataclass
class PerturbFamily:
    """Movements from changing one feature's θ row by ± a few standard deviations.

    Attributes
    ----------
    feature : int
    scales : ndarray, shape (S,)
        Multiples of the standard deviation (0 = the primitive itself).
    primitives : list of Primitive
        One per scale; row ``feature`` of θ moved by ``scale × std``.
    reports : list of LimitReport or None
        Limit check of each member (None when no limits were given).
    std : ndarray, shape (m,)
        The standard deviation used for the row.
    std_source : str
    """

    feature: int
    scales: FloatArray
    primitives: list[Primitive]
    reports: list[LimitReport | None]
    std: FloatArray
    std_source: str

    @property
    def all_ok(self) -> bool:
        """True when every checked member is within the limits."""
        return all(r is None or r.ok for r in self.reports)


def perturb_family(
    primitive: Primitive,
    feature: int,
    std: ThetaStd,
    *,
    n_std: float = 2.0,
    steps: int = 5,
    limits: dict[str, Any] | None = None,
    n_samples: int = 501,
) -> PerturbFamily:
    """The family of movements from moving feature ``feature``'s θ row.

    Every coefficient of the row (one per joint for LSDP, one per
    demonstration for cLSDP) moves together by ``s × std`` for ``steps``
    values of s evenly spaced in [−n_std, n_std].

    Parameters
    ----------
    primitive : Primitive
    feature : int
        Feature index (column of ``centers``, row of θ).
    std : ThetaStd
        From :func:`theta_std`.
    n_std : float
        Largest multiple of the standard deviation.
    steps : int
        Members of the family (odd numbers include the primitive itself).
    limits : dict, optional
        Keyword arguments of :func:`app.core.evaluate.joint_limits.check_limits`
        (``lower``, ``upper``, ``vel_limits``, ``acc_limits``) applied to
        every member (all demonstrations of a cLSDP primitive).
    n_samples : int
        Samples over the domain for the limit check.

    Returns
    -------
    PerturbFamily
    """
    p = primitive
    k = p.n_features
    if isinstance(feature, bool) or not isinstance(feature, (int, np.integer)) or not 0 <= feature < k:
        raise ValueError(f"feature: expected an index in [0, {k}), got {feature!r}")
    if not (math.isfinite(n_std) and n_std >= 0):
        raise ValueError(f"n_std: expected a finite number >= 0, got {n_std!r}")
    if int(steps) < 1:
        raise ValueError(f"steps: expected >= 1, got {steps!r}")
    scales = np.linspace(-n_std, n_std, int(steps)) if int(steps) > 1 else np.zeros(1)
    row = np.asarray(std.std, dtype=float)[int(feature)]
    members, reports = [], []
    for s in scales:
        th = p.theta.copy()
        th[int(feature)] += s * row
        m = replace(p, theta=th, notes=list(p.notes) + [f"θ of feature {int(feature)} moved by {s:+.3g} std"])
        members.append(m)
        if limits:
            worst: LimitReport | None = None
            for j in range(p.n_demos):
                rep = check_limits(m, demo=j, n_samples=n_samples, **limits)
                if worst is None or not rep.ok:
                    worst = rep
                if not rep.ok:
                    break
            reports.append(worst)
        else:
            reports.append(None)
    return PerturbFamily(int(feature), scales, members, reports, row, std.source)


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
        nb = _layout_rows(data)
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
            Rs = _centre(_resample_rows(R, np.asarray(draw)[None], N)[0], N)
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
