"""``lsdp train``: fit one primitive and write its model file."""

from __future__ import annotations

import argparse
import sys
import warnings
from typing import Any

from app.cli.choose import add_choice_options, choice_options
from app.cli.common import (
    RECORDING_FILES,
    METHODS, Interrupt, UserError, add_input_options, demonstrations_of, err, nonneg_float,
    positive_float, positive_int, progress_printer, provenance, read_files, warn,
)


def add_fit_options(p: argparse.ArgumentParser) -> None:
    """--lambda1, --lambda2, --raw-lambdas, --max-iter and --tol (train; policy fit reuses them)."""
    p.add_argument("--lambda1", type=nonneg_float, metavar="L1",
                   help="group-sparsity penalty (lsdp, clsdp): a fraction of λ1_max, the λ1 at which "
                        "every feature leaves (0 <= L1 < 1; default: the estimator's); with --raw-lambdas "
                        "eq. (1)'s λ1")
    p.add_argument("--lambda2", type=nonneg_float, metavar="L2",
                   help="acceleration penalty (lsdp, clsdp, ridge): λ2 / T⁴ with T the duration in s, "
                        "the same for any units and duration (default: the estimator's); with "
                        "--raw-lambdas eq. (1)'s λ2 [s⁴]")
    p.add_argument("--raw-lambdas", action="store_true",
                   help="--lambda1/--lambda2 (and ridge's width) are the paper's eq. (1) numbers "
                        "(t in s, q in the file's units) instead of scale-free ones")
    p.add_argument("--max-iter", type=positive_int, metavar="N", help="outer iterations (lsdp, clsdp)")
    p.add_argument("--tol", type=positive_float, metavar="EPS", help="stop when the cost changes less (lsdp, clsdp)")


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``train`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "train",
        help="fit a primitive and write it as a JSON model file",
        description="Fit a movement primitive to demonstrations and write the model file (JSON). "
                    "Each FILE is one demonstration, unless --segment D cuts D movements out of it. "
                    "Methods lsdp, dmp and ridge fit ONE demonstration: give one file, or pick one "
                    "with --demo K; clsdp fits all demonstrations jointly (one shared model). "
                    "Progress (iteration, features left, cost) goes to stderr. Ctrl-C stops after "
                    "the current iteration; with --keep-partial the model reached so far is "
                    "written (exit 0), otherwise nothing is written (exit 130).",
        epilog="Example: lsdp train robot_14.txt --method lsdp --lambda1 0.002 -o serve14.json",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=RECORDING_FILES)
    p.add_argument("--method", choices=METHODS, default="lsdp", help="estimator (default lsdp)")
    add_fit_options(p)
    p.add_argument("--n-basis", type=positive_int, default=10, metavar="K",
                   help="basis functions per joint (dmp) / features (ridge); default 10")
    p.add_argument("--demo", type=positive_int, metavar="K",
                   help="use only the K-th demonstration (1-based, in file and time order)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (.json)")
    p.add_argument("--keep-partial", action="store_true",
                   help="on Ctrl-C, write the best model reached so far")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    add_input_options(p)
    add_choice_options(p)  # sweep's hook: --target-residual, --choose knee|cv (app/cli/choose.py)
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp train``: fit one primitive and write its model file."""
    from app.io import atomic_write, check_output

    out = check_output(args.output, what="the model file")  # before any work: a read-only dir fails now
    recs = read_files(args.files, args.rate, args.robot, topic=args.topic, joint_map=args.joint_map,
                      time_unit=args.time_unit)
    demos = demonstrations_of(recs, args)
    if args.demo is not None:
        if args.demo > len(demos):
            raise UserError(f"--demo {args.demo}: there are only {len(demos)} demonstration(s)")
        demos = [demos[args.demo - 1]]
    from app.jobs.train import TrainOptions, train_primitive

    method = args.method
    options = TrainOptions(method=method, lambda1=args.lambda1, lambda2=args.lambda2, raw_lambdas=args.raw_lambdas,
                           max_iter=args.max_iter, tol=args.tol, n_basis=args.n_basis, choice=choice_options(args))
    quiet = bool(args.quiet)
    result = train_primitive(
        demos, options, progress=lambda max_iter: progress_printer(quiet, max_iter), interrupt=Interrupt, warn=warn,
        say=None if quiet else (lambda line: print(line, file=sys.stderr, flush=True)))
    seconds = result.seconds
    if not args.quiet and sys.stderr.isatty():
        print(file=sys.stderr)
    from app.core.lsdp import FitWarning

    for w in result.caught:  # what the fit had to say (cap reached, no features, constant data), one line each
        if issubclass(w.category, FitWarning):
            warn(str(w.message))
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    prim = result.primitive
    prim.demonstrations = [provenance(d) for d in demos]
    if result.stopped:
        done = result.iterations
        if not args.keep_partial:
            err(f"interrupted after {done} iteration(s); no model written (use --keep-partial to keep it)")
            return 130
        prim.notes = [*prim.notes, f"training interrupted after {done} iteration(s); best model so far"]
    atomic_write(out, prim.to_json(indent=2) + "\n")
    m = prim.metrics or {}
    parts = [f"{method}: {prim.n_features} features"]
    parts.append(f"x {prim.n_joints} joints" if method != "clsdp" else f"shared by {prim.n_joints} joints, "
                 f"{prim.n_demos} demos")
    if "residual_norm" in m:
        parts.append(f"residual {float(m['residual_norm']):.4g}")
    if "acceleration_norm" in m:
        parts.append(f"acc. norm {float(m['acceleration_norm']):.4g}")
    parts.append(f"{seconds:.1f} s")
    verb = "kept partial model in" if result.stopped else "wrote"
    print(f"{', '.join(parts)}; {verb} {out}")
    return 0
