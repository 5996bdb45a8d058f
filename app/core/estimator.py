"""Shared options and machinery of :class:`~app.core.lsdp.LSDP` and :class:`~app.core.lsdp.CoupledLSDP`.

The constructor (scikit-learn conventions: arguments stored as given), the
validation of the options, the normalised problem (:mod:`app.core.fit.scaling`),
the start (:mod:`app.core.fit.start`), warm starts and the FitWarnings that say
how a fit ended.
"""

from __future__ import annotations

import warnings
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from app.core.fit.engine import Engine, State
from app.core.fit.lm import OFF_CENTRE
from app.core.rank.ranking import Ranking, regularisation_path
from app.core.fit.scaling import canonical_order, check_penalty_mode, normalised, normalised_lambda1_max
from app.core.fit.start import clsdp_start, lsdp_start

__all__ = ["FitWarning", "LSDP_DEFAULTS", "CLSDP_DEFAULTS", "BaseLSDP", "PARAMS_DOC", "is_constant",
           "RELATIVE_LAMBDA1_EMPTY"]

FloatArray = NDArray[np.float64]
Callback = Callable[[dict], Any]


#: The relative λ1 (λ1 / λ1_max) at and above which a fit from the cold start has no
#: feature: λ1_max is the λ1 at which every candidate start feature's optimality
#: condition holds at θ = 0 (:func:`app.core.fit.scaling.normalised_lambda1_max`), so
#: the first Elastic Net already prunes them all. Raw λ1: ``RELATIVE_LAMBDA1_EMPTY × λ1_max_``.
RELATIVE_LAMBDA1_EMPTY = 1.0

#: Default relative penalties (λ1/λ1_max, λ2/T⁴) per estimator.
LSDP_DEFAULTS = (1e-3, 2.7e-6)
CLSDP_DEFAULTS = (2e-3, 3e-6)


#: A multi-resolution fit's coarse phase has about this many samples …
COARSE_SAMPLES = 100
#: … and at least this many per start feature.
COARSE_PER_FEATURE = 3


def coarse_indices(n_samples: int, n_features: int) -> NDArray[np.int_] | None:
    """Sample indices of a multi-resolution fit's coarse phase, or None for none.

    Every s-th sample (s ≥ 2, the first and the last kept, spacing s or s − 1)
    with s = ⌊N / max(COARSE_SAMPLES, COARSE_PER_FEATURE · k)⌋ for N samples
    and a start of k features: a start feature spans several coarse samples,
    so the coarse problem has the fine one's minimiser to within a sample
    spacing. None when s < 2 (too few samples to gain).
    """
    s = n_samples // max(COARSE_SAMPLES, COARSE_PER_FEATURE * max(int(n_features), 1))
    if s < 2:
        return None
    n_c = (n_samples - 1) // s + 1
    return np.unique(np.round(np.linspace(0, n_samples - 1, n_c)).astype(int))


def _full_scale(h: dict, lambda1: float) -> dict:
    """A coarse phase's history entry in full-resolution terms (in place).

    Cost and residual are on the full-resolution scale already (the coarse
    data is renormalised); λ1 is the full problem's, and the fit goes on
    (``stop`` None; how the phase ended is kept as ``coarse_stop``).
    """
    h["lambda1"] = lambda1
    if h.get("stop") is not None:
        h["coarse_stop"] = h["stop"]
    h["stop"] = None
    return h


class FitWarning(UserWarning):
    """A fit ended in a way the user should know about (cap, non-finite value, no features)."""


# --------------------------------------------------------------------------- validation
def _check_lambdas(lambda1: float, lambda2: float, tol: float, max_iter: int) -> None:
    for name, v in (("lambda1", lambda1), ("lambda2", lambda2)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter!r}")


_ADVICE = {
    "max_iter": "raise max_iter (or tol), or re-fit warm-started from this model (warm_start_from=...)",
    "stalled": "the feature step found no lower cost; try another start (init_jitter, random_state) "
               "or optimizer='lm'",
    "non-finite": "the last finite state is kept; check the data for extreme values or lower the λ's",
}


def _warn_stop(name: str, stop: str, history: list[dict], tol: float, max_iter: int,
               cap_name: str = "max_iter") -> None:
    """A FitWarning for a fit that did not converge (what happened and what to change).

    ``cap_name`` names the cap that ended the fit: ``"max_iter"``, or
    ``"warm_max_iter"`` for a warm-started re-fit capped below max_iter.
    """
    if stop in ("converged", "callback", "all features pruned"):
        return
    if stop == "max_iter":
        change = ""
        if len(history) >= 2:
            a, b = history[-2]["cost"], history[-1]["cost"]
            change = f" (last relative change of eq. (1) {abs(a - b) / max(abs(a), 1e-300):.2g} > tol={tol:g})"
        advice = _ADVICE["max_iter"] if cap_name == "max_iter" else (
            "a capped warm re-fit (e.g. a preview while a slider moves); re-fit without "
            "warm_max_iter to converge")
        msg = f"{name} stopped at {cap_name}={max_iter} before converging{change}; {advice}"
    else:
        msg = f"{name} stopped early ({stop}); {_ADVICE.get(stop, '')}"
    warnings.warn(msg, FitWarning, stacklevel=4)



# --------------------------------------------------------------------------- estimators
class BaseLSDP:
    """Shared options and helpers of :class:`LSDP` and :class:`CoupledLSDP`."""

    _defaults = LSDP_DEFAULTS
    _method = "lsdp"
    #: Multi-resolution fit (:meth:`_solve`); CoupledLSDP's ``multires`` option.
    multires = False

    def __init__(
        self,
        lambda1: float | None = None,
        lambda2: float | None = None,
        *,
        penalty: str = "relative",
        tol: float = 1e-4,
        max_iter: int = 30,
        rescale: bool = False,
        init: str = "grid",
        n_init: int | None = None,
        init_slack: float = 0.05,
        init_width_factor: float = 1.5,
        init_jitter: float = 0.0,
        optimizer: str = "lm",
        theta_step: str = "varpro",
        beta_max_iter: int | None = 100,
        warm_max_iter: int | None = None,
        precondition: bool = False,
        beta_ftol: float = 1e-9,
        enet_max_iter: int = 2000,
        enet_tol: float = 1e-7,
        compute_ranking: bool = True,
        prune: bool = True,
        intercept: str = "fit",
        random_state: int | np.random.Generator | None = None,
        joint_names: Sequence[str] | None = None,
    ) -> None:
        self.lambda1 = self._defaults[0] if lambda1 is None else lambda1
        self.lambda2 = self._defaults[1] if lambda2 is None else lambda2
        self.penalty = penalty
        self.tol = tol
        self.max_iter = max_iter
        self.rescale = rescale
        self.init = init
        self.n_init = n_init
        self.init_slack = init_slack
        self.init_width_factor = init_width_factor
        self.init_jitter = init_jitter
        self.optimizer = optimizer
        self.theta_step = theta_step
        self.beta_max_iter = beta_max_iter
        self.warm_max_iter = warm_max_iter
        self.precondition = precondition
        self.beta_ftol = beta_ftol
        self.enet_max_iter = enet_max_iter
        self.enet_tol = enet_tol
        self.compute_ranking = compute_ranking
        self.prune = prune
        self.intercept = intercept
        self.random_state = random_state
        self.joint_names = joint_names

    # ------------------------------------------------------------------ helpers
    def _validate_params(self) -> None:
        _check_lambdas(float(self.lambda1), float(self.lambda2), float(self.tol), int(self.max_iter))
        check_penalty_mode(self.penalty)
        if self.intercept not in ("fit", "mean"):
            raise ValueError(f"intercept must be 'fit' or 'mean', got {self.intercept!r}")
        if self.init not in ("grid", "per-sample"):
            raise ValueError(f"init must be 'grid' or 'per-sample', got {self.init!r}")
        if self.n_init is not None and int(self.n_init) < 1:
            raise ValueError(f"n_init must be >= 1 or None (adaptive), got {self.n_init!r}")
        if not self.init_width_factor > 0:
            raise ValueError(f"init_width_factor must be > 0, got {self.init_width_factor!r}")
        if not (np.isfinite(self.init_slack) and self.init_slack >= 0):
            raise ValueError(f"init_slack must be >= 0, got {self.init_slack!r}")
        if self.theta_step not in ("varpro", "joint", "fixed"):
            raise ValueError(f"theta_step must be 'varpro', 'joint' or 'fixed', got {self.theta_step!r}")
        if str(self.optimizer).lower() not in ("lm", "l-bfgs-b", "bfgs"):
            raise ValueError(f"optimizer must be 'lm', 'l-bfgs-b' or 'bfgs', got {self.optimizer!r}")

    def _problem(self, t: FloatArray, Yb: FloatArray, q_scale: float) -> dict[str, Any]:
        """The fit's problem in normalised units.

        ``Yb`` (B, N, m): centred data, blocks × samples × columns (LSDP:
        (1, N, n), the joints are columns; cLSDP: (n, N, d), the joints are
        blocks). Returns u (N,), Ybn (normalised, quantised, joints in their
        canonical order :func:`~app.core.fit.scaling.canonical_order`), ``perm``
        (internal joint j is the user's joint ``perm[j]``), the normalised
        λ's ``l1n``, ``l2n`` and ``l1max`` [raw].
        """
        T = float(t[-1] - t[0])
        u, Ybn = normalised(t, Yb / q_scale)
        if self._method == "clsdp":
            perm = canonical_order(Ybn)
            Ybn = Ybn[perm]
            l1max_n = normalised_lambda1_max(u, Ybn.transpose(2, 1, 0), "clsdp", self.intercept)
        else:
            perm = canonical_order(Ybn[0])
            Ybn = Ybn[:, :, perm]
            l1max_n = normalised_lambda1_max(u, Ybn, "lsdp", self.intercept)
        if self.penalty == "relative":
            l1n, l2n = float(self.lambda1) * l1max_n, float(self.lambda2)
        else:
            l1n, l2n = float(self.lambda1) / q_scale, float(self.lambda2) / T ** 4
        return {"u": u, "Ybn": Ybn, "perm": perm, "l1n": l1n, "l2n": l2n, "l1max": l1max_n * q_scale,
                "T": T}

    def _set_lambdas(self, lam1: float, lam2: float, l1max: float, T: float) -> None:
        """``lambda1_``, ``lambda2_`` (raw) and their relative values; the given ones exactly."""
        self.lambda1_max_ = l1max
        r1 = lam1 / l1max if l1max > 0 else 0.0
        r2 = lam2 / T ** 4
        if not self.rescale and l1max > 0:  # no rescaling: the side the user gave is exact
            if self.penalty == "relative":
                r1, r2 = float(self.lambda1), float(self.lambda2)
            else:
                lam1, lam2 = float(self.lambda1), float(self.lambda2)
        self.lambda1_, self.lambda2_ = lam1, lam2
        self.lambda1_relative_, self.lambda2_relative_ = r1, r2

    def _given_penalties(self, t: FloatArray) -> tuple[float, float]:
        """Raw λ's when nothing can be scaled (constant data): relative λ1 → 0 (λ1_max = 0)."""
        T = float(t[-1] - t[0])
        if self.penalty == "relative":
            return 0.0, float(self.lambda2) * T ** 4
        return float(self.lambda1), float(self.lambda2)

    def _constant_history(self, t: FloatArray, callback: Callback | None
                          ) -> tuple[str, float, float, float, list[dict]]:
        """The fit of constant data: (stop, raw λ1, λ2, λ1_max = 0, its one history entry),
        the entry also sent to ``callback``."""
        lam1, lam2 = self._given_penalties(t)
        stop = "constant data"
        h = {"iteration": 1, "cost": 0.0, "residual": 0.0, "relative_residual": 0.0,
             "n_features": 0, "seconds": 0.0, "lambda1": lam1, "lambda2": lam2, "stop": stop,
             "steps": 0}
        if callback is not None:
            callback(dict(h))
        return stop, lam1, lam2, 0.0, [h]

    def _jitter(self, C: FloatArray, spacing: float) -> FloatArray:
        if self.init_jitter <= 0:
            return C
        rng = np.random.default_rng(self.random_state)
        on = C > 0.5 * OFF_CENTRE
        return np.where(on, C + rng.uniform(-1, 1, C.shape) * self.init_jitter * spacing, C)

    def _solve(self, pb: dict[str, Any], q_scale: float, st0: Any, warm: bool,
               callback: Callback | None) -> tuple[State, list[dict], float, float, str]:
        """Run the engine on the normalised problem; returns the normalised state and raw λ's.

        A cold multi-resolution fit (``multires``, cLSDP) runs first on a
        subsample (:func:`coarse_indices`) and then at full resolution from
        its result; the history holds both phases (``"samples"`` says which).
        With ``multires`` the full-resolution phase (also of a warm start)
        uses Levenberg–Marquardt.
        """
        T = pb["T"]
        u, Ybn, l1n, l2n = pb["u"], pb["Ybn"], pb["l1n"], pb["l2n"]
        history: list[dict] = []
        multires = bool(self.multires) and not self.rescale
        # the shared start grid (the densest: private grids are never denser) sets the resolution
        idx = coarse_indices(u.size, self.n_init_) if multires and not warm else None
        # at full resolution from a near-optimal start (a warm start or the coarse phase's
        # result) Levenberg–Marquardt needs a few steps where L-BFGS-B needs hundreds; from a
        # cold start it stalls (a shared coefficient is not switched off per joint)
        fine_optimizer = "lm" if multires and (warm or idx is not None) else None
        # … and it stops once a step lowers eq. (1) by less than tol relative, the outer stop
        # rule's tolerance: past that, LM creeps along the flat directions of weak features
        # (small ‖θ_j‖) for a fraction of a per cent at many times the fit's time
        fine_ftol = max(float(self.beta_ftol), float(self.tol)) if fine_optimizer else None
        if idx is not None:
            # the coarse problem, renormalised to ‖Y‖_F = 1 as the engine expects: with the
            # sums over samples r = N/N_c times smaller, Y·√r, θ·√r and λ1/√r give the same
            # minimiser as the full problem (to within the coarse sampling of Ψ)
            ratio = u.size / idx.size
            g = float(np.sqrt(ratio))
            Yc = Ybn[:, idx]
            Yc = Yc - Yc.mean(axis=1, keepdims=True)   # centred again: the engine needs it
            coarse = Engine(self, u[idx], Yc * g, units=(q_scale, T), prune=False)
            relay = None if callback is None else (
                lambda h: callback(_full_scale(dict(h), l1n * q_scale)))
            st0 = State(st0.C, st0.S, st0.theta * g)
            st0, history, _, _, stop = coarse.run(st0, relay, False, l1n / g, l2n)
            st0 = State(st0.C, st0.S, st0.theta / g)
            for h in history:
                _full_scale(h, l1n * q_scale)
            if stop == "callback" or st0.C.shape[1] == 0:
                return st0, history, l1n * q_scale, l2n * T ** 4, stop
            warm = True
        eng = Engine(self, u, Ybn, units=(q_scale, T), optimizer=fine_optimizer, ftol=fine_ftol)
        it0 = len(history)
        s0 = history[-1]["seconds"] if history else 0.0

        def renumber(h: dict) -> dict:
            h["iteration"] += it0
            h["seconds"] += s0
            return h

        cb = None if callback is None else (lambda h: callback(renumber(h)))
        st, more, l1n, l2n, stop = eng.run(st0, cb, warm, l1n, l2n)
        return st, history + [renumber(h) for h in more], l1n * q_scale, l2n * T ** 4, stop

    def _finish(self, stop: str, history: list[dict], penalties: dict, constant: bool) -> None:
        self.stop_reason_ = stop
        name = type(self).__name__
        if constant:
            warnings.warn(f"{name}: the data is constant (no joint moves); the primitive is that "
                          "constant, with no features", FitWarning, stacklevel=4)
        elif stop == "all features pruned" or self.n_features_ == 0:
            warnings.warn(
                f"{name}: every feature was pruned (λ1 = {self.lambda1_:.4g} raw, "
                f"{penalties['lambda1_relative']:.4g} × λ1_max = {penalties['lambda1_max']:.4g}); the "
                "primitive is constant. Lower lambda1 (relative λ1 < 1 keeps at least one feature)",
                FitWarning, stacklevel=4)
        else:
            cap, cap_name = int(self.max_iter), "max_iter"
            if (getattr(self, "warm_started_", False) and self.warm_max_iter is not None
                    and int(self.warm_max_iter) < cap):
                cap, cap_name = int(self.warm_max_iter), "warm_max_iter"
            _warn_stop(name, stop, history, float(self.tol), cap, cap_name)

    def _ranking(self, X: FloatArray, Xdd: FloatArray, Y: FloatArray, lambda1: float,
                 lambda2: float) -> Ranking | None:
        """Regularisation-path ranking of the final features (None if disabled or k = 0)."""
        if not self.compute_ranking or X.shape[1] == 0:
            return None
        return regularisation_path(X, Xdd, Y, lambda1=lambda1, lambda2=lambda2)

    def _check_fitted(self) -> None:
        if not hasattr(self, "state_"):
            raise ValueError(f"this {type(self).__name__} is not fitted yet; call fit(t, q) first")

    def _warm_state(self, warm_start_from: Any, n: int, m: int, coupled: bool, t0: float,
                    T: float, q_scale: float) -> State | None:
        """The start from a fitted model or Primitive, in normalised units.

        None when there is none: no ``warm_start_from``, or a model without
        features (every feature pruned, or constant data), which leaves
        nothing to start from, so the fit starts cold. A model for other
        data (joints, demonstrations) is refused even when it is empty.
        """
        if warm_start_from is None:
            return None
        src = getattr(warm_start_from, "primitive_", warm_start_from)
        try:
            C = np.asarray(src.centers, float)
            S = np.asarray(src.widths, float)
            theta = np.asarray(src.theta, float)
        except AttributeError as exc:
            raise ValueError("warm_start_from must be a Primitive or a fitted LSDP/CoupledLSDP") from exc
        if C.ndim != 2 or C.shape[0] != n:
            raise ValueError(f"warm_start_from has centres for {C.shape[0] if C.ndim == 2 else '?'} "
                             f"joints, the data has {n}")
        if theta.shape != (C.shape[1], m):
            raise ValueError(f"warm_start_from has theta of shape {theta.shape}, expected "
                             f"({C.shape[1]}, {m}) for these data")
        if C.shape[1] == 0:
            return None
        if not coupled:
            C, S = C[:1], S[:1]
        Cn = (C - t0) / T
        Cn = np.where(Cn < 0.5 * OFF_CENTRE, OFF_CENTRE, Cn)
        return State(Cn, S / T ** 2, theta / q_scale)

    def _start_state(self, u: FloatArray, Yn: FloatArray, l1n: float, l2n: float, n_blocks: int, m: int
                     ) -> tuple[State, int]:
        """Cold start in normalised units: per-sample, or the (adaptive) grid."""
        center = self.intercept == "fit"
        if self.init == "per-sample":
            du = float(np.median(np.diff(u)))
            c = u.copy()
            s = np.full(c.shape, (10.0 * du * self.init_width_factor) ** 2)
            C, S, k = np.tile(c, (n_blocks, 1)), np.tile(s, (n_blocks, 1)), c.size
        elif self._method == "clsdp":
            C, S, k = clsdp_start(u, Yn, l1n, l2n, center, float(self.init_slack), self.n_init,
                                  float(self.init_width_factor), private=bool(self.private_start))
        else:
            c, s, k = lsdp_start(u, Yn[0], l1n, l2n, center, float(self.init_slack), self.n_init,
                                 float(self.init_width_factor))
            C, S = c[None], s[None]
        C = self._jitter(C, 1.0 / max(k - 1, 1))
        return State(C, S, np.zeros((C.shape[1], m))), k


def is_constant(Y: FloatArray, q: FloatArray) -> tuple[bool, float]:
    """(data constant?, ‖Y‖_F) for centred data Y of q."""
    scale = float(np.sqrt(np.sum(Y * Y)))
    return scale <= 1e-12 * max(float(np.sqrt(np.sum(q * q))), 1e-300), scale


PARAMS_DOC = """
    Parameters
    ----------
    lambda1 : float, optional
        Group-sparsity penalty. With ``penalty="relative"`` (default) the
        fraction of λ1_max (0 ≤ λ1 < 1 keeps at least one feature; default
        {l1:g}); with ``penalty="raw"`` eq. (1)'s λ1 [units of q × samples].
    lambda2 : float, optional
        Acceleration penalty. Relative: λ2 / T⁴ (T = duration [s]; default
        {l2:g}); raw: eq. (1)'s λ2 [s⁴].
    penalty : {{"relative", "raw"}}, default "relative"
        Which λ's are given (module docstring; :mod:`app.core.fit.scaling`).
    tol : float, default 1e-4
        Stop when eq. (1) changes by less than ``tol`` relative.
    max_iter : int, default 30
        Maximum number of outer iterations (reaching it is warned about).
    rescale : bool, default False
        Algorithm 1 line 12: λ_i ← λ_i r_k²/r_{{k−1}}² (unstable, METHOD-NOTES #4).
    init : {{"grid", "per-sample"}}, default "grid"
        Over-parameterised start: a uniform grid, or one centre per sample.
    n_init : int or None, default None
        Grid size; None adapts it to the movement (:mod:`app.core.fit.start`).
    init_slack : float, default 0.05
        The adaptive grid grows until its ridge cost at λ2 is within
        (1 + slack) of the densest candidate grid's.
    init_width_factor : float, default 1.5
        Initial σ = factor × grid spacing (for "per-sample": × 10 spacings).
    init_jitter : float, default 0.0
        Uniform perturbation of the initial centres (fraction of the spacing),
        drawn from ``random_state``.
    optimizer : {{"lm", "l-bfgs-b", "bfgs"}}, default "lm"
        Feature step: Levenberg–Marquardt on (μ, log σ², θ), or scipy's
        quasi-Newton methods on (μ, log σ²) (with ``theta_step``).
    theta_step : {{"varpro", "joint", "fixed"}}, default "varpro"
        Quasi-Newton optimizers only: what θ does while (μ, log σ²) are
        optimised (exact Elastic Net optimum, jointly optimised, or fixed as
        in the paper).
    beta_max_iter : int or None, default 100
        Cap on feature-step iterations per outer iteration.
    warm_max_iter : int or None, default None
        Outer iterations of a warm-started re-fit (None: until converged).
    precondition : bool, default False
        Quasi-Newton optimizers: scale the variables by the Gauss–Newton diagonal.
    beta_ftol : float, default 1e-9
        The feature step stops when it predicts a decrease below ``beta_ftol`` × f
        (the full-resolution LM phase of a multi-resolution cLSDP fit and its
        warm starts: below max(beta_ftol, tol) × f).
    enet_max_iter, enet_tol : int, float
        Coordinate-descent cap and tolerance of the Elastic Net.
    compute_ranking : bool, default True
        Compute the regularisation-path ranking after the fit.
    prune : bool, default True
        Before the fit stops, try it with one feature fewer (a weak feature
        removed, or two neighbours merged, the rest re-fitted) and go on from
        the best such fit when eq. (1) stays within 10 × ``tol`` of the lowest
        value reached (:meth:`app.core.fit.engine.Engine._pruned`): near-equal
        local minima then end in the sparser one, so the feature count does
        not flip with rounding noise (issue 24 #10). Costs little on small LSDP
        fits, up to about twice the CPU time on the WAM serves (0.05 → 0.1 s);
        CoupledLSDP's default is False (0.7 → 1.8 s on the five serves).
    intercept : {{"fit", "mean"}}, default "fit"
        "fit": an unpenalised intercept per joint, eliminated exactly by
        centring Ψ's columns too; "mean": the paper's per-joint mean of q.
    random_state : int, Generator or None
        Seed for ``init_jitter``.
    joint_names : sequence of str, optional
        Names for the Primitive (default q1 … qn).
"""


