"""The outer loop of Algorithms 1 and 2 (shared by LSDP and cLSDP), in normalised units.

The estimators of :mod:`app.core.lsdp` hand the engine the data in
normalised units (time u ∈ [0, 1], centred data with ‖Y‖_F = 1, penalties
converted accordingly, see :mod:`app.core.fit.scaling`), so every tolerance and
bound here is relative: the stop rule is a relative change of eq. (1), the
widths are bounded to σ ∈ [du/2, 2] (half a sample spacing to twice the
duration), and the optimisers' tolerances are relative to the cost.

One iteration (one ``history_`` entry): a feature step (Levenberg–Marquardt
on (μ, log σ², θ) by default, :mod:`app.core.fit.lm`; or scipy's L-BFGS-B / BFGS
on (μ, log σ²) with ``theta_step`` saying what θ does), then the Elastic Net
for θ at the new features, solved to its optimality conditions, and Prune;
features the step moved onto each other are merged (:func:`merge_coincident`).
A step that raises eq. (1) is rejected; a rejected step is *not* taken for
convergence (the fit stops as "stalled" and says so). Before a fit stops
("converged" or "stalled"), its weakest features are tried for removal
(:meth:`Engine._pruned`): one whose removal, with the rest re-fitted, keeps
eq. (1) within ``tol`` of the lowest value reached is removed and the fit
goes on, so that near-equal local minima end in the sparser one and the
feature count does not flip with rounding noise (issue 24 #10). Every entry carries
``stop``: None while the fit goes on, else why it ended ("converged",
"max_iter", "stalled", "non-finite", "callback", "all features pruned").
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from app.core.fit.basis import rbf_features
from app.core.fit.enet import ENetResult, elastic_net, newton_active
from app.core.fit.kernels import objective_kernel, offsets_kernel
from app.core.fit.lm import is_off, lm_minimise

__all__ = ["Engine", "State"]

FloatArray = NDArray[np.float64]
Callback = Callable[[dict], Any]

#: Smallest σ in sample spacings. A Gaussian narrower than about two sample
#: spacings can fit a single sample while its acceleration, seen only at the
#: samples, stays small (Ψ̈ is aliased): the spiky primitives of issue 11.
MIN_WIDTH_SAMPLES = 2.0

#: Two features coincide when, in every block, both are switched off or their
#: centres differ by at most this fraction of the smaller σ and their log σ² by
#: at most twice it: their columns of Ψ and Ψ̈ are then the same to about this
#: relative accuracy, and one feature with the summed coefficients fits as well.
COINCIDENT = 1e-3

#: After the fit has converged (or stalled), the weakest features are tried
#: for removal, at most this many per pass (:meth:`Engine._pruned`).
PRUNE_TRIES = 3
#: … and one is removed when eq. (1), re-fitted without it, is at most this
#: many ``tol`` above the fit's (the fit's own resolution).
PRUNE_SLACK = 10.0
#: … its re-fit runs at most this many Levenberg–Marquardt iterations (the fit goes on
#: from an accepted removal, so the re-fit only has to show that eq. (1) gets there).
PRUNE_STEPS = 30
#: A candidate whose eq. (1), with θ re-solved but the features not yet moved, is more
#: than this fraction above the fit's is not re-fitted (the feature step would have to
#: win nearly all of it back).
PRUNE_SCREEN = 0.1
#: The closest pairs of features tried as one (:meth:`Engine._removals`), at most this
#: many per pass, when their centres are within this many σ of each other.
MERGE_TRIES = 2
NEIGHBOUR_SIGMAS = 0.5


# --------------------------------------------------------------------------- the engine
@dataclass
class State:
    """Features and coefficients of a (blocked) model.

    ``C``, ``S`` have shape (B, k): B = 1 block for LSDP, B = n joints for
    cLSDP. ``theta`` is (k, m) with m = n joints (LSDP) or d demos (cLSDP).
    """

    C: FloatArray
    S: FloatArray
    theta: FloatArray

    def select(self, keep: NDArray[np.bool_]) -> "State":
        """The features (columns of C, S; rows of θ) where ``keep`` (k,) is True, copied."""
        return State(self.C[:, keep].copy(), self.S[:, keep].copy(), self.theta[keep].copy())


def _feat(t: FloatArray, C: FloatArray, S: FloatArray, center: bool,
          gradients: bool = False) -> tuple[FloatArray, ...]:
    """rbf_features with Ψ centred over time per block when ``center``.

    Centring Ψ's columns (and the data) is the exact elimination of an
    unpenalised intercept per output column and block: min_c ‖Y − Ψθ − 1c‖²
    = ‖Y_c − Ψ_c θ‖². Ψ̈ is not centred (a constant has no acceleration), and
    the parameter derivatives need no centring because the residual is
    centred already.
    """
    out = rbf_features(t, C, S, gradients=gradients)
    if not center:
        return out
    psi = out[0] - out[0].mean(axis=-2, keepdims=True)
    return (psi,) + tuple(out[1:])


def _flatten(psi: FloatArray, pdd: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Blocked Ψ, Ψ̈ (B, N, k) stacked vertically to (B·N, k) (Algorithm 2's matrices)."""
    B, N, k = psi.shape
    return psi.reshape(B * N, k), pdd.reshape(B * N, k)


def _stack(t: FloatArray, st: State, center: bool = True) -> tuple[FloatArray, FloatArray]:
    """Stacked (B·N, k) Ψ (centred if ``center``) and Ψ̈ of ``st``'s features."""
    return _flatten(*_feat(t, st.C, st.S, center))


def _cost_of(R: FloatArray, A: FloatArray, theta: FloatArray, lambda1: float,
             lambda2: float) -> tuple[float, float, float]:
    """(cost of eq. (1), residual norm, acceleration norm) from R = Y − Ψθ and A = Ψ̈θ."""
    rr = float(np.sum(R * R))
    aa = float(np.sum(A * A))
    l1 = float(np.sum(np.linalg.norm(theta, axis=1)))
    return rr + lambda1 * l1 + lambda2 * aa, float(np.sqrt(rr)), float(np.sqrt(aa))


def _cost_parts(t: FloatArray, Yb: FloatArray, st: State, lambda1: float, lambda2: float,
                center: bool = True) -> tuple[float, float, float]:
    """Return (cost of eq. (1), residual norm, acceleration norm) at ``st``."""
    psi, pdd = _feat(t, st.C, st.S, center)
    return _cost_of(Yb - psi @ st.theta, pdd @ st.theta, st.theta, lambda1, lambda2)


def _grads_beta(t: FloatArray, Yb: FloatArray, C: FloatArray, S: FloatArray,
                lambda1: float, lambda2: float,
                theta: FloatArray | Callable[[FloatArray, FloatArray], FloatArray],
                center: bool = True) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Eq. (1) and its gradient w.r.t. μ, log σ² (and θ) at the given features.

    ``t`` (N,) times, ``Yb`` (B, N, m) centred data, ``C``, ``S`` (B, k)
    centres and widths σ². ``theta`` is the θ (k, m) to use, or a function
    ``theta(psi, pdd)`` that returns it (the Elastic Net optimum for these
    features, i.e. variable projection); it gets Ψ (not centred, even with
    ``center``) and Ψ̈ in the layout (B, k, N). Returns (f, ∂f/∂μ (B, k),
    ∂f/∂log σ² (B, k), ∂f/∂θ (k, m)).

    Compiled kernels (:mod:`app.core.fit.kernels`) form u = (t − μ)/σ² and the
    exponents, numpy's vectorised exp the Gaussians, and the objective
    kernel the rest in one pass per block and feature (about 3× faster than
    numpy's passes over (B, k, N) temporaries at the sizes of cLSDP's coarse
    phase).
    """
    B, k = C.shape
    t = np.ascontiguousarray(t, dtype=float)
    S = np.ascontiguousarray(S, dtype=float)
    u = np.empty((B, k, t.size))
    psi = np.empty((B, k, t.size))
    offsets_kernel(t, np.ascontiguousarray(C, dtype=float), S, u, psi)   # u, −d²/(2σ²)
    np.exp(psi, out=psi)
    if callable(theta):
        theta = theta(psi, (u * u - 1.0 / S[:, :, None]) * psi)         # ψ̈ = (u² − 1/σ²) ψ
    return objective_kernel(u, psi, S, np.ascontiguousarray(Yb, dtype=float),
                            np.ascontiguousarray(theta, dtype=float),
                            float(lambda1), float(lambda2), bool(center))


def _objective(t: FloatArray, Yb: FloatArray, lambda1: float, lambda2: float,
               B: int, k: int, m: int, mode: str, theta0: FloatArray, center: bool = True
               ) -> tuple[Callable[[FloatArray], tuple[float, FloatArray]], dict[str, FloatArray]]:
    """Eq. (1) and its analytic gradient as a function of the optimised vector x.

    ``mode="joint"``: x = [μ (B·k), log σ² (B·k), θ (k·m)];
    ``mode="fixed"``: x = [μ, log σ²] with θ = ``theta0`` held fixed (the paper);
    ``mode="varpro"``: x = [μ, log σ²] with θ = θ*(μ, σ²), the exact Elastic Net
    optimum for those features (variable projection; by the envelope theorem
    the gradient is the partial gradient at θ*).

    Returns ``(fun, warm)``: ``fun(x) -> (f, ∂f/∂x)``, and the dict whose
    ``"theta"`` is the θ of the last ``fun`` call in ``"varpro"`` mode (the
    warm start of the next projection).
    """
    nb = B * k
    warm = {"theta": theta0.copy()}
    ones = np.ones(k)

    def project(psi: FloatArray, pdd: FloatArray) -> FloatArray:
        # psi, pdd: (B, k, N), psi not centred
        if center:
            psi = psi - psi.mean(axis=2, keepdims=True)
        G = (psi @ psi.transpose(0, 2, 1) + lambda2 * (pdd @ pdd.transpose(0, 2, 1))).sum(axis=0)
        b = (psi @ Yb).sum(axis=0)
        th, _, _ = newton_active(G, b, warm["theta"], lambda1, ones, tol=1e-10, max_steps=8)
        warm["theta"] = th
        return th

    def fun(x: FloatArray) -> tuple[float, FloatArray]:
        C = x[:nb].reshape(B, k)
        S = np.exp(x[nb:2 * nb].reshape(B, k))
        if mode == "joint":
            th = x[2 * nb:].reshape(k, m)
            f, gC, gS, gT = _grads_beta(t, Yb, C, S, lambda1, lambda2, th, center)
            return f, np.concatenate([gC.ravel(), gS.ravel(), gT.ravel()])
        if mode == "fixed":
            f, gC, gS, _ = _grads_beta(t, Yb, C, S, lambda1, lambda2, theta0, center)
        else:
            f, gC, gS, _ = _grads_beta(t, Yb, C, S, lambda1, lambda2, project, center)
        return f, np.concatenate([gC.ravel(), gS.ravel()])

    return fun, warm


def merge_coincident(st: State, tol: float = COINCIDENT) -> State | None:
    """``st`` with its coincident features merged, or None when no two coincide.

    Two features that the feature step has moved onto the same centre and
    width (to within ``tol``, see :data:`COINCIDENT`) are one feature twice:
    the group penalty λ1(‖θ_a‖ + ‖θ_b‖) ≥ λ1‖θ_a + θ_b‖ makes the pair never
    cheaper than one feature with the summed coefficients, and the Elastic
    Net cannot tell them apart (equal columns). Each feature joins the first
    one it coincides with; the merged θ row is the sum.
    """
    B, k = st.C.shape
    if k < 2:
        return None
    off = is_off(st.C)
    sig = np.sqrt(st.S)
    logS = np.log(st.S)
    near = ((np.abs(st.C[:, :, None] - st.C[:, None, :])
             <= tol * np.minimum(sig[:, :, None], sig[:, None, :]))
            & (np.abs(logS[:, :, None] - logS[:, None, :]) <= 2.0 * tol))
    both_off = off[:, :, None] & off[:, None, :]
    both_on = ~off[:, :, None] & ~off[:, None, :]
    same = np.triu(np.all(both_off | (both_on & near), axis=0), 1)      # (k, k), a < b
    if not same.any():
        return None
    root = np.where(same.any(axis=0), np.argmax(same, axis=0), np.arange(k))
    while np.any(root[root] != root):      # a chain a ~ b ~ c joins its first feature
        root = root[root]
    theta = np.zeros_like(st.theta)
    np.add.at(theta, root, st.theta)
    return State(st.C, st.S, theta).select(root == np.arange(k))


class Engine:
    """Algorithm 1/2 on blocked, normalised data Yb (B, N, m); shared by both estimators.

    Parameters
    ----------
    est : LSDP or CoupledLSDP
        Supplies the options (optimizer, tolerances, caps).
    u : ndarray, shape (N,)
        Normalised sample times (0 … 1).
    Yb : ndarray, shape (B, N, m)
        Centred data per block with ‖Yb‖_F = 1.
    units : (float, float)
        ``(q_scale, T)``: the history reports eq. (1) and the residual in
        the user's units (cost × q_scale², residual × q_scale, λ1 × q_scale,
        λ2 × T⁴).
    optimizer : str, optional
        The feature step's optimizer, if not ``est.optimizer`` (the
        full-resolution phase of a multi-resolution cLSDP fit uses "lm").
    ftol : float, optional
        The feature step's tolerance, if not ``est.beta_ftol`` (relative to
        eq. (1) for "lm"; scipy's ``ftol`` for the quasi-Newton methods).
    prune : bool
        Try the fit with one feature fewer once it has converged
        (:meth:`_pruned`, if ``est.prune`` too); off for the coarse phase of a
        multi-resolution fit, whose result the full-resolution phase goes on from.
    """

    def __init__(self, est: Any, u: FloatArray, Yb: FloatArray,
                 units: tuple[float, float] = (1.0, 1.0), optimizer: str | None = None,
                 ftol: float | None = None, prune: bool = True) -> None:
        self.est = est
        self.prune = bool(prune) and bool(getattr(est, "prune", True))
        self.optimizer = str(est.optimizer if optimizer is None else optimizer).lower()
        self.ftol = float(est.beta_ftol if ftol is None else ftol)
        self.t = u
        self.Yb = Yb
        self.B, self.N, self.m = Yb.shape
        self.Y2 = Yb.reshape(self.B * self.N, self.m)
        self.center = est.intercept == "fit"
        self.units = units
        du = float(np.min(np.diff(u))) if u.size > 1 else 1.0
        T = float(u[-1] - u[0]) if u.size > 1 else 1.0
        self.logS_bounds = (np.log((MIN_WIDTH_SAMPLES * du) ** 2), np.log((2.0 * T) ** 2))

    def enet(self, st: State, lambda1: float, lambda2: float, warm: bool) -> tuple[State, ENetResult]:
        """Elastic Net for θ at ``st``'s features (warm-started from ``st.theta`` if ``warm``), then prune."""
        X, Xdd = _stack(self.t, st, self.center)
        res = elastic_net(X, Xdd, self.Y2, lambda1, lambda2,
                          theta0=st.theta if warm else None,
                          max_iter=self.est.enet_max_iter, tol=self.est.enet_tol)
        st = State(st.C, st.S, res.theta)
        return st.select(res.active), res

    def beta_step(self, st: State, lambda1: float, lambda2: float, cap: int | None = None
                  ) -> tuple[State, str, int]:
        """The feature step of the configured optimizer: (new state, how it ended, its iterations).

        ``cap`` lowers Levenberg–Marquardt's iteration cap (``beta_max_iter``) further.
        """
        if st.C.shape[1] == 0:
            return st, "converged", 0
        if self.optimizer == "lm":
            cap = min(100 if self.est.beta_max_iter is None else int(self.est.beta_max_iter),
                      10 ** 9 if cap is None else int(cap))
            r = lm_minimise(self.t, self.Yb, st.C, st.S, st.theta, lambda1, lambda2,
                            center=self.center, logS_bounds=self.logS_bounds,
                            max_iter=cap, ftol=self.ftol)
            if not np.isfinite(r.cost):
                return st, "non-finite", int(r.n_iter)
            return State(r.C, r.S, r.theta), r.reason, int(r.n_iter)
        cand, steps = self.quasi_newton_step(st, lambda1, lambda2)
        return cand, "quasi-newton", steps

    def _info(self, it: int, f: float, r: float, k: int, t0: float, lambda1: float,
              lambda2: float, stop: str | None, steps: int) -> dict:
        qs, T = self.units
        return {"iteration": it, "cost": f * qs * qs, "residual": r * qs,
                "relative_residual": r, "n_features": int(k),
                "seconds": time.perf_counter() - t0,
                "lambda1": lambda1 * qs, "lambda2": lambda2 * T ** 4, "stop": stop,
                "steps": int(steps), "samples": int(self.N)}

    def run(self, st: State, callback: Callback | None, warm: bool, lambda1: float,
            lambda2: float) -> tuple[State, list[dict], float, float, str]:
        """The outer loop from ``st`` at normalised λ's.

        Returns (final state, history, final λ1, final λ2 (normalised), stop reason).
        """
        est = self.est
        t0 = time.perf_counter()
        history: list[dict] = []
        st, _ = self.enet(st, lambda1, lambda2, warm=warm)
        f_prev, r_prev, _ = _cost_parts(self.t, self.Yb, st, lambda1, lambda2, self.center)
        n_iter = int(est.max_iter) if not warm or est.warm_max_iter is None else min(
            int(est.max_iter), int(est.warm_max_iter))
        tol = float(est.tol)
        f_best = f_prev      # the lowest eq. (1) so far: prunes stay within tol of it in total
        stop: str | None = None
        for it in range(1, n_iter + 1):
            if st.C.shape[1] == 0:  # everything pruned: report the (constant) model once
                stop = "all features pruned"
                info = self._info(it, f_prev, r_prev, 0, t0, lambda1, lambda2, stop, 0)
                history.append(info)
                if callback is not None:
                    callback(dict(info))
                break
            cand, how, steps = self.beta_step(st, lambda1, lambda2)
            if how == "non-finite":
                stop = "non-finite"
                f, r = f_prev, r_prev
            else:
                cand, _ = self.enet(cand, lambda1, lambda2, warm=True)
                f, r, _ = _cost_parts(self.t, self.Yb, cand, lambda1, lambda2, self.center)
                cand, f, r = self._merged(cand, f, r, f_prev, lambda1, lambda2)
                if not np.isfinite(f):
                    stop = "non-finite"
                    f, r = f_prev, r_prev
                elif not est.rescale and f > f_prev * (1.0 + 1e-12):
                    # never accept an increase with fixed λ's; the step was rejected, which
                    # is not convergence unless the feature step itself found none
                    f, r = f_prev, r_prev
                    stop = "converged" if how == "converged" else "stalled"
                else:
                    st = cand
                    if abs(f_prev - f) <= tol * max(abs(f_prev), 1e-300):
                        stop = "converged"
            if stop in ("converged", "stalled") and self.prune and not est.rescale:
                f_best = min(f_best, f)
                pruned = self._pruned(st, f_best, lambda1, lambda2)
                if pruned is not None:   # a weaker feature is not worth its penalty: go on
                    st, f, r, more = pruned
                    steps += more
                    stop = None
            if stop is None and it == n_iter:
                stop = "max_iter"
            info = self._info(it, f, r, st.C.shape[1], t0, lambda1, lambda2, stop, steps)
            history.append(info)
            if callback is not None and callback(dict(info)) is False:
                if stop is None:
                    stop = "callback"
                    history[-1]["stop"] = stop
                break
            if est.rescale and r_prev > 0 and stop is None:
                ratio = (r / r_prev) ** 2
                lambda1 *= ratio
                lambda2 *= ratio
                f, _, _ = _cost_parts(self.t, self.Yb, st, lambda1, lambda2, self.center)
            f_prev, r_prev = f, r
            if stop is not None:
                break
        if stop is None:  # no iteration ran (max_iter reached at once)
            stop = "max_iter"
        return st, history, lambda1, lambda2, stop

    def _merged(self, st: State, f: float, r: float, f_prev: float, lambda1: float,
                lambda2: float) -> tuple[State, float, float]:
        """``st`` with coincident features merged (:func:`merge_coincident`) and θ re-solved.

        Kept when eq. (1) rises by at most ``tol`` relative to ``f`` (the fit's
        own resolution: two nearly coincident features are one feature to
        within what the fit can tell) and stays at most ``f_prev``, so the
        iteration remains a descent step. Returns (state, its cost, its
        residual norm): the merged one, or ``st``, ``f``, ``r``.
        """
        merged = merge_coincident(st) if np.isfinite(f) else None
        if merged is None:
            return st, f, r
        merged, _ = self.enet(merged, lambda1, lambda2, warm=True)
        fm, rm, _ = _cost_parts(self.t, self.Yb, merged, lambda1, lambda2, self.center)
        if np.isfinite(fm) and fm <= f + float(self.est.tol) * abs(f) and fm <= f_prev:
            return merged, fm, rm
        return st, f, r

    def _removals(self, st: State, f: float, lambda2: float) -> list[State]:
        """Candidate states with one feature fewer, the most promising first.

        The :data:`PRUNE_TRIES` features whose removal alone (the others and
        their θ fixed) raises eq. (1) the least — at the Elastic Net's optimum
        that rise is ``(‖Ψ_j‖² + λ2 ‖Ψ̈_j‖²) ‖θ_j‖²`` — each removed if that
        rise is at most :data:`PRUNE_SCREEN` × ``f`` (the fit's eq. (1)); then the
        :data:`MERGE_TRIES` closest pairs of features (centres within
        :data:`NEIGHBOUR_SIGMAS` of the smaller σ in every block where they
        are on, switched off in the same blocks) each replaced by one at their
        ‖θ‖-weighted centre and log-width with the summed θ (a feature the
        step split in two).
        """
        k = st.C.shape[1]
        X, Xdd = _stack(self.t, st, self.center)
        nrm = np.linalg.norm(st.theta, axis=1)
        rise = (np.sum(X * X, axis=0) + lambda2 * np.sum(Xdd * Xdd, axis=0)) * nrm ** 2
        out = []
        for j in np.argsort(rise, kind="stable")[:PRUNE_TRIES]:
            if rise[j] > PRUNE_SCREEN * f:      # too much of the fit for the rest to take over
                break
            out.append(st.select(np.arange(k) != j))
        off = is_off(st.C)
        sig = np.sqrt(st.S)
        gap = np.abs(st.C[:, :, None] - st.C[:, None, :]) / np.minimum(sig[:, :, None], sig[:, None, :])
        gap = np.where(off[:, :, None] & off[:, None, :], 0.0, gap)
        gap = np.where(off[:, :, None] ^ off[:, None, :], np.inf, gap).max(axis=0)   # (k, k)
        gap[np.tril_indices(k)] = np.inf
        for flat in np.argsort(gap, axis=None, kind="stable")[:MERGE_TRIES]:
            a, b = np.unravel_index(flat, gap.shape)
            if not gap[a, b] <= NEIGHBOUR_SIGMAS:
                break
            wa, wb = nrm[a] / max(nrm[a] + nrm[b], 1e-300), nrm[b] / max(nrm[a] + nrm[b], 1e-300)
            C, S, theta = st.C.copy(), st.S.copy(), st.theta.copy()
            C[:, a] = np.where(off[:, a], C[:, a], wa * C[:, a] + wb * C[:, b])
            S[:, a] = np.exp(wa * np.log(S[:, a]) + wb * np.log(S[:, b]))
            theta[a] = theta[a] + theta[b]
            out.append(State(C, S, theta).select(np.arange(k) != b))
        return out

    def _pruned(self, st: State, f: float, lambda1: float, lambda2: float
                ) -> tuple[State, float, float, int] | None:
        """``st`` with one feature fewer, re-fitted, when eq. (1) allows it.

        Each candidate of :meth:`_removals` (a weak feature removed, or two
        neighbours merged) whose eq. (1) with θ re-solved is within
        :data:`PRUNE_SCREEN` × ``f`` of ``f`` is re-fitted (feature step capped at
        :data:`PRUNE_STEPS`, Elastic Net, merge of coincident features); of
        those whose eq. (1) is at most ``f (1 + PRUNE_SLACK · tol)`` the
        lowest is returned (the first that is below ``f``), ``f`` being the lowest eq. (1) the fit has reached (so that
        removals one after another stay within that bound in total). Local
        minima that close are the same fit to the fit's resolution and the
        sparser is kept, so which one a fit ends in does not depend on
        rounding (issue 24 #10); a removal that lowers eq. (1) is always
        taken. Returns (state, cost, residual norm, feature-step iterations)
        or None.
        """
        if st.C.shape[1] < 2 or lambda1 <= 0.0:   # without λ1 no feature costs anything
            return None
        bound = f * (1.0 + PRUNE_SLACK * float(self.est.tol))
        steps = 0
        best: tuple[State, float, float] | None = None
        screen = f * (1.0 + PRUNE_SCREEN)
        for cand in self._removals(st, f, lambda2):
            cand, res = self.enet(cand, lambda1, lambda2, warm=True)
            if not res.cost <= screen:   # θ re-solved leaves too much for the feature step
                continue
            cand, how, n = self.beta_step(cand, lambda1, lambda2, cap=PRUNE_STEPS)
            steps += n
            if how == "non-finite":
                continue
            cand, _ = self.enet(cand, lambda1, lambda2, warm=True)
            fc, rc, _ = _cost_parts(self.t, self.Yb, cand, lambda1, lambda2, self.center)
            cand, fc, rc = self._merged(cand, fc, rc, bound, lambda1, lambda2)
            if np.isfinite(fc) and fc <= bound and (best is None or fc < best[1]):
                best = (cand, fc, rc)
                if fc <= f:          # lower than the fit reached: no need to look further
                    break
        return None if best is None else (*best, steps)

    def _scaling(self, st: State, lambda2: float, joint: bool) -> FloatArray:
        """sqrt of the Gauss–Newton Hessian diagonal of eq. (1) at ``st``."""
        psi, pdd, pm, ps, dm, ds = rbf_features(self.t, st.C, st.S, gradients=True)
        th2 = np.sum(st.theta * st.theta, axis=1)                 # (k,)
        hC = 2.0 * th2 * (np.sum(pm * pm, axis=1) + lambda2 * np.sum(dm * dm, axis=1))
        hS = 2.0 * th2 * st.S ** 2 * (np.sum(ps * ps, axis=1) + lambda2 * np.sum(ds * ds, axis=1))
        parts = [hC.ravel(), hS.ravel()]
        if joint:
            g = 2.0 * (np.sum(psi * psi, axis=(0, 1)) + lambda2 * np.sum(pdd * pdd, axis=(0, 1)))
            parts.append(np.repeat(g, self.m))
        h = np.concatenate(parts)
        pos = h[h > 0]
        floor = float(np.median(pos)) * 1e-6 if pos.size else 1.0
        return np.sqrt(np.maximum(h, floor))

    def quasi_newton_step(self, st: State, lambda1: float, lambda2: float) -> tuple[State, int]:
        """Quasi-Newton step on the features (μ, log σ²) (and θ for ``theta_step="joint"``).

        A result whose cost is not finite or above the start's is rejected
        (the start is returned, with θ re-projected for ``"varpro"``).
        Returns the state and the optimizer's iterations.
        """
        B, k = st.C.shape
        if k == 0:
            return st, 0
        m = self.m
        nb = B * k
        mode = self.est.theta_step
        joint = mode == "joint"
        fun, warm = _objective(self.t, self.Yb, lambda1, lambda2, B, k, m, mode, st.theta, self.center)
        logS = np.clip(np.log(st.S), *self.logS_bounds)
        x0 = np.concatenate([st.C.ravel(), logS.ravel()] + ([st.theta.ravel()] if joint else []))
        P = x0.size
        maxiter = 100 * P
        if self.est.beta_max_iter is not None:
            maxiter = min(maxiter, int(self.est.beta_max_iter))
        f0 = fun(x0)[0]
        # Diagonal (Gauss–Newton) preconditioning: optimise y = D·x with D² the
        # GN Hessian diagonal at the start, so μ (s), log σ² and θ (rad) are on
        # comparable scales; quasi-Newton methods are not scale invariant in
        # their first steps and this cuts the evaluations substantially.
        D = self._scaling(st, lambda2, joint) if self.est.precondition else np.ones(P)
        lo, hi = self.logS_bounds

        def fun_y(y: FloatArray) -> tuple[float, FloatArray]:
            fv, g = fun(y / D)
            return fv, g / D

        y0 = x0 * D
        if self.optimizer == "l-bfgs-b":
            # bounds only on the log σ² block (scaled like the variables)
            bounds = ([(None, None)] * nb
                      + list(zip(lo * D[nb:2 * nb], hi * D[nb:2 * nb]))
                      + ([(None, None)] * (k * m) if joint else []))
            r = minimize(fun_y, y0, jac=True, method="L-BFGS-B", bounds=bounds,
                         options={"maxiter": maxiter, "maxfun": 2 * maxiter,
                                  "ftol": self.ftol, "gtol": 1e-12, "maxcor": 20})
        else:  # "bfgs" (checked by _validate_params)
            r = minimize(fun_y, y0, jac=True, method="BFGS",
                         options={"maxiter": maxiter, "gtol": 1e-8})
        r.x = r.x / D
        x = r.x if np.isfinite(r.fun) and r.fun <= f0 else x0
        C = x[:nb].reshape(B, k)
        S = np.exp(np.clip(x[nb:2 * nb], *self.logS_bounds)).reshape(B, k)
        if joint:
            theta = x[2 * nb:].reshape(k, m)
        elif mode == "varpro":
            fun(x)  # make sure θ belongs to x (the last call may have been a trial point)
            theta = warm["theta"]
        else:
            theta = st.theta
        return State(C, S, np.array(theta, copy=True)), int(r.nit)

