"""``lsdp task check``: a model's cost on a task file, with its named terms (nothing is searched)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from app.cli.common import UserError, read_model
from app.cli.export import add_robot_options, robot_from_args


def register(sub: Any) -> argparse.ArgumentParser:
    """Add ``task`` with its ``check`` sub-command."""
    p = sub.add_parser("task", help="tasks for lsdp improve: check a model against a task file",
                       description="Work with task files (JSON; README: Improving a primitive).")
    tsub = p.add_subparsers(dest="task_command", metavar="SUBCOMMAND", required=True)
    c = tsub.add_parser("check", help="the cost of a model on a task and its terms",
                        description="Check a task file against a model and a robot (frames, reach, target) "
                                    "and print the model's cost and its named terms; for the serve at least "
                                    "cost, hit and landing (null when nothing lands).")
    c.add_argument("model", metavar="MODEL", help="model file (JSON)")
    c.add_argument("--task", required=True, metavar="FILE", help="task file (JSON)")
    c.add_argument("--solver", choices=("kinematic", "sim"), default="kinematic", help="default kinematic")
    c.add_argument("--json", action="store_true", help="print JSON")
    add_robot_options(c, "roll out on")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp task check``."""
    from app.tasks import TaskError
    from app.tasks.check import check_task

    prim = read_model(args.model)
    robot = robot_from_args(args, "task check")
    try:
        row = check_task(prim, args.task, robot, solver=args.solver)
    except TaskError as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print(json.dumps(row, indent=1))
        return 0
    print(f"task {row['kind']} on {args.model}: cost {row['cost']}")
    for k, v in row.items():
        if k not in ("cost", "kind"):
            print(f"  {k}: {v}")
    return 0
