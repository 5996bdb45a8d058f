"""Choosing λ1 / λ2 for one fit: a target residual (bisection on λ2 and λ1) or a rule over a small parallel sweep.

What ``lsdp train --target-residual / --choose knee|cv`` asks for, as a
function of typed options (:class:`FitSettings`, :class:`ChoiceOptions`) that
returns the λ's it chose (:class:`Chosen`); the command line only parses. The
sweep runs in worker processes (:func:`app.jobs.sweep.run_sweep`), the rules
are :mod:`app.core.evaluate.selection`'s.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["FitSettings", "ChoiceOptions", "Chosen", "choose_lambdas", "estimator_options", "lambda_labels"]

#: Where progress lines go (None: nowhere).
Say = Callable[[str], None] | None


@dataclass(frozen=True)
class FitSettings:
    """The estimator settings the λ's are chosen for.

    Attributes
    ----------
    method : str
        "lsdp" or "clsdp" (a baseline has no λ's to choose).
    lambda1, lambda2 : float or None
        The λ's given (None: the estimator's default).
    raw_lambdas : bool
        The λ's are eq. (1)'s raw numbers, not the scale-free ones.
    max_iter : int or None
        Outer iterations per fit (None: the estimator's default).
    tol : float or None
        The fits' tolerance (None: the estimator's default).
    """

    method: str
    lambda1: float | None = None
    lambda2: float | None = None
    raw_lambdas: bool = False
    max_iter: int | None = None
    tol: float | None = None


@dataclass(frozen=True)
class ChoiceOptions:
    """How the λ's are chosen.

    Attributes
    ----------
    target_residual : str or None
        The sparsest fit within this tolerance ('0.5%' of the signal norm or '0.01rad' RMS).
    rule : str or None
        "knee" (the corner of the trade-off over ``lambda2_grid``) or "cv"
        (cross-validation over ``lambda1_grid``, one-standard-error rule).
    lambda1_grid, lambda2_grid : list of float or None
        The grids of ``rule`` (None: the defaults of ``lsdp train --help``).
    cv_folds : int
        Sample folds when there is one demonstration.
    jobs : int
        Parallel fits of the sweep (joblib processes; -1 = all cores).
    """

    target_residual: str | None = None
    rule: str | None = None
    lambda1_grid: list[float] | None = None
    lambda2_grid: list[float] | None = None
    cv_folds: int = 5
    jobs: int = 1

    @property
    def asked(self) -> bool:
        """Whether a choice is asked for at all."""
        return self.target_residual is not None or self.rule is not None


@dataclass(frozen=True)
class Chosen:
    """The λ's chosen and a note saying how (it goes into the model file's notes)."""

    lambda1: float
    lambda2: float | None
    note: str


def _relative() -> bool:
    """Whether the estimators take scale-free λ's (core's ``penalty`` argument exists)."""
    from app.core.lsdp import LSDP

    return "penalty" in inspect.signature(LSDP.__init__).parameters


def estimator_options(raw_lambdas: bool, max_iter: int | None) -> dict[str, Any]:
    """Estimator keyword arguments of a sweep's fits from ``raw_lambdas`` and ``max_iter``."""
    opts: dict[str, Any] = {}
    if raw_lambdas and _relative():
        opts["penalty"] = "raw"
    if max_iter is not None:
        opts["max_iter"] = max_iter
    return opts


def lambda_labels(raw_lambdas: bool) -> tuple[str, str]:
    """How the λ's given are meant, for messages."""
    if raw_lambdas:
        return "λ1 (eq. 1, raw)", "λ2 (eq. 1, raw)"
    if _relative():
        return "λ1 (rel. to λ1_max)", "λ2 (normalised time)"
    return "λ1", "λ2"


def _bracket(raw: bool, t: Any, qs: Sequence[Any], method: str) -> tuple[float, float]:
    """The λ1 range searched for a target residual."""
    if not raw:
        return 1e-5, 0.95
    try:
        from app.core.fit.scaling import lambda1_max

        top = float(lambda1_max(t, list(qs) if method == "clsdp" else qs[0], method=method))
        return top * 1e-5, top * 0.95
    except (ImportError, TypeError, ValueError):
        return 1e-4, 1e4


#: The λ2 range a target residual searches (scale-free λ2 / T⁴; raw: × T⁴ of the first
#: demonstration): from practically no smoothing to far more than any default.
TARGET_LAMBDA2_RANGE = (1e-10, 1e-1)


def _lambda2_bracket(raw: bool, ts: Sequence[Any]) -> tuple[float, float]:
    """The λ2 range searched for a target residual, in the units the estimator takes."""
    lo, hi = TARGET_LAMBDA2_RANGE
    if not raw:
        return lo, hi
    t = ts[0]
    T4 = float(t[-1] - t[0]) ** 4
    return lo * T4, hi * T4


def _default(method: str, name: str, raw: bool) -> float:
    """The estimator's default λ (its constructor's; a fixed fallback when that is None)."""
    from app.core.lsdp import LSDP, CoupledLSDP

    cls = CoupledLSDP if method == "clsdp" else LSDP
    v = inspect.signature(cls.__init__).parameters[name].default
    if isinstance(v, (int, float)):
        return float(v)
    fallback = {"lambda1": (1e-2, 0.1 if method == "lsdp" else 1.0), "lambda2": (2.7e-6, 2.7e-6)}
    return fallback[name][1 if raw else 0]


def choose_lambdas(demos: Sequence[Any], fit: FitSettings, choice: ChoiceOptions, *,
                   say: Say = None) -> Chosen | None:
    """Choose λ1 / λ2 for ``fit`` on ``demos`` as ``choice`` asks (None: nothing asked).

    Parameters
    ----------
    demos : sequence of Demonstration
        ``t`` (N,) [s] and ``q`` (N, n) each; lsdp uses the first one, clsdp all.
    fit : FitSettings
    choice : ChoiceOptions
    say : callable(str) or None
        Gets one progress line per fit of the bisection, the sweep's size and
        the choice made (None: quiet).

    Raises
    ------
    ValueError
        An option that does not apply (a baseline method, both rules at
        once, a bad tolerance) or a choice that cannot be made; the message
        names the option.
    """
    target, rule, method = choice.target_residual, choice.rule, fit.method
    if not choice.asked:
        return None
    if method not in ("lsdp", "clsdp"):
        raise ValueError(f"--target-residual/--choose choose λ's of lsdp or clsdp, not of --method {method}")
    if target is not None and rule is not None:
        raise ValueError("give either --target-residual or --choose, not both")
    from app.core.evaluate import crossval, selection

    raw = fit.raw_lambdas or not _relative()
    opts = estimator_options(fit.raw_lambdas, fit.max_iter)
    if fit.tol is not None:
        opts["tol"] = fit.tol
    ts, qs = [d.t for d in demos], [d.q for d in demos]
    train = (ts, qs) if method == "clsdp" else (ts[:1], qs[:1])
    labels = lambda_labels(fit.raw_lambdas)
    lambda1, lambda2 = fit.lambda1, fit.lambda2

    if target is not None:
        try:
            tol = selection.parse_tolerance(target)
        except ValueError as exc:
            raise ValueError(f"--target-residual: {exc}") from None
        lo, hi = _bracket(raw, ts[0], qs, method)

        def fit_at(l1: float, l2: float | None = lambda2) -> dict[str, Any]:
            est = crossval.fit_model(method, l1, l2, *train, {**opts, "compute_ranking": False})
            row = crossval.fit_row(est, *train, frontier=False)
            if say is not None:
                at = f"{labels[0]} = {l1:.4g}" + (f", {labels[1]} = {l2:.4g}" if l2 is not None else "")
                say(f"  {at}: {row['n_features']} features, relative residual "
                    f"{100 * row['relative_residual']:.3g} %")
            return row

        if lambda2 is None:
            # λ2 too (issue 24 #9): the smoothest λ2 at which the tolerance can be met, then
            # the sparsest λ1 there
            found = selection.search_target_lambdas(fit_at, tol, (lo, hi), _lambda2_bracket(raw, ts))
            what = "λ's"
        else:
            found = selection.search_target(fit_at, tol, lo, hi)
            what = "λ1"
        if not found.reached:
            hint = (f" (λ2 was fixed by --lambda2 {lambda2:g}: leave it out to search λ2 too)"
                    if lambda2 is not None else "")
            raise ValueError(found.reason + hint)
        lambda1 = found.lambda1
        if found.lambda2 is not None:
            lambda2 = found.lambda2
        note = f"{what} chosen for a target residual of {tol}: {found.reason}"
    else:
        from app.jobs.sweep import choices, run_sweep

        if rule == "knee":
            l1s = choice.lambda1_grid or [lambda1 if lambda1 is not None else _default(method, "lambda1", raw)]
            l2s = choice.lambda2_grid or [float(v) for v in selection.log_grid(1e-8, 1e-3, 11)]
            cv = "none"
        else:
            l1s = choice.lambda1_grid or [float(v) for v in (selection.log_grid(1e-4, 0.3, 8) if not raw
                                                             else selection.log_grid(1e-3, 10, 8))]
            l2s = choice.lambda2_grid or [lambda2 if lambda2 is not None else _default(method, "lambda2", raw)]
            cv = "demos" if len(demos) >= 2 else "samples"
        tasks = crossval.plan(method, len(train[1]), l1s, l2s, cv=cv, k=choice.cv_folds, options=opts,
                              frontier=False)
        if say is not None:
            say(f"choosing λ's: {len(tasks)} fits ({'knee' if rule == 'knee' else 'cross-validation'})")
        result = run_sweep(list(zip(*train)), tasks, n_jobs=choice.jobs)
        picked = choices(result.rows)
        if rule not in picked:
            raise ValueError(f"--choose {rule}: no choice possible on this grid "
                             f"({'the trade-off front has no bend' if rule == 'knee' else 'no held-out scores'}); "
                             "give a wider --lambda1-grid/--lambda2-grid")
        c = picked[rule]
        lambda1, lambda2 = c.lambda1, c.lambda2
        note = f"λ's chosen by --choose {rule} over {len(tasks)} fits: {c.reason}"
    if say is not None:
        say(f"{note} → {labels[0]} = {lambda1:.4g}" + (f", {labels[1]} = {lambda2:.4g}" if lambda2 is not None else ""))
    return Chosen(float(lambda1), None if lambda2 is None else float(lambda2), note)
