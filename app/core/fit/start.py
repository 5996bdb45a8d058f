"""Adaptive start of LSDP / cLSDP: as many features as the movement needs.

All in normalised units (u = (t − t0)/T ∈ [0, 1], ‖Y‖_F = 1; see
:mod:`app.core.fit.scaling`). The start is a uniform grid of Gaussians
(σ = 1.5 × spacing) whose size k is taken from :data:`~app.core.fit.grid.GRID_LADDER`:
the smallest grid that no larger grid beats significantly in the smooth part
of eq. (1) at the fit's λ2, ``‖Y − Ψθ‖² + λ2‖Ψ̈θ‖²`` of the ridge fit (by
more than ``slack`` relative and more than fitting noise would): the grid
grows while the residual is above what the acceleration penalty (and the
noise) allows. The feature with the largest
``‖2 xᵀY‖`` among all candidates (the one that sets λ1_max) is always added,
so that any λ1 below λ1_max keeps at least one feature.

cLSDP: the shared grid (the same features for every joint) is sized by the
largest k any single demonstration needs; every joint also gets a private
copy of it (switched off for the other joints, :data:`~app.core.fit.lm.OFF_CENTRE`),
so that the start does not depend on the joints not cancelling (two mirrored
joints q2 = −q1 sum to zero, and shared features alone then see nothing).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict

import numpy as np
from numpy.typing import NDArray

from app.core.fit.basis import rbf_design, rbf_features
from app.core.fit.lm import OFF_CENTRE
from app.core.fit.grid import MAX_START, grid_features, grid_ladder

__all__ = ["adaptive_grid_size", "lsdp_start", "clsdp_start", "candidate_features"]

FloatArray = NDArray[np.float64]

def candidate_features(n_samples: int) -> tuple[list[int], FloatArray, FloatArray, list[slice]]:
    """Ladder sizes (≤ :data:`MAX_START`), concatenated normalised centres/widths, and each grid's slice."""
    sizes = [k for k in grid_ladder(n_samples) if k <= MAX_START]  # the densest is the reference
    cs, ss, sl = [], [], []
    pos = 0
    for k in sizes:
        c, s = grid_features(k)
        cs.append(c)
        ss.append(s)
        sl.append(slice(pos, pos + k))
        pos += k
    return sizes, np.concatenate(cs), np.concatenate(ss), sl


def _design(u: FloatArray, c: FloatArray, s: FloatArray, center: bool) -> tuple[FloatArray, FloatArray]:
    psi, pdd = rbf_features(u, c, s)
    if center:
        psi = psi - psi.mean(axis=0)
    return psi, pdd


#: Candidate designs kept (a fit asks for its grid's twice: λ1_max, then the start; a sweep
#: or a dashboard session fits the same grid again and again), and the largest one kept.
_DESIGN_CACHE_SIZE = 4
_DESIGN_CACHE_MAX_VALUES = 4_000_000
_design_cache: "OrderedDict[tuple[bytes, bool], FloatArray]" = OrderedDict()
_design_lock = threading.Lock()


def _candidate_design(u: FloatArray, center: bool) -> FloatArray:
    """Ψ (N, K) of every candidate start feature at the normalised times ``u``
    (columns centred over time if ``center``), read-only, cached per grid."""
    key = (hashlib.sha1(np.ascontiguousarray(u, dtype=float).tobytes()).digest(), bool(center))
    with _design_lock:
        hit = _design_cache.get(key)
        if hit is not None:
            _design_cache.move_to_end(key)
            return hit
    _, c_all, s_all, _ = candidate_features(u.size)
    psi = rbf_design(u, c_all, s_all)
    if center:
        psi = psi - psi.mean(axis=0)
    psi.flags.writeable = False
    if psi.size <= _DESIGN_CACHE_MAX_VALUES:
        with _design_lock:
            _design_cache[key] = psi
            while len(_design_cache) > _DESIGN_CACHE_SIZE:
                _design_cache.popitem(last=False)
    return psi


def candidate_scores(u: FloatArray, Y: FloatArray, center: bool, coupled: bool = False
                     ) -> tuple[FloatArray, FloatArray | None]:
    """‖2 x_jᵀY‖ of every candidate start feature x_j (see :func:`candidate_features`).

    LSDP: ``Y`` (N, m) → scores (K,), None. cLSDP: ``Y`` (n, N, d) → shared
    scores (K,) (the feature in every joint) and private ones (K, n) (one joint).
    """
    psi = _candidate_design(u, center)
    if not coupled:
        return 2.0 * np.linalg.norm(psi.T @ Y, axis=1), None
    proj = np.einsum("nk,inj->kij", psi, Y)                   # (K, n, d)
    return 2.0 * np.linalg.norm(proj.sum(axis=1), axis=1), 2.0 * np.linalg.norm(proj, axis=2)


def noise_energy(Y: FloatArray) -> float:
    """Σ over columns of the noise variance per sample, from second differences.

    For white noise of variance σ², y[i+1] − 2y[i] + y[i−1] has variance 6σ²;
    a robust (median absolute deviation) scale of the second differences
    gives σ (an overestimate where the signal itself curves between samples).
    """
    if Y.shape[0] < 5:
        return 0.0
    d2 = Y[2:] - 2.0 * Y[1:-1] + Y[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return float(np.sum((1.4826 * mad) ** 2 / 6.0))


def adaptive_grid_size(u: FloatArray, Y: FloatArray, lambda2: float, center: bool,
                       sizes: list[int], slack: float) -> int:
    """Smallest ladder size that no larger grid beats significantly.

    The cost is the smooth part of eq. (1) at the ridge solution,
    ``‖Y − Ψθ‖² + λ2‖Ψ̈θ‖²``; a larger grid k' beats k significantly if it
    lowers the cost by more than ``slack`` relative and by more than fitting
    noise would (3 (k' − k) times the noise energy of :func:`noise_energy`:
    each extra feature can absorb one noise sample per column). ``u`` (N,)
    normalised times, Y (N, m) centred, normalised data, λ2 normalised,
    ``center``: Ψ centred (fitted intercept). The grids are tried from the
    coarsest; the search ends once a grid is no better than the best so far
    (past the best, dense grids of wide Gaussians are numerically
    rank-deficient and their least-squares cost rises again).
    """
    r2 = np.sqrt(lambda2)
    Yt = np.vstack([Y, np.zeros_like(Y)])
    sig2 = noise_energy(Y)
    costs: list[float] = []
    for k in sizes:
        c, s = grid_features(k)
        psi, pdd = _design(u, c, s, center)
        X = np.vstack([psi, r2 * pdd])
        th = np.linalg.lstsq(X, Yt, rcond=None)[0]
        R = Yt - X @ th
        costs.append(float(np.sum(R * R)))
        if len(costs) > 1 and costs[-1] >= min(costs[:-1]):
            break
    n = len(costs)
    for i in range(n):
        if all(costs[i] - costs[j] <= max(slack * costs[j], 3.0 * (sizes[j] - sizes[i]) * sig2)
               for j in range(i + 1, n)):
            return sizes[i]
    return sizes[n - 1]


def lsdp_start(u: FloatArray, Y: FloatArray, lambda1: float, lambda2: float, center: bool, slack: float,
               n_init: int | None, width_factor: float) -> tuple[FloatArray, FloatArray, int]:
    """Start centres (k,), widths σ² (k,) in normalised time, and the grid size chosen.

    ``n_init`` fixes the grid size (no adaptation); None adapts it.
    """
    sizes, c_all, s_all, _ = candidate_features(u.size)
    k = adaptive_grid_size(u, Y, lambda2, center, sizes, slack) if n_init is None else int(n_init)
    c, s = grid_features(k, width_factor)
    j = int(np.argmax(candidate_scores(u, Y, center)[0]))
    if not np.any(np.isclose(c, c_all[j]) & np.isclose(s, s_all[j])):
        c, s = np.append(c, c_all[j]), np.append(s, s_all[j])
    return c, s, k


#: A joint whose energy the shared start explains less than this fraction of gets private features.
PRIVATE_BELOW = 0.1

#: cLSDP's shared grid is this many times the grid one demonstration needs: a coupled
#: feature serves every joint, and joints differ in sign and shape (a joint switches a
#: shared coefficient off by moving its centre away, METHOD-NOTES #8).
COUPLED_FACTOR = 3


def clsdp_start(u: FloatArray, Yb: FloatArray, lambda1: float, lambda2: float, center: bool, slack: float,
                n_init: int | None, width_factor: float, private: bool = True
                ) -> tuple[FloatArray, FloatArray, int]:
    """Start (n, p) centres and widths of cLSDP in normalised time, and the shared grid size.

    ``Yb`` (n, N, d): joint i's centred, normalised data of the d demonstrations.
    The shared grid (:data:`COUPLED_FACTOR` times the adaptive grid of the
    busiest demonstration) is fitted first (Elastic Net at λ1, λ2); a joint of
    which it explains less than :data:`PRIVATE_BELOW` of the energy (it
    cancels against the others, e.g. q2 = −q1) also gets a private grid, of
    the adaptive size for that joint's own data (``private=True``). The candidate feature that sets λ1_max
    (shared or private) is always included.
    """
    from app.core.fit.enet import elastic_net  # start → enet → (no cycle back)

    n, N, d = Yb.shape
    sizes, c_all, s_all, _ = candidate_features(N)
    if n_init is None:
        per_demo = Yb.transpose(2, 1, 0)                      # (d, N, n)
        k1 = max(adaptive_grid_size(u, Y / max(float(np.linalg.norm(Y)), 1e-300), lambda2, center,
                                    sizes, slack) for Y in per_demo)
        k = next((s_ for s_ in sizes if s_ >= COUPLED_FACTOR * (k1 - 1) + 1), sizes[-1])
    else:
        k = int(n_init)
    c, s = grid_features(k, width_factor)
    C = [np.tile(c, (n, 1))]
    S = [np.tile(s, (n, 1))]
    # the candidate that sets λ1_max (shared or private to one joint)
    shared, priv = candidate_scores(u, Yb, center, coupled=True)
    if shared.max() >= priv.max():
        j = int(np.argmax(shared))
        C.append(np.full((n, 1), c_all[j]))
    else:
        j, i = np.unravel_index(int(np.argmax(priv)), priv.shape)
        Ci = np.full((n, 1), OFF_CENTRE)
        Ci[i] = c_all[j]
        C.append(Ci)
    S.append(np.full((n, 1), s_all[j]))
    if private and n > 1:
        Cs, Ss = np.hstack(C), np.hstack(S)
        psi, pdd = rbf_features(u, Cs, Ss)                    # (n, N, p)
        if center:
            psi = psi - psi.mean(axis=1, keepdims=True)
        res = elastic_net(psi.reshape(n * N, -1), pdd.reshape(n * N, -1), Yb.reshape(n * N, d),
                          lambda1, lambda2)
        R = Yb - psi @ res.theta
        energy = np.sum(Yb * Yb, axis=(1, 2))
        explained = 1.0 - np.sum(R * R, axis=(1, 2)) / np.maximum(energy, 1e-300)
        for i in np.flatnonzero(explained < PRIVATE_BELOW):
            # a private grid sized for that joint alone (its own adaptive grid over the demos)
            Yi = Yb[i] / max(float(np.sqrt(energy[i])), 1e-300)
            ki = adaptive_grid_size(u, Yi, lambda2, center, sizes, slack) if n_init is None else k
            ci, si = grid_features(ki, width_factor)
            Ci = np.full((n, ki), OFF_CENTRE)
            Ci[i] = ci
            C.append(Ci)
            S.append(np.tile(si, (n, 1)))
    return np.hstack(C), np.hstack(S), k
