"""``lsdp compare``: the paper's Table 1 on demonstrations."""

from __future__ import annotations

import argparse
import json
from typing import Any

from app.cli.common import (
    RECORDING_FILES,
    add_input_options, demonstrations_of, jsonable, nonneg_float, one_blas_thread, positive_int, read_files, warn,
)


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``compare`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "compare",
        help="the paper's Table 1 (LSDP, cLSDP, DMP, ridge, frontier) on demonstrations",
        description="Fit LSDP (per demonstration), cLSDP (jointly), DMPs and l2-regularised RBF "
                    "regression on the demonstrations and print the paper's Table 1 (parameters, "
                    "velocity, acceleration and residual norms), plus the smoothing-spline "
                    "frontier. Each FILE is one demonstration unless --segment D is given.",
        epilog="Example: lsdp compare ../shared/data/wam-serves/robot_1{4,5,6,7,8}.txt",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=RECORDING_FILES)
    p.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    p.add_argument("--lambda1", type=nonneg_float, metavar="L1", help="LSDP λ1 (default: the estimator's)")
    p.add_argument("--lambda2", type=nonneg_float, metavar="L2", help="LSDP λ2 (default: the estimator's)")
    p.add_argument("--clsdp-lambda1", type=nonneg_float, metavar="L1", help="cLSDP λ1")
    p.add_argument("--clsdp-lambda2", type=nonneg_float, metavar="L2", help="cLSDP λ2")
    p.add_argument("--max-iter", type=positive_int, metavar="N",
                   help="outer iterations of LSDP and cLSDP (default: the estimator's)")
    p.add_argument("--methods", default="lsdp,clsdp,dmp,ridge,frontier", metavar="LIST",
                   help="comma-separated rows (default lsdp,clsdp,dmp,ridge,frontier)")
    add_input_options(p)
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp compare``: print the paper's Table 1 on the demonstrations."""
    from app.core.evaluate.compare import compare, format_table

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    recs = read_files(args.files, args.rate, args.robot, topic=args.topic, joint_map=args.joint_map,
                      time_unit=args.time_unit)
    demos = demonstrations_of(recs, args)
    if "clsdp" in methods and len(demos) < 2:
        warn("cLSDP on a single demonstration is the same problem as LSDP with shared features")
    opts = {"max_iter": args.max_iter} if args.max_iter is not None else None
    with one_blas_thread():
        rows = compare(
            [(d.t, d.q) for d in demos],
            lambda1=args.lambda1,
            lambda2=args.lambda2,
            clsdp_lambda1=args.clsdp_lambda1,
            clsdp_lambda2=args.clsdp_lambda2,
            methods=methods,
            joint_names=demos[0].joint_names,
            lsdp_options=opts,
            clsdp_options=opts,
        )
    if args.json:
        print(json.dumps(jsonable(rows), indent=2))
    else:
        print(format_table(rows))
    return 0
