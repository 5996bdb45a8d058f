"""The policy-search job: :func:`app.improve.improve_primitive` in a worker process.

An improve run is a run of method ``"improve"`` whose option
``warm_start_run`` names the run whose primitive is improved (the parent);
its demonstrations are the parent's. Its history is one entry per search
update (``iteration`` = update, ``progress``, ``cost`` = best cost so far,
``rollouts``, and ``detail``: ``first_rollout``, ``costs`` and
``best_costs``, the update's rollouts one by one (the CSV's ``cost`` and
``best_cost``; null: failed or none yet), and ``best_x``, ``features``,
``with_basis``, ``demo``: the best parameters so far, which
:func:`best_so_far` turns into a primitive — in every entry, as the worker
sends at most a few progress messages a second and skips the rest), a cancel stops after the current update, and its primitive
is the improved one, with its ``lineage`` (the model file's field: parent
``run_id``, task, subset, method, seed) — a new primitive version beside the
parent, which the store keeps unchanged.

Run options: ``task`` (the task file's object), ``params`` ("top:5"),
``order`` ("entry"), ``with_basis`` (false), ``search_method`` ("cma" |
"pibb"), ``rollouts`` (300), ``seed`` (0), ``solver`` ("kinematic"),
``robot`` ("wam7"), ``mount`` ("lab"), ``n_jobs`` (1: the rollouts in the
worker; more: loky processes) and ``dask`` (a scheduler address or None), as
the sweeps (:func:`app.parallel.backend`).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.core import Primitive
    from app.jobs.spec import Callback, JobSpec

__all__ = ["METHOD", "fit_improve", "submit_improve", "ranked_features", "chosen_features", "best_so_far"]

#: The job method's name (``BUILTIN_METHODS`` of :mod:`app.jobs.spec`).
METHOD = "improve"
_OPTIONS = ("task", "params", "order", "with_basis", "search_method", "rollouts", "seed", "solver", "robot",
            "mount", "n_jobs", "dask")


def fit_improve(spec: JobSpec, callback: Callback) -> Primitive:
    """Job method ``"improve"`` (module docstring)."""
    from app.improve import ImproveOptions, improve_primitive
    from app.robots import get_robot

    prim = spec.warm_start()
    if prim is None:
        raise ValueError(f"run {spec.run_id}: option 'warm_start_run' must name the run whose primitive "
                         "is improved (it has none)")
    unknown = sorted(set(spec.options) - set(_OPTIONS))
    if unknown:
        raise ValueError(f"run {spec.run_id}: unknown option(s) {unknown} (accepted: {', '.join(_OPTIONS)})")
    o = spec.options
    if not isinstance(o.get("task"), dict):
        raise ValueError(f"run {spec.run_id}: option 'task' must be a task object ({{'kind': 'viapoint', ...}})")
    robot = get_robot(str(o.get("robot", "wam7")), mount=str(o.get("mount", "lab")), load_meshes=False)
    opts = ImproveOptions(params=str(o.get("params", "top:5")), order=str(o.get("order", "entry")),
                          with_basis=bool(o.get("with_basis", False)), method=str(o.get("search_method", "cma")),
                          rollouts=int(o.get("rollouts", 300)), seed=int(o.get("seed", 0)),
                          solver=str(o.get("solver", "kinematic")), n_jobs=int(o.get("n_jobs", 1)),
                          dask=None if o.get("dask") is None else str(o["dask"]))
    start = time.perf_counter()

    def progress(info: dict[str, Any]) -> bool:
        costs = [float(c) if math.isfinite(c) else None for c in info["costs"]]
        best = [float(c) if math.isfinite(c) else None for c in info["best_curve"]]
        detail: dict[str, Any] = {"first_rollout": info["rollouts"] - len(costs) + 1, "costs": costs,
                                  "best_costs": best}
        # the best parameters in every entry: the worker sends at most ~20 entries a second, any may be skipped
        detail.update(best_x=[float(x) for x in info["best_x"]], **info["subset"])
        entry = {"iteration": info["update"], "progress": min(99.0, info["progress"]), "cost": info["best_cost"],
                 "rollouts": info["rollouts"], "seconds": time.perf_counter() - start,
                 "n_features": prim.n_features, "kind_of_entry": "improve update", "detail": detail}
        return callback(entry) is not False

    res = improve_primitive(prim, o["task"], robot, opts, parent={"run_id": spec.warm_start_run},
                            progress=progress)
    if res.search.cancelled:
        raise RuntimeError("improve cancelled")  # the worker reports the cancel
    best = res.primitive
    best.demonstrations = [dict(d.provenance) for d in spec.demos] or best.demonstrations
    return best


def submit_improve(manager: Any, run_id: int, task: dict[str, Any], *, params: str = "top:5",
                   order: str = "entry", with_basis: bool = False, method: str = "cma", rollouts: int = 300,
                   seed: int = 0, solver: str = "kinematic", robot: str = "wam7", mount: str = "lab",
                   n_jobs: int = 1, dask: str | None = None, label: str | None = None) -> int:
    """Queue the improvement of run ``run_id``'s primitive on a JobManager; returns the new run's id."""
    run = manager.store.get_run(run_id)
    options: dict[str, Any] = {"warm_start_run": int(run_id), "task": dict(task), "params": params, "order": order,
                               "with_basis": bool(with_basis), "search_method": method, "rollouts": int(rollouts),
                               "seed": int(seed), "solver": solver, "robot": robot, "mount": mount,
                               "n_jobs": int(n_jobs), "dask": dask}
    options["label"] = label if label is not None else f"improve run {run_id} ({method}, {params})"
    return int(manager.train(METHOD, float(run.lambda1), float(run.lambda2), list(run.demo_ids), options))


def ranked_features(prim: Any, order: str = "entry") -> list[int]:
    """The primitive's features in ranking order (for the Improve tab's list)."""
    from app.improve.subset import feature_order

    return feature_order(prim, order)


def chosen_features(prim: Any, params: str, order: str = "entry", seed: int = 0) -> list[int]:
    """The features ``params`` ("top:K" …) searches, as the job will choose them."""
    from app.improve.subset import select_features

    return select_features(prim, params, order, seed)


def best_so_far(parent: Any, detail: dict[str, Any] | None) -> Any:
    """The primitive a progress entry's ``detail`` says is the best so far (None if it says nothing new)."""
    if not detail or detail.get("best_x") is None:
        return None
    from app.improve.subset import primitive_with

    return primitive_with(parent, list(detail["features"]), detail["best_x"], demo=int(detail.get("demo", 0)),
                          with_basis=bool(detail.get("with_basis", False)))
