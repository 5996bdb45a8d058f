"""``lsdp sweep``: fit a λ grid (and cross-validation folds) in parallel, write one CSV row per fit."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from app.cli.common import (
    RECORDING_FILES,
    Interrupt, UserError, add_input_options, demonstrations_of, err, jsonable, positive_float, positive_int, read_files,
    warn,
)

SWEEP_METHODS = ("lsdp", "clsdp")


def grid(text: str) -> list[float]:
    """An argparse type: ``A:B:n`` (n values log-spaced from A to B), ``A,B,C`` or one value ``A``."""
    from app.core.evaluate.selection import parse_grid

    try:
        return parse_grid(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "sweep",
        help="fit a grid of λ1 × λ2 (and cross-validation folds) in parallel; one CSV row per fit",
        description="Fit LSDP (each demonstration separately) or cLSDP (all jointly) at every pair "
                    "of the λ1 × λ2 grid, in parallel: --jobs N worker processes on this machine, or "
                    "the workers of a Dask cluster with --dask tcp://scheduler:8786. Writes one CSV "
                    "row per fit (λ's, features, residual, velocity and acceleration norms, frontier "
                    "ratio, time) and prints what each λ-choice rule picks: the knee of the "
                    "trade-off, the smoothest, then sparsest, fit within --target-residual, and with --cv the "
                    "cross-validation curve (leave one demonstration out for cLSDP). The λ's are "
                    "the estimator's (scale-free unless --raw-lambdas).",
        epilog="Example: lsdp sweep robot_1{4,5,6,7,8}.txt --lambda1 1e-4:1e-1:20 "
               "--lambda2 1e-8:1e-4:20 --jobs 2 -o sweep.csv",
    )
    p.add_argument("files", nargs="+", metavar="DEMOS", help=RECORDING_FILES)
    p.add_argument("--lambda1", type=grid, required=True, metavar="A:B:n", help="λ1 values")
    p.add_argument("--lambda2", type=grid, required=True, metavar="C:D:m", help="λ2 values")
    p.add_argument("--method", choices=SWEEP_METHODS, default="lsdp",
                   help="lsdp: each demonstration on its own; clsdp: all jointly (default lsdp)")
    p.add_argument("--cv", choices=("none", "demos", "samples"), default="none",
                   help="cross-validation: demos = over demonstrations (cLSDP: leave one out; LSDP: "
                        "each fit scored on the other demonstrations), samples = K interleaved "
                        "sample folds (default none)")
    p.add_argument("--folds", type=positive_int, default=5, metavar="K", help="sample folds for --cv samples")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="worker processes on this machine (joblib; -1 = all cores; default 1)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask cluster, e.g. tcp://scheduler:8786 (then --jobs is ignored)")
    p.add_argument("--dask-timeout", type=positive_float, default=10.0, metavar="S",
                   help="seconds to wait for the Dask scheduler (default 10)")
    p.add_argument("--target-residual", metavar="TOL",
                   help="also report the smoothest, then sparsest, fit within TOL: '0.5%%' of the signal norm or '0.01rad' RMS")
    p.add_argument("--raw-lambdas", action="store_true",
                   help="the grid is in eq. (1)'s raw numbers instead of the scale-free λ's")
    p.add_argument("--max-iter", type=positive_int, metavar="N", help="outer iterations per fit")
    p.add_argument("--no-frontier", action="store_true",
                   help="skip the frontier ratio (a smoothing-spline search per fit)")
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="the CSV file to write")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    add_input_options(p)
    return p


def _progress(quiet: bool) -> Any:
    tty = sys.stderr.isatty()
    state = {"failed": 0}

    def show(row: dict[str, Any], done: int, total: int) -> None:
        if row.get("status") != "ok":
            state["failed"] += 1
        if quiet:
            return
        if not tty and done != total and done % max(1, total // 20):
            return
        line = f"fits {done}/{total}" + (f"  ({state['failed']} failed)" if state["failed"] else "")
        print(("\r" + line.ljust(40)) if tty else line, end="" if tty else "\n", file=sys.stderr, flush=True)

    return show


def _describe(choice: Any, labels: tuple[str, str]) -> str:
    return f"{labels[0]} = {choice.lambda1:.4g}, {labels[1]} = {choice.lambda2:.4g}: {choice.reason}"


def run(args: argparse.Namespace) -> int:
    """``lsdp sweep``: fit the grid in parallel and write the CSV."""
    from app.core.evaluate import selection
    from app.jobs.choose import estimator_options, lambda_labels
    from app.jobs.sweep import SweepError, SweepOptions, at_edge, choices, plan_sweep, sweep, write_csv

    if args.target_residual is not None:
        try:
            selection.parse_tolerance(args.target_residual)
        except ValueError as exc:
            raise UserError(f"--target-residual: {exc}") from None
    if args.dask is not None and args.jobs != 1:
        warn("--jobs is ignored with --dask (the cluster's workers run the fits)")
    if args.jobs == 0 or args.jobs < -1:
        raise UserError(f"--jobs {args.jobs}: expected a positive number of processes or -1 (all cores)")
    out = Path(args.output)
    if out.is_dir():
        raise UserError(f"-o {out}: is a directory; expected a CSV file name")
    if not out.parent.exists():
        raise UserError(f"-o {out}: directory {out.parent} does not exist")

    recs = read_files(args.files, args.rate, args.robot)
    demos = demonstrations_of(recs, args)
    names = demos[0].joint_names
    if any(d.joint_names != names for d in demos):
        raise UserError("the demonstrations have different joint names: " +
                        "; ".join(f"{d.source}: {list(d.joint_names)}" for d in demos[:2]))
    options = SweepOptions(method=args.method, lambda1s=args.lambda1, lambda2s=args.lambda2, cv=args.cv,
                           folds=args.folds, estimator=estimator_options(args.raw_lambdas, args.max_iter),
                           frontier=not args.no_frontier, n_jobs=args.jobs, dask=args.dask,
                           connect_timeout=args.dask_timeout)
    try:
        tasks = plan_sweep(len(demos), options)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.cv == "samples":
        short = [d for d in demos if d.n_samples < args.folds + 2]
        if short:
            raise UserError(f"{short[0].source}: {short[0].n_samples} samples are too few for "
                            f"{args.folds} sample folds")
    data = [(d.t, d.q) for d in demos]
    with Interrupt() as stop:
        try:
            result = sweep(data, options, tasks=tasks, on_row=_progress(args.quiet),
                           should_stop=lambda: stop.requested)
        except SweepError as exc:
            raise UserError(str(exc)) from None
    if not args.quiet and sys.stderr.isatty():
        print(file=sys.stderr)
    write_csv(result.rows, out)
    failed = [r for r in result.rows if r.get("status") != "ok"]
    labels = lambda_labels(args.raw_lambdas)
    picked = choices(result.rows, tolerance=args.target_residual)
    if args.json:
        summary: dict[str, Any] = {
            "output": str(out), "fits": len(result.rows), "planned": result.n_tasks,
            "failed": len(failed), "seconds": result.seconds, "backend": result.backend,
            "cancelled": result.cancelled,
            "choices": {k: {"lambda1": c.lambda1, "lambda2": c.lambda2, "reason": c.reason,
                            "reached": c.reached, "at_edge": at_edge(c, args.lambda1, args.lambda2)}
                        for k, c in picked.items()},
        }
        if args.cv != "none":
            try:
                summary["cv_curve"] = selection.cv_curve(result.rows).rows()
            except ValueError:
                summary["cv_curve"] = []
        print(json.dumps(jsonable(summary), indent=2))
    else:
        print(f"{len(result.rows)} fits in {result.seconds:.1f} s ({result.backend}); wrote {out}")
        for rule in ("knee", "target", "cv"):
            if rule in picked:
                print(f"{rule}: {_describe(picked[rule], labels)}")
                edges = at_edge(picked[rule], args.lambda1, args.lambda2)
                if edges:
                    print(f"  note: {' and '.join(edges)}: the best point may lie beyond it; widen the range")
        if "knee" not in picked:
            print("knee: none (the trade-off front of this grid has no bend; widen the λ ranges)")
        if args.cv != "none" and "cv" in picked:
            curve = selection.cv_curve(result.rows)
            print("cross-validation curve (held-out relative residual, mean ± s.e. over folds):")
            print(f"  {labels[0]:>22}  {labels[1]:>22}  features  held-out")
            for r in curve.rows():
                print(f"  {r['lambda1']:>22.4g}  {r['lambda2']:>22.4g}  {r['n_features']:>8.3g}  "
                      f"{100 * r['mean']:.3g} ± {100 * r['se']:.2g} %")
    if failed:
        warn(f"{len(failed)} of {len(result.rows)} fits failed, e.g. {failed[0]['status']}")
    if result.cancelled:
        err(f"interrupted: {len(result.rows)} of {result.n_tasks} fits done, written to {out}")
        return 130
    if len(failed) == len(result.rows):
        raise UserError(f"every fit failed, e.g. {failed[0]['status']}")
    return 0
