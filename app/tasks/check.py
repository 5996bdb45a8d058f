"""``lsdp task check``: a primitive's cost on a task and its named terms."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.tasks.bind import bind_task, load_task

__all__ = ["check_task"]


def check_task(prim: Any, task: str | Path | dict[str, Any], robot: Any, *, solver: str = "kinematic") -> dict[str, Any]:
    """The cost of ``prim`` on ``task`` with its terms, JSON-ready (NaN → None).

    For the serve the row has at least ``cost``, ``hit`` and ``landing``
    (world [m], None when nothing lands). Every check of
    :func:`app.tasks.bind.bind_task` runs first (TaskError).
    """
    spec = load_task(task)
    problem = bind_task(spec, prim, robot, solver=solver)
    assert problem.parent_costs is not None
    row = problem.parent_costs.row(0)
    return {"kind": spec.kind, **row}
