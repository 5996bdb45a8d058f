"""Table-1 numbers of a run recomputed on a demonstration (never the numbers
a model file carries: defect 6), cached per run and window."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.ui.clips import demo_column, evaluate_on, to_robot_order


def demo_metrics(ctx: Any, run_id: int, demo_id: int) -> dict[str, Any] | None:
    """Parameters, residual norm [rad] and acceleration norm [rad/s²] of run
    ``run_id``'s primitive on demonstration ``demo_id`` (its current window).

    Returns None when the run has no primitive, the demonstration is gone or
    the primitive cannot play it (other joints).
    """
    store = ctx.store
    try:
        info = next(d for d in store.list_demonstrations() if d.id == int(demo_id))
    except StopIteration:
        return None
    key = ("run", int(run_id), "metrics", int(demo_id), info.start, info.stop)

    def compute() -> dict[str, Any] | None:
        from app.core import metrics

        prim = ctx.primitive(run_id)
        if prim is None:
            return None
        try:
            demo = store.get_demonstration(int(demo_id))
            run_ids = list(store.get_run(int(run_id)).demo_ids)
            q = to_robot_order(demo.q, demo.joint_names, ctx.robot, f"demonstration {demo_id}")
            t = np.asarray(demo.t, dtype=np.float64)
            col = demo_column(prim, run_ids, int(demo_id), demo)
            qh, acc = evaluate_on(prim, t, col, ctx.robot)
        except (KeyError, ValueError):
            return None
        return {
            "n_parameters": int(metrics.n_parameters(prim)),
            "parameters": metrics.parameter_label(prim),
            "residual_norm": float(np.linalg.norm(q - qh)),
            "acceleration_norm": float(np.linalg.norm(acc)),
        }

    return ctx.memo(key, compute)


def run_metrics(ctx: Any, run: Any, demo_id: int | None = None) -> dict[str, Any] | None:
    """:func:`demo_metrics` on ``demo_id`` when the run used it, else on the
    run's first demonstration; for an uploaded model (no demonstrations) on
    ``demo_id`` (the one playing). None when there is nothing to measure on."""
    ids = list(getattr(run, "demo_ids", ()) or ())
    target = demo_id if (demo_id is not None and (demo_id in ids or not ids)) else (ids[0] if ids else None)
    if target is None:
        return None
    return demo_metrics(ctx, int(run.id), int(target))


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
