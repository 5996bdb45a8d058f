"""LSDP and CoupledLSDP: learning sparse, ranked movement primitives.

Koç & Peters, *Learning to Serve*, RA-L 2019, Algorithms 1 and 2. Both
estimators minimise eq. (1)

    f(θ, β) = ‖Q − Ψ(β)θ − 1c‖²_F + λ1 ‖θ‖_21 + λ2 ‖Ψ̈(β)θ‖²_F

over the coefficients θ, the Gaussian features β = (μ, σ²) and unpenalised
intercepts c. ``intercept="fit"`` (default) eliminates c exactly by centring
both the data and Ψ's columns; ``intercept="mean"`` uses the paper's per-joint
means of q (METHOD-NOTES #7).

- :class:`LSDP` (one demonstration): Q is N × n (columns = joints), one set of
  k features is shared by all joints, θ is k × n and a row of θ is a feature
  (‖θ‖_21 groups the rows, METHOD-NOTES #5).
- :class:`CoupledLSDP` (d demonstrations): every joint i has its own
  (μ_i, σ²_i) for each of p features; the joints are stacked vertically
  (Q is Nn × d) and θ (p × d) is shared by all joints, so the number of
  parameters p does not depend on the number of joints.

Which λ's (``penalty``)
-----------------------
``penalty="relative"`` (default): the λ's are scale-free (:mod:`app.core.fit.scaling`):
``lambda1`` is λ1 / λ1_max (λ1_max = the λ1 at which every start feature
leaves), ``lambda2`` is λ2 / T⁴ (T = duration [s]: the penalty in normalised
time). A fit is then the same for q in rad, deg, mm or m, for any duration
and (for the same curve) any sample rate. ``penalty="raw"``: the paper's
eq. (1) numbers (t in s, q in the data's units). The fitted ``lambda1_``,
``lambda2_`` and the model file's ``lambda1``/``lambda2`` are always raw
(eq. (1)); ``lambda1_relative_``, ``lambda2_relative_``, ``lambda1_max_`` and
the model file's ``penalties`` give the other side, exactly.

The algorithm
-------------
The fit runs in normalised units (u = (t − t0)/T, ‖Y‖_F = 1), so every
tolerance and bound is relative (:mod:`app.core.fit.engine`). Start: a uniform
grid of Gaussians (σ = 1.5 × spacing) whose size adapts to the movement
(:mod:`app.core.fit.start`: the grid grows while its ridge fit at λ2 is above
what the penalty allows), one Elastic Net solved to its optimality
conditions (:func:`app.core.fit.enet.elastic_net`), Prune. Each iteration then
moves the survivors' (μ, log σ², θ) by Levenberg–Marquardt (:mod:`app.core.fit.lm`;
``optimizer="l-bfgs-b"``/``"bfgs"`` run scipy's quasi-Newton methods instead),
solves the Elastic Net at the new features and prunes, and optionally
rescales the λ's (``rescale=True``, Algorithm 1 line 12, unstable:
METHOD-NOTES #4). It stops when eq. (1) changes by less than ``tol`` relative.
A fit that ends at its iteration cap, on a non-finite value, on a rejected
step or with every feature pruned says so in ``history_[-1]["stop"]``,
``stop_reason_`` and a :class:`FitWarning` that says what to change.

Design choices (measured, see tests/benchmarks/bench_lsdp.py)
--------------------------------------------------------------
- **Levenberg–Marquardt on (μ, log σ², θ)**: eq. (1) with a fixed support is
  a sum of squares plus a smooth group norm; the Gauss–Newton matrix is cheap
  to form from the features' derivatives and converges in tens of iterations
  where L-BFGS-B needed hundreds of evaluations (each with an inner Elastic
  Net projection). scipy's dense BFGS is O(P³) per iteration here
  (METHOD-NOTES #2); ``optimizer="bfgs"`` runs it (the benchmark's "plain
  pipeline").
- **log σ²**, bounded to σ ∈ [dt/2, 2T] (METHOD-NOTES #3).
- **Single-threaded BLAS** inside ``fit`` (threadpoolctl): the matrices are small.
- **Fixed penalties by default** (``rescale=False``).
- **cLSDP start**: a shared grid three times what one demonstration needs,
  plus a private copy of it for every joint the shared ones explain less than
  a tenth of (switched off for the other
  joints by a centre far before the data, the way a shared coefficient is
  switched off, METHOD-NOTES #8), so mirrored joints (q2 = −q1, whose sum
  cancels) are fitted too.

Default λ's (relative)
----------------------
LSDP: ``lambda1 = 1e-3``, ``lambda2 = 2.7e-6``; cLSDP: ``lambda1 = 2e-3``,
``lambda2 = 3e-6``. On the WAM serves (T ≈ 1 s, q in rad, N = 500) these are
close to the former raw defaults (λ1 = 0.1 / 1.0 raw, λ1_max ≈ 90–490):
λ2 sets where on the residual/acceleration frontier the fit lands, a small
λ1 keeps the group-lasso shrinkage from pushing the fit off it while
pruning what the adaptive start does not need.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.fit.basis import rbf_design
from app.core.fit.engine import State, _cost_of, _feat, _flatten, _grads_beta, _stack  # noqa: F401 (re-exported)
from app.core.estimator import (CLSDP_DEFAULTS, LSDP_DEFAULTS, PARAMS_DOC, BaseLSDP, Callback, FitWarning,
                        is_constant)
from app.core.fit.lm import OFF_CENTRE
from app.core.model.metrics import table1
from app.core.model.primitive import Primitive
from app.core.fit.scaling import canonical_signs, penalties_record
from app.core.fit.threads import one_blas_thread
from app.core.model.validation import array_provenance, check_joint_names, check_trajectory

__all__ = ["LSDP", "CoupledLSDP", "FitWarning", "resample_normalised"]

FloatArray = NDArray[np.float64]


def resample_normalised(grid: FloatArray, t: FloatArray, q: FloatArray) -> FloatArray:
    """Resample a demonstration onto ``grid`` in normalised time (linear interpolation).

    Both time axes are mapped to [0, 1] (first sample → 0, last → 1), so a
    demonstration of another length or duration is stretched onto the grid;
    this is how :class:`CoupledLSDP` puts demonstrations on one grid.

    Parameters
    ----------
    grid : ndarray, shape (M,)
        Target times [s], increasing.
    t : ndarray, shape (N,)
        The demonstration's times [s], strictly increasing.
    q : ndarray, shape (N, n)
        Its joint angles [rad].

    Returns
    -------
    ndarray, shape (M, n)
    """
    u_grid = (grid - grid[0]) / (grid[-1] - grid[0])
    u = (t - t[0]) / (t[-1] - t[0])
    return np.column_stack([np.interp(u_grid, u, q[:, i]) for i in range(q.shape[1])])



class LSDP(BaseLSDP):
    __doc__ = """Learning Sparse Demonstration Primitives (Algorithm 1), one demonstration.
""" + PARAMS_DOC.format(l1=LSDP_DEFAULTS[0], l2=LSDP_DEFAULTS[1]) + """
    Attributes
    ----------
    n_features_ : int
        Surviving features k (the model has k × n parameters).
    centers_, widths_ : ndarray, shape (k,)
        μ [s] and σ² [s²] of the features.
    theta_ : ndarray, shape (k, n)
    intercepts_ : ndarray, shape (n,)
        Per-joint offsets: the fitted unpenalised intercept (``intercept="fit"``)
        or the per-joint mean of q (``"mean"``).
    lambda1_, lambda2_ : float
        The raw eq. (1) penalties used (after rescaling, if any).
    lambda1_relative_, lambda2_relative_, lambda1_max_ : float
        The same as λ1/λ1_max and λ2/T⁴, and λ1_max.
    n_init_ : int
        The start grid's size.
    history_ : list of dict
        One dict per iteration: iteration, cost, residual, relative_residual,
        n_features, seconds, lambda1, lambda2 (raw), stop (None, or why the
        fit ended), steps (iterations of the feature step's optimizer: LM
        steps or L-BFGS-B iterations), samples (the samples that iteration fitted: fewer in the
        coarse phase of a multi-resolution cLSDP fit, whose cost and
        residuals are then on the full data's scale and whose last entry
        says how that phase ended in ``coarse_stop``).
    stop_reason_ : str
        "converged", "max_iter", "stalled", "non-finite", "callback",
        "all features pruned" or "constant data".
    primitive_ : Primitive
    ranking_ : Ranking or None
    """

    def fit(self, t: ArrayLike, q: ArrayLike, callback: Callback | None = None,
            warm_start_from: Any = None, demonstration: dict | None = None) -> "LSDP":
        """Fit to one demonstration.

        Parameters
        ----------
        t : array_like, shape (N,)
            Sample times [s], strictly increasing, N ≥ 2.
        q : array_like, shape (N, n)
            Joint positions (rad, or any unit: the relative λ's are unit-free).
        callback : callable, optional
            Called after every iteration with the ``history_`` dict; returning
            False stops the fit (the model is then the last completed state).
        warm_start_from : Primitive or fitted LSDP, optional
            Start from its centres, widths and θ instead of the grid (used to
            re-fit quickly after a change of λ1/λ2). A model without features
            (every feature pruned) has nothing to start from: the fit starts
            cold (``warm_started_`` is False).
        demonstration : dict, optional
            Provenance stored in ``primitive_.demonstrations`` (keys source,
            recording_id, start, stop, n_samples).

        Returns
        -------
        self
        """
        # The matrices are small: multi-threaded BLAS only adds synchronisation overhead.
        with one_blas_thread():
            return self._fit(t, q, callback, warm_start_from, demonstration)

    def _fit(self, t: ArrayLike, q: ArrayLike, callback: Callback | None,
             warm_start_from: Any, demonstration: dict | None = None) -> "LSDP":
        """Implementation of :meth:`fit`."""
        self._validate_params()
        t, q = check_trajectory(t, q)
        N, n = q.shape
        names = check_joint_names(self.joint_names, n)
        t_start = time.perf_counter()
        mean = q.mean(axis=0)
        Y = q - mean
        constant, q_scale = is_constant(Y, q)
        T = float(t[-1] - t[0])
        center = self.intercept == "fit"
        self.n_init_ = 0
        self.warm_started_ = warm_start_from is not None
        if constant:
            st = State(np.zeros((1, 0)), np.zeros((1, 0)), np.zeros((0, n)))
            stop, lam1, lam2, l1max, history = self._constant_history(t, callback)
        else:
            pb = self._problem(t, Y[None], q_scale)
            perm, l1max = pb["perm"], pb["l1max"]
            inv = np.argsort(perm)
            st0 = self._warm_state(warm_start_from, n, n, False, float(t[0]), T, q_scale)
            if st0 is not None:
                st0 = State(st0.C, st0.S, st0.theta[:, perm])
                warm = True
                self.warm_started_ = True
            else:
                st0, self.n_init_ = self._start_state(pb["u"], pb["Ybn"], pb["l1n"], pb["l2n"], 1, n)
                warm = False
                self.warm_started_ = False
            st_n, history, lam1, lam2, stop = self._solve(pb, q_scale, st0, warm, callback)
            # back to the user's units and joint order: μ = t0 + T u, σ² = T² s, θ = ‖Y‖ θ̂
            st = State(t[0] + T * st_n.C, T * T * st_n.S, q_scale * st_n.theta[:, inv])
        self.state_ = st
        self.history_ = history
        # intercept = mean(q) − mean_t(Ψ)θ  (the exact unpenalised intercept)
        if center and st.C.shape[1]:
            mean = mean - rbf_design(t, st.C[0], st.S[0]).mean(axis=0) @ st.theta
        self.intercepts_ = mean
        self.centers_ = st.C[0].copy()
        self.widths_ = st.S[0].copy()
        self.theta_ = st.theta.copy()
        self.n_features_ = int(st.C.shape[1])
        self._set_lambdas(lam1, lam2, l1max, T)
        self.lambda1_max_ = l1max
        pen = penalties_record(self.penalty, self.lambda1_relative_, self.lambda2_relative_, l1max, T)
        psi, pdd = _feat(t, st.C, st.S, center)
        self.ranking_ = self._ranking(*_flatten(psi, pdd), Y, self.lambda1_, self.lambda2_)
        cost, _, _ = _cost_of(Y[None] - psi @ st.theta, pdd @ st.theta, st.theta, self.lambda1_, self.lambda2_)
        self.fit_seconds_ = time.perf_counter() - t_start
        k = self.n_features_
        notes = [] if not self.rescale else ["penalties rescaled during the fit (rescale=True)"]
        if stop not in ("converged", "callback"):
            notes.append(f"fit ended: {stop}")
        prim = Primitive(
            method="lsdp", joint_names=names, t_start=float(t[0]), t_end=float(t[-1]),
            lambda1=self.lambda1_, lambda2=self.lambda2_,
            centers=np.tile(self.centers_, (n, 1)), widths=np.tile(self.widths_, (n, 1)),
            theta=self.theta_, intercepts=mean[:, None], coupling="joint",
            ranking=None if self.ranking_ is None else self.ranking_.to_dict(),
            demonstrations=[dict(demonstration) if demonstration is not None else array_provenance(N)],
            notes=notes,
        )
        _set_penalties(prim, pen)
        m = table1(prim, t, q)  # the Table-1 norms, as for every other estimator
        self.primitive_ = replace(prim, metrics={
            "n_parameters": k * n, "n_features": k, "residual_norm": m["residual_norm"],
            "relative_residual": m["residual_norm"] / q_scale if q_scale > 0 else 0.0,
            "velocity_norm": m["velocity_norm"], "acceleration_norm": m["acceleration_norm"],
            "cost": cost, "n_iterations": len(history), "fit_seconds": self.fit_seconds_,
            "stop": stop})
        self._finish(stop, history, pen, constant)
        return self

    def predict(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """q̂ (``derivative=0``), q̇ or q̈ at times ``t``; shape (N, n)."""
        self._check_fitted()
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t must be 1-D, got shape {t.shape}")
        out = rbf_design(t, self.centers_, self.widths_, derivative) @ self.theta_
        if derivative == 0:
            out = out + self.intercepts_
        return out


def _set_penalties(prim: Primitive, pen: dict) -> None:
    """Record which λ's were given in the model file's ``penalties``."""
    prim.penalties = pen


class CoupledLSDP(BaseLSDP):
    __doc__ = """Coupled LSDP (Algorithm 2): d demonstrations, θ shared by all joints.

    Same parameters as :class:`LSDP` (default λ's {l1:g}, {l2:g} relative;
    ``optimizer="l-bfgs-b"``, ``theta_step="joint"``, ``precondition=True``,
    ``prune=False``: the removal pass costs about 2.5× the CPU time here), plus
    ``private_start``. Every joint i has its own centres and widths for
    each of the p features; θ (p × d) has one column per demonstration, and
    the parameter count p is independent of the number of joints.

    align_signs : bool, default True
        Fit every joint with a canonical sign (:func:`app.core.fit.scaling.canonical_signs`:
        the sign of its loading on the joints' first principal component) and
        keep the signs in the model (``signs_``, the model file's ``signs``):
        q_i = signs[i] · Σ_k θ_k ψ_ik + c_i. θ is shared by the joints and the
        Gaussians are positive, so without it a joint whose sign is flipped
        cannot take −θ and the fit changes; with it, flipping a joint changes
        nothing (λ1_max too is computed on the aligned data). ``False`` fits
        the paper's model (all signs +1).
    private_start : bool, default True
        Give every joint that the shared start explains less than a tenth of a
        private grid (sized for that joint), so that joints that cancel
        (q2 = −q1) are fitted too (:func:`app.core.fit.start.clsdp_start`).
    multires : bool, default True
        Multi-resolution fit: a cold fit runs first on every s-th sample
        (about 100 samples, at least 3 per feature of the shared start grid;
        :func:`app.core.estimator.coarse_indices`; λ1 scaled by the sample
        ratio so that the coarse problem approximates the same eq. (1)),
        then at full resolution from that result with Levenberg–Marquardt,
        whose steps stop once one lowers eq. (1) by less than ``tol``
        relative (lower ``tol`` to go on: past it, LM mostly moves weak
        features, for a fraction of a per cent of eq. (1)).
        About 3× faster than ``multires=False`` on the WAM serves (2.2 s
        against 6.8 s CPU, ``bench_lsdp.py``) at a 1.3 % lower eq. (1) cost;
        ``history_`` entries say which phase they belong to (``"samples"``).
        A warm start fits at full resolution only, with Levenberg–Marquardt;
        short demonstrations (s < 2) too. No effect with ``rescale=True``.

    Attributes
    ----------
    n_features_ : int
        p, the rows of θ (the parameter count of the paper's Table 1).
    centers_, widths_ : ndarray, shape (n, p)
        A centre far before the data (1000 durations) switches that feature
        off for that joint.
    theta_ : ndarray, shape (p, d)
    signs_ : ndarray, shape (n,)
        Each joint's sign (+1 or −1) in the model (all +1 with ``align_signs=False``).
    intercepts_ : ndarray, shape (n, d)
    t_ : ndarray, shape (N,)
        The common time grid the demonstrations were fitted on.
    resampled_ : bool
        Whether the demonstrations had to be resampled to one grid.
    history_, stop_reason_, primitive_, ranking_, lambda1_ … : as for :class:`LSDP`.
    """.format(l1=CLSDP_DEFAULTS[0], l2=CLSDP_DEFAULTS[1])

    _defaults = CLSDP_DEFAULTS
    _method = "clsdp"

    def __init__(self, lambda1: float | None = None, lambda2: float | None = None, *,
                 align_signs: bool = True, private_start: bool = True, multires: bool = True,
                 **kwargs: Any) -> None:
        self.align_signs = align_signs
        self.private_start = private_start
        self.multires = multires
        # L-BFGS-B on (μ, log σ², θ) jointly, preconditioned: from the shared start its long
        # line-search steps switch shared coefficients off per joint, where LM's trust region
        # stalls in a poor local minimum (measured on the serves: eq. (1) 8.4 against 42)
        kwargs.setdefault("optimizer", "l-bfgs-b")
        kwargs.setdefault("theta_step", "joint")
        kwargs.setdefault("precondition", True)
        # the removal pass before a stop (prune=True) costs cLSDP's full-resolution LM re-fits:
        # 0.7 → 1.8 s CPU on the five serves for 27 → 26 features at +0.04 % eq. (1), so it is
        # asked for, not the default (LSDP's own fits, small, gain sparsity at little cost)
        kwargs.setdefault("prune", False)
        super().__init__(lambda1, lambda2, **kwargs)

    @staticmethod
    def _common_grid(t: Any, qs: Sequence[ArrayLike]) -> tuple[FloatArray, list[FloatArray], list[str], list[int]]:
        if isinstance(qs, np.ndarray) and qs.ndim == 2:
            raise ValueError("CoupledLSDP.fit expects a list of demonstrations [q1, q2, ...], "
                             "each (N_j, n); got one 2-D array")
        qs = list(qs)
        if len(qs) == 0:
            raise ValueError("CoupledLSDP.fit needs at least one demonstration")
        per_demo_t = isinstance(t, (list, tuple))
        if per_demo_t:
            ts = list(t)
            if len(ts) != len(qs):
                raise ValueError(f"got {len(ts)} time arrays for {len(qs)} demonstrations")
        else:
            ts = [t] * len(qs)
        pairs = [check_trajectory(tj, qj, name=f"q[{j}]", t_name=f"t[{j}]" if per_demo_t else "t")
                 for j, (tj, qj) in enumerate(zip(ts, qs))]
        n = pairs[0][1].shape[1]
        for j, (_, qj) in enumerate(pairs):
            if qj.shape[1] != n:
                raise ValueError(f"q[{j}] has {qj.shape[1]} joints, q[0] has {n}")
        lengths = [p[1].shape[0] for p in pairs]
        ref = int(np.argmax(lengths))
        t_ref = pairs[ref][0] - pairs[ref][0][0]
        same = all(p[0].shape == t_ref.shape and np.allclose(p[0] - p[0][0], t_ref) for p in pairs)
        notes: list[str] = []
        if same:
            return t_ref + pairs[ref][0][0], [p[1] for p in pairs], notes, lengths
        out = [resample_normalised(t_ref, tj, qj) for tj, qj in pairs]
        notes.append(
            f"demonstrations resampled to {t_ref.size} samples on [0, {t_ref[-1]:.6g}] s "
            f"(time-normalised, linear interpolation; original lengths {lengths})")
        return t_ref, out, notes, lengths

    def fit(self, t: Any, qs: Sequence[ArrayLike], callback: Callback | None = None,
            warm_start_from: Any = None, demonstrations: list[dict] | None = None) -> "CoupledLSDP":
        """Fit d demonstrations jointly.

        Parameters
        ----------
        t : array_like (N,) or list of arrays (N_j,)
            One time axis for all demonstrations, or one per demonstration [s].
            Demonstrations of different lengths/durations are resampled (in
            normalised time) to the grid of the longest one; ``primitive_.notes``
            says so.
        qs : list of array_like, each (N_j, n)
            Joint positions.
        callback, warm_start_from
            As for :meth:`LSDP.fit`.
        demonstrations : list of dict, optional
            Provenance per demonstration for ``primitive_.demonstrations``.

        Returns
        -------
        self
        """
        with one_blas_thread():
            return self._fit(t, qs, callback, warm_start_from, demonstrations)

    def _fit(self, t: Any, qs: Sequence[ArrayLike], callback: Callback | None,
             warm_start_from: Any, demonstrations: list[dict] | None = None) -> "CoupledLSDP":
        """Implementation of :meth:`fit`."""
        self._validate_params()
        tg, Q, notes, lengths = self._common_grid(t, qs)
        d = len(Q)
        if demonstrations is not None and len(demonstrations) != d:
            raise ValueError(f"demonstrations has {len(demonstrations)} entries for {d} demonstrations")
        N, n = Q[0].shape
        names = check_joint_names(self.joint_names, n)
        t_start = time.perf_counter()
        Qa = np.stack(Q, axis=2)                     # (N, n, d)
        means = Qa.mean(axis=0)                      # (n, d)
        Yb = np.transpose(Qa - means[None], (1, 0, 2)).copy()   # (n, N, d)
        signs = canonical_signs(Yb) if self.align_signs else np.ones(n)
        Yb *= signs[:, None, None]                   # the aligned data every step below fits
        constant, q_scale = is_constant(Yb, Qa)
        T = float(tg[-1] - tg[0])
        center = self.intercept == "fit"
        self.n_init_ = 0
        self.warm_started_ = warm_start_from is not None
        if constant:
            st = State(np.zeros((n, 0)), np.zeros((n, 0)), np.zeros((0, d)))
            stop, lam1, lam2, l1max, history = self._constant_history(tg, callback)
        else:
            pb = self._problem(tg, Yb, q_scale)
            perm, l1max = pb["perm"], pb["l1max"]
            inv = np.argsort(perm)
            st0 = self._warm_state(warm_start_from, n, d, True, float(tg[0]), T, q_scale)
            if st0 is not None:
                st0 = State(st0.C[perm], st0.S[perm], st0.theta)
                warm = True
                self.warm_started_ = True
            else:
                st0, self.n_init_ = self._start_state(pb["u"], pb["Ybn"], pb["l1n"], pb["l2n"], n, d)
                warm = False
                self.warm_started_ = False
            st_n, history, lam1, lam2, stop = self._solve(pb, q_scale, st0, warm, callback)
            Cn, Sn = st_n.C[inv], st_n.S[inv]
            C = np.where(Cn < 0.5 * OFF_CENTRE, tg[0] + T * OFF_CENTRE, tg[0] + T * Cn)
            st = State(C, T * T * Sn, q_scale * st_n.theta)
        self.state_ = st
        self.history_ = history
        self.t_ = tg
        self.resampled_ = bool(notes)
        if center and st.C.shape[1]:
            # (n, p) mean over time of each joint's features, times θ (p, d)
            means = means - signs[:, None] * (rbf_design(tg, st.C, st.S).mean(axis=1) @ st.theta)
        self.intercepts_ = means
        self.signs_ = signs
        self.centers_ = st.C.copy()
        self.widths_ = st.S.copy()
        self.theta_ = st.theta.copy()
        self.n_features_ = int(st.C.shape[1])
        self._set_lambdas(lam1, lam2, l1max, T)
        self.lambda1_max_ = l1max
        pen = penalties_record(self.penalty, self.lambda1_relative_, self.lambda2_relative_, l1max, T)
        psi, pdd = _feat(tg, st.C, st.S, center)
        self.ranking_ = self._ranking(*_flatten(psi, pdd), Yb.reshape(n * N, d), self.lambda1_, self.lambda2_)
        cost, _, _ = _cost_of(Yb - psi @ st.theta, pdd @ st.theta, st.theta, self.lambda1_, self.lambda2_)
        self.fit_seconds_ = time.perf_counter() - t_start
        if self.rescale:
            notes.append("penalties rescaled during the fit (rescale=True)")
        if stop not in ("converged", "callback"):
            notes.append(f"fit ended: {stop}")
        prim = Primitive(
            method="clsdp", joint_names=names, t_start=float(tg[0]), t_end=float(tg[-1]),
            lambda1=self.lambda1_, lambda2=self.lambda2_, centers=self.centers_, widths=self.widths_,
            theta=self.theta_, intercepts=means, coupling="demo",
            signs=signs.copy() if self.align_signs else None,
            ranking=None if self.ranking_ is None else self.ranking_.to_dict(),
            demonstrations=[dict(p) for p in demonstrations] if demonstrations is not None else
            [array_provenance(L) for L in lengths],
            notes=notes,
        )
        _set_penalties(prim, pen)
        # the Table-1 norms per demonstration (on the common grid), as for every other estimator
        per = [table1(prim, tg, Q[j], demo=j) for j in range(d)]
        res_d, vel_d, acc_d = ([m[key] for m in per]
                               for key in ("residual_norm", "velocity_norm", "acceleration_norm"))
        self.primitive_ = replace(prim, metrics={
            "n_parameters": self.n_features_, "n_features": self.n_features_,
            "residual_norm": float(np.mean(res_d)), "velocity_norm": float(np.mean(vel_d)),
            "acceleration_norm": float(np.mean(acc_d)), "residual_norm_per_demo": res_d,
            "velocity_norm_per_demo": vel_d, "acceleration_norm_per_demo": acc_d,
            "relative_residual": float(np.sqrt(np.sum(np.square(res_d)))) / q_scale if q_scale > 0 else 0.0,
            "cost": cost, "n_iterations": len(history), "fit_seconds": self.fit_seconds_,
            "stop": stop})
        self._finish(stop, history, pen, constant)
        return self

    def predict(self, t: ArrayLike, demo: int = 0, derivative: int = 0) -> FloatArray:
        """Demonstration ``demo``'s q̂ (or q̇, q̈) at times ``t``; shape (N, n)."""
        self._check_fitted()
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t must be 1-D, got shape {t.shape}")
        d = self.theta_.shape[1]
        if not (0 <= int(demo) < d):
            raise ValueError(f"demo must be in 0..{d - 1}, got {demo}")
        blocks = rbf_design(t, self.centers_, self.widths_, derivative)   # (n, N, p)
        out = (blocks @ self.theta_[:, int(demo)]).T * self.signs_         # (N, n)
        if derivative == 0:
            out = out + self.intercepts_[:, int(demo)]
        return out

