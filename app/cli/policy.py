"""``lsdp policy fit`` / ``lsdp policy query``: a policy over task conditions (app.policy)."""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from typing import Any

from app.cli.common import (
    RECORDING_FILES,
    Interrupt, UserError, add_input_options, demonstrations_of, err, one_blas_thread, progress_printer, provenance,
    read_files, robot_named, warn,
)
from app.cli.train import add_fit_options

ESTIMATORS = ("auto", "ridge", "gp")


def register(sub: Any) -> argparse.ArgumentParser:
    """Add ``policy`` with its ``fit`` and ``query`` sub-commands to ``sub``."""
    p = sub.add_parser(
        "policy",
        help="generalise over task conditions: fit a policy (θ per condition), query it for a new primitive",
        description="A policy maps a task condition (the start posture, the end posture, a robot frame's "
                    "position at a time, or your own values per demonstration) to cLSDP's parameters, "
                    "interpolating between the demonstrations (ridge or a Gaussian process). Querying it "
                    "at a new condition gives an ordinary model file.",
    )
    cmds = p.add_subparsers(dest="policy_command", metavar="fit|query", required=True)
    f = cmds.add_parser(
        "fit", help="fit cLSDP to the demonstrations and a policy over their conditions",
        description="Fit cLSDP jointly to the demonstrations (each FILE, or --segment D movements of it) "
                    "and a policy from each demonstration's condition to its θ column and intercepts. "
                    "--estimator auto picks ridge or the GP by the leave-one-demonstration-out error "
                    "and says which.",
        epilog="Examples: lsdp policy fit robot_1[4-8].txt -o serve_policy.json; "
               "lsdp policy fit *.txt --context frame:racket@0.6 -o p.json; "
               "lsdp policy fit *.txt --context targets.csv -o p.json (rows demo,c1,c2,…)",
    )
    f.add_argument("files", nargs="+", metavar="FILE", help=RECORDING_FILES)
    f.add_argument("--context", default="start", metavar="start|end|frame:NAME@T|FILE.csv",
                   help="the task condition: start posture (default), end posture, the position of robot "
                        "frame NAME T seconds after the start (forward kinematics of --robot), or a CSV of "
                        "values per demonstration (rows demo,c1,c2,…; demo = 1-based index or file name)")
    f.add_argument("--estimator", choices=ESTIMATORS, default="auto",
                   help="ridge, gp (RBF + white kernel) or auto (by leave-one-demonstration-out error)")
    f.add_argument("--correction", choices=("auto", "parameters", "movement", "demonstrations"), default="auto",
                   help="start/end posture: how the primitive is made to meet the posture exactly, the least "
                        "change of the parameters, of the movement, or as the demonstrations vary; auto "
                        "(default): by leave-one-demonstration-out error")
    f.add_argument("-o", "--output", required=True, metavar="POLICY", help="policy file to write (.json)")
    f.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    add_fit_options(f)
    add_input_options(f)
    q = cmds.add_parser(
        "query", help="the primitive of a policy at a new condition",
        description="Predict the primitive at a condition and write it as a model file (a one-demonstration "
                    "cLSDP model: export, check and run it like any other). Prints the predictive std. "
                    "A context more than 25 %% of the demonstrations' range outside it is refused unless "
                    "--extrapolate. With a start (end) posture condition the primitive starts (ends) "
                    "exactly at the given posture.",
        epilog="Example: lsdp policy query serve_policy.json --context=0.9,-0.2,-0.1,1.8,-1.5,0.1,0.3 -o new.json "
               "(or --context -0.9,…)",
    )
    # "--context -0.9,0.2": a value that starts with a minus and a digit is a number, not an option
    # (argparse's own rule only knows single numbers; no option of this command starts that way)
    q._negative_number_matcher = re.compile(r"^-\.?\d")  # noqa: SLF001
    q.add_argument("policy", metavar="POLICY", help="policy file (.json) from lsdp policy fit")
    q.add_argument("--context", required=True, metavar="V1,V2,…",
                   help="the condition's values, comma-separated, in the policy's order")
    q.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (.json)")
    q.add_argument("--extrapolate", action="store_true",
                   help="query even when the context lies far outside the demonstrations")
    q.add_argument("--robot", metavar="NAME", help="refuse a policy fitted on another robot")
    q.add_argument("--no-correction", action="store_true",
                   help="posture conditions: keep the regression's primitive as predicted (no exact start)")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp policy fit|query``."""
    if args.policy_command == "fit":
        return run_fit(args)
    return run_query(args)


def _is_csv(spec: str) -> bool:
    from pathlib import Path

    return spec.lower().endswith(".csv") or (spec not in ("start", "end") and not spec.startswith("frame:")
                                             and Path(spec).is_file())


def run_fit(args: argparse.Namespace) -> int:
    """``lsdp policy fit``: cLSDP on the demonstrations, then the policy; writes the policy file."""
    from app.core.lsdp import FitWarning
    from app.io import FileError, atomic_write, check_output, read_regular_text
    from app.policy import PolicyFitOptions, fit_policy_from_demonstrations, policy_to_json
    from app.policy.conditions import MAX_CSV_BYTES, parse_condition

    out = check_output(args.output, what="the policy file")
    csv_text = None
    if _is_csv(args.context):
        try:
            csv_text = read_regular_text(args.context, what="a conditions CSV", max_bytes=MAX_CSV_BYTES)
        except FileError as exc:
            raise UserError(str(exc)) from None
    else:
        parse_condition(args.context)  # a bad spec fails before any file is read
    recs = read_files(args.files, args.rate, args.robot, topic=args.topic, joint_map=args.joint_map,
                      time_unit=args.time_unit)
    demos = demonstrations_of(recs, args)
    if len(demos) < 2:
        raise UserError(f"a policy needs at least 2 demonstrations, got {len(demos)}; give more files or "
                        "--segment D to cut several movements out of a stream")
    names = demos[0].joint_names
    if any(d.joint_names != names for d in demos):
        raise UserError("the demonstrations have different joint names: " +
                        "; ".join(f"{d.source}: {list(d.joint_names)}" for d in demos[:2]))
    robot = robot_named(args.robot) if args.context.startswith("frame:") else None
    options = PolicyFitOptions(
        context="values" if csv_text is not None else args.context, estimator=args.estimator,
        robot=None if args.robot is None or args.robot.lower() == "none" else args.robot,
        lambda1=args.lambda1, lambda2=args.lambda2, max_iter=args.max_iter, tol=args.tol,
        raw_lambdas=args.raw_lambdas, csv_text=csv_text, csv_path=str(args.context), correction=args.correction)
    show = progress_printer(args.quiet, args.max_iter)
    with Interrupt() as stop, one_blas_thread(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FitWarning)

        def callback(info: dict[str, Any]) -> bool:
            show(info)
            return not stop.requested

        policy = fit_policy_from_demonstrations(
            [d.t for d in demos], [d.q for d in demos], names, [d.source for d in demos], options, robot=robot,
            provenance=[provenance(d) for d in demos], callback=callback)
    if not args.quiet and sys.stderr.isatty():
        print(file=sys.stderr)
    for w in caught:
        if issubclass(w.category, FitWarning):
            warn(str(w.message))
    if stop.requested:
        err("interrupted; no policy written")
        return 130
    atomic_write(out, policy_to_json(policy, indent=1) + "\n")
    sel = policy.selection
    lodo = ", ".join(f"{e} {v['mean']:.3g}" for e, v in sel["lodo"].items())
    how = "picked by leave-one-demonstration-out error" if sel["picked_by"] == "auto" else "as asked"
    corr = f", exact {policy.condition.kind} by the least change of the {policy.correction}" \
        if policy.correction else ""
    print(f"policy over {policy.condition.describe()} from {policy.n_demos} demonstrations, "
          f"{policy.base.n_features} shared features: {policy.estimator}{corr} ({how}; relative residual of the "
          f"held-out demonstration: {lodo}); wrote {out}")
    return 0


def run_query(args: argparse.Namespace) -> int:
    """``lsdp policy query``: the primitive at a context; writes the model file."""
    from app.io import FileError, atomic_write, check_output, read_regular_text
    from app.policy import policy_from_json, query_policy
    from app.policy.service import check_robot
    from app.policy.conditions import parse_context
    from app.policy.policy_file import MAX_POLICY_BYTES

    out = check_output(args.output, what="the model file")
    try:
        text = read_regular_text(args.policy, what="a JSON policy file", max_bytes=MAX_POLICY_BYTES)
    except FileError as exc:
        raise UserError(str(exc)) from None
    try:
        policy = policy_from_json(text)
    except ValueError as exc:
        raise UserError(f"{args.policy}: {exc}") from None
    check_robot(policy, args.robot)  # another robot's policy: refused whatever the context
    c = parse_context(args.context, policy.n_dims, policy.condition.labels)
    result = query_policy(policy, c, extrapolate=args.extrapolate, robot=args.robot,
                          correct=not args.no_correction)
    for o in result.outside:
        warn(f"extrapolating: {o.describe()}")
    atomic_write(out, result.primitive.to_json(indent=2) + "\n")
    names = policy.base.joint_names
    std = ", ".join(f"{n} {s:.3g}" for n, s in zip(names, result.std))
    print(f"{policy.estimator} policy at {policy.condition.spec} = [{', '.join(f'{v:.6g}' for v in c)}]: "
          f"predictive std (largest over the movement, rad): {std}")
    if result.correction is not None:
        where = "start" if policy.condition.kind == "start" else "end"
        print(f"corrected to {where} exactly at the given posture (largest change at the {where} "
              f"{float(abs(result.correction).max()):.3g} rad)")
    print(f"wrote {out}")
    return 0
