"""``lsdp improve``: policy search on a model's top-ranked parameters against a task file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from app.cli.common import UserError, Interrupt, positive_float, positive_int, warn
from app.cli.export import add_robot_options, robot_from_args

EPILOG = """Examples:
  lsdp improve serve.json --task via.json --params top:5 -o better.json --log curve.csv
  lsdp improve serve.json --task serve-task.json --method pibb --rollouts 600 --seed 3 -o served.json
  lsdp improve serve.json --task via.json --params random:5 --seed 2 --with-basis -o b.json

Task files: {"kind": "viapoint", "frame": "racket", "time": 0.5, "point": [x, y, z], "tolerance": 0.01}
or {"kind": "serve"} (README: Improving a primitive). Check one first with lsdp task check.
"""


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``improve`` sub-command."""
    p = sub.add_parser(
        "improve", help="policy search (CMA-ES / PI^BB) on a model's top-ranked parameters against a task",
        description="Search a subset of a model's parameters, chosen from its ranking, to lower a task's "
                    "cost (a via-point, the table-tennis serve), with the commanded trajectory and forward "
                    "kinematics (--solver kinematic) or the simulated robot (--solver sim). Writes an "
                    "ordinary model file: the parent with only the searched entries changed, the parent, "
                    "task, subset, method and seed in its lineage (README: The model file).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", metavar="MODEL", help="model file (JSON) with a ranking (lsdp train)")
    p.add_argument("--task", required=True, metavar="FILE", help="task file (JSON)")
    p.add_argument("--params", default="top:5", metavar="top:K|bottom:K|random:K|all",
                   help="the searched θ rows: the K first / last features of the ranking, K at random "
                        "(seeded), or all (default top:5)")
    p.add_argument("--order", choices=("entry", "contribution"), default="entry",
                   help="ranking order of --params (default entry, the paper's)")
    p.add_argument("--with-basis", action="store_true", help="also search those features' centres and widths")
    p.add_argument("--method", choices=("cma", "pibb"), default="cma", help="CMA-ES (default) or PI^BB")
    p.add_argument("--rollouts", type=positive_int, default=300, metavar="N", help="budget (default 300)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0)")
    p.add_argument("--sigma", type=positive_float, default=1.0,
                   help="initial exploration, 1 = 0.05 rad of θ, 2%% of the duration for centres, 0.1 in "
                        "log width (default 1)")
    p.add_argument("--popsize", type=positive_int, metavar="L", help="rollouts per update")
    p.add_argument("--jobs", type=int, default=1, metavar="J",
                   help="worker processes costing an update's rollouts in parallel (joblib loky, as lsdp sweep; "
                        "default 1: in this process; -1 all cores; same results)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="cost the rollouts on a Dask cluster, e.g. tcp://scheduler:8786 (then --jobs is ignored)")
    p.add_argument("--dask-timeout", type=positive_float, default=10.0, metavar="S",
                   help="seconds to wait for the Dask scheduler (default 10)")
    p.add_argument("--solver", choices=("kinematic", "sim"), default="kinematic",
                   help="kinematic: the commanded trajectory (default); sim: the simulated robot")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="improved model file (JSON)")
    p.add_argument("--log", metavar="CURVE.csv", help="learning curve: rollout,cost,best_cost per rollout")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    add_robot_options(p, "roll out on")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp improve`` (see :func:`register`)."""
    from app.improve import ImproveOptions, improve_file
    from app.tasks import TaskError

    if args.seed < 0:
        raise UserError(f"--seed: expected a whole number >= 0, got {args.seed}")
    if args.jobs == 0 or args.jobs < -1:
        raise UserError(f"--jobs {args.jobs}: expected a positive number of processes or -1 (all cores)")
    if args.dask is not None and args.jobs != 1:
        warn("--jobs is ignored with --dask (the cluster's workers run the rollouts)")
    out = Path(args.output)
    if not out.parent.is_dir():
        raise UserError(f"{out}: folder {out.parent} does not exist")
    robot = robot_from_args(args, "improve")
    try:
        opts = ImproveOptions(params=args.params, order=args.order, with_basis=args.with_basis,
                              method=args.method, rollouts=args.rollouts, seed=args.seed, solver=args.solver,
                              sigma=args.sigma, popsize=args.popsize, n_jobs=args.jobs,
                              dask=args.dask, dask_timeout=args.dask_timeout)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    tty = sys.stderr.isatty()
    with Interrupt() as stop:
        def show(info: dict[str, Any]) -> bool:
            if not args.quiet:
                line = (f"update {info['update']}  rollouts {info['rollouts']}/{info['budget']}  "
                        f"best cost {info['best_cost']:.5g}")
                print(("\r" + line.ljust(70)) if tty else line, end="" if tty else "\n", file=sys.stderr,
                      flush=True)
            return not stop.requested

        try:
            res = improve_file(args.model, args.task, out, opts, robot=robot, log=args.log, progress=show)
        except TaskError as exc:
            raise UserError(str(exc)) from None
    if tty and not args.quiet:
        print(file=sys.stderr)
    summary = {"output": str(out), "parent_cost": res.parent_row["cost"], "best_cost": res.best_row["cost"],
               "rollouts": res.search.n_rollouts, "first_solved": res.search.first_solved,
               "features": res.subset.describe()["features"], "cancelled": res.search.cancelled,
               "seconds": round(res.seconds, 3), "backend": res.backend, "best": res.best_row}
    if args.json:
        print(json.dumps(summary, indent=1, default=str))
    else:
        solved = (f"task solved first at rollout {res.search.first_solved}" if res.search.first_solved
                  else "task not solved within the budget")
        print(f"improve: {args.method} on {args.params} ({args.order}) features {summary['features']}: "
              f"cost {_f(res.parent_row['cost'])} → {_f(res.best_row['cost'])} in {res.search.n_rollouts} "
              f"rollouts, {res.seconds:.1f} s ({res.backend}); {solved}; wrote {out}"
              + (" (cancelled: best so far)" if res.search.cancelled else ""))
    return 0


def _f(v: Any) -> str:
    return "n/a" if v is None else f"{float(v):.4g}"
