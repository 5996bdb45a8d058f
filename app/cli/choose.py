"""The λ-choice options of ``lsdp train``: --target-residual, --choose knee|cv (not a command).

``lsdp train`` calls :func:`add_choice_options` on its parser and
:func:`choose_lambdas` before it fits: when one of the options is given, the
λ's are chosen here (by bisection on λ2 and λ1, or by a small parallel sweep) and
written into ``args.lambda1`` / ``args.lambda2``; ``lsdp train`` then fits at
them as if the user had typed them.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from collections.abc import Sequence
from typing import Any

from app.cli.common import UserError, positive_int


def _relative() -> bool:
    """Whether the estimators take scale-free λ's (core's ``penalty`` argument exists)."""
    from app.core.lsdp import LSDP

    return "penalty" in inspect.signature(LSDP.__init__).parameters


def add_choice_options(p: argparse.ArgumentParser) -> None:
    """Add --target-residual, --choose, --lambda1-grid, --lambda2-grid, --cv-folds and --jobs to ``p``."""
    from app.cli.sweep import grid

    g = p.add_argument_group("λ chosen for you (lsdp, clsdp)")
    g.add_argument("--target-residual", metavar="TOL",
                   help="a fit within TOL: '0.5%%' of the signal norm or '0.01rad' RMS (in the units "
                        "of the data); the smoothest λ2 that can reach it, then the sparsest λ1 there "
                        "(with --lambda2: the sparsest λ1 at that λ2)")
    g.add_argument("--choose", choices=("knee", "cv"),
                   help="knee: the corner of the trade-off over --lambda2-grid (more smoothness starts "
                        "to cost much more residual); cv: cross-validation over --lambda1-grid "
                        "(leave one demonstration out for clsdp; sample folds for one demonstration), "
                        "one-standard-error rule")
    g.add_argument("--lambda1-grid", type=grid, metavar="A:B:n",
                   help="λ1 values for --choose (default: the given --lambda1 for knee; 1e-4:0.3:8 "
                        "scale-free, 1e-3:10:8 raw, for cv)")
    g.add_argument("--lambda2-grid", type=grid, metavar="C:D:m",
                   help="λ2 values for --choose (default: 1e-8:1e-3:11 for knee; the given --lambda2 for cv)")
    g.add_argument("--cv-folds", type=positive_int, default=5, metavar="K",
                   help="sample folds when there is one demonstration (default 5)")
    g.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="parallel fits for --choose (joblib processes; -1 = all cores; default 1)")


def _bracket(raw: bool, t: Any, qs: Sequence[Any], method: str) -> tuple[float, float]:
    """The λ1 range searched for a target residual."""
    if not raw:
        return 1e-5, 0.95
    try:
        from app.core.fit.scaling import lambda1_max  # type: ignore[import-not-found]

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


def choose_lambdas(args: argparse.Namespace, demos: Sequence[Any], method: str) -> str | None:
    """Choose λ1/λ2 as the options ask; set ``args.lambda1``/``args.lambda2``; return a note (None: nothing asked).

    Raises
    ------
    UserError
        An option that does not apply (a baseline method, both rules at
        once, a bad tolerance) or a choice that cannot be made.
    """
    target = getattr(args, "target_residual", None)
    rule = getattr(args, "choose", None)
    if target is None and rule is None:
        return None
    if method not in ("lsdp", "clsdp"):
        raise UserError(f"--target-residual/--choose choose λ's of lsdp or clsdp, not of --method {method}")
    if target is not None and rule is not None:
        raise UserError("give either --target-residual or --choose, not both")
    from app.cli.sweep import estimator_options, lambda_labels
    from app.core.evaluate import crossval
    from app.core.evaluate import selection

    raw = bool(getattr(args, "raw_lambdas", False)) or not _relative()
    opts = estimator_options(args)
    if getattr(args, "tol", None) is not None:
        opts["tol"] = args.tol
    ts, qs = [d.t for d in demos], [d.q for d in demos]
    train = (ts, qs) if method == "clsdp" else (ts[:1], qs[:1])
    labels = lambda_labels(args)

    if target is not None:
        try:
            tol = selection.parse_tolerance(target)
        except ValueError as exc:
            raise UserError(f"--target-residual: {exc}") from None
        lo, hi = _bracket(raw, ts[0], qs, method)

        def fit_at(l1: float, l2: float | None = args.lambda2) -> dict[str, Any]:
            est = crossval.fit_model(method, l1, l2, *train, {**opts, "compute_ranking": False})
            row = crossval.fit_row(est, *train, frontier=False)
            if not getattr(args, "quiet", False):
                at = f"{labels[0]} = {l1:.4g}" + (f", {labels[1]} = {l2:.4g}" if l2 is not None else "")
                print(f"  {at}: {row['n_features']} features, relative residual "
                      f"{100 * row['relative_residual']:.3g} %", file=sys.stderr, flush=True)
            return row

        if args.lambda2 is None:
            # λ2 too (issue 24 #9): the smoothest λ2 at which the tolerance can be met, then
            # the sparsest λ1 there
            found = selection.search_target_lambdas(fit_at, tol, (lo, hi), _lambda2_bracket(raw, ts))
            what = "λ's"
        else:
            found = selection.search_target(fit_at, tol, lo, hi)
            what = "λ1"
        if not found.reached:
            hint = (f" (λ2 was fixed by --lambda2 {args.lambda2:g}: leave it out to search λ2 too)"
                    if args.lambda2 is not None else "")
            raise UserError(found.reason + hint)
        args.lambda1 = found.lambda1
        if found.lambda2 is not None:
            args.lambda2 = found.lambda2
        note = f"{what} chosen for a target residual of {tol}: {found.reason}"
    else:
        from app.jobs.sweep import choices, run_sweep

        if rule == "knee":
            l1s = args.lambda1_grid or [args.lambda1 if args.lambda1 is not None
                                        else _default(method, "lambda1", raw)]
            l2s = args.lambda2_grid or [float(v) for v in selection.log_grid(1e-8, 1e-3, 11)]
            cv = "none"
        else:
            l1s = args.lambda1_grid or [float(v) for v in (selection.log_grid(1e-4, 0.3, 8) if not raw
                                                           else selection.log_grid(1e-3, 10, 8))]
            l2s = args.lambda2_grid or [args.lambda2 if args.lambda2 is not None
                                        else _default(method, "lambda2", raw)]
            cv = "demos" if len(demos) >= 2 else "samples"
        tasks = crossval.plan(method, len(train[1]), l1s, l2s, cv=cv, k=args.cv_folds, options=opts,
                              frontier=False)
        if not getattr(args, "quiet", False):
            print(f"choosing λ's: {len(tasks)} fits ({'knee' if rule == 'knee' else 'cross-validation'})",
                  file=sys.stderr, flush=True)
        result = run_sweep(list(zip(*train)), tasks, n_jobs=args.jobs)
        picked = choices(result.rows)
        if rule not in picked:
            raise UserError(f"--choose {rule}: no choice possible on this grid "
                            f"({'the trade-off front has no bend' if rule == 'knee' else 'no held-out scores'}); "
                            "give a wider --lambda1-grid/--lambda2-grid")
        c = picked[rule]
        args.lambda1, args.lambda2 = c.lambda1, c.lambda2
        note = f"λ's chosen by --choose {rule} over {len(tasks)} fits: {c.reason}"
    if not getattr(args, "quiet", False):
        print(f"{note} → {labels[0]} = {args.lambda1:.4g}"
              + (f", {labels[1]} = {args.lambda2:.4g}" if args.lambda2 is not None else ""), file=sys.stderr)
    return note


def _default(method: str, name: str, raw: bool) -> float:
    """The estimator's default λ (its constructor's; a fixed fallback when that is None)."""
    from app.core.lsdp import LSDP, CoupledLSDP

    cls = CoupledLSDP if method == "clsdp" else LSDP
    v = inspect.signature(cls.__init__).parameters[name].default
    if isinstance(v, (int, float)):
        return float(v)
    fallback = {"lambda1": (1e-2, 0.1 if method == "lsdp" else 1.0), "lambda2": (2.7e-6, 2.7e-6)}
    return fallback[name][1 if raw else 0]
