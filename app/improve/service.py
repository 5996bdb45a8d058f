"""``lsdp improve``: search a primitive's top-ranked parameters against a task; the improved model file.

:func:`improve_primitive` is the whole service on objects (a primitive, a
robot); :func:`improve_file` reads the files, runs it and writes the model
file and the learning curve. The result is an ordinary model file: the
parent with only the searched entries changed; its ``lineage`` (the model
file's own field, :mod:`app.core.model.lineage`, validated on load) holds
the parent (path and SHA-256 of its bytes, or run id; its cost), the task
(as checked), the subset (``--params``, ``--order``, the features,
``--with-basis``), the method, seed, solver, rollouts and backend;
``metrics.improvement`` holds the search's outcome (budget, updates, the
best cost and its terms, the serve's landing and ball flight); ``notes``
says it in a line.
"""

from __future__ import annotations

import csv
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.core.model.lineage import validate_lineage
from app.improve.search import SearchOptions, SearchResult, run_search
from app.improve.subset import ParameterSubset, select_features
from app.parallel import Backend, backend
from app.tasks import TaskError, TaskProblem, bind_task, load_task

__all__ = ["ImproveOptions", "ImproveResult", "improve_primitive", "improve_file", "write_curve"]


@dataclass(frozen=True)
class ImproveOptions:
    """What to search and how (``lsdp improve``'s options, typed).

    Attributes
    ----------
    params : str
        ``top:K`` | ``bottom:K`` | ``random:K`` | ``all``.
    order : {"entry", "contribution"}
    with_basis : bool
    method : {"cma", "pibb"}
    rollouts : int
    seed : int
    solver : {"kinematic", "sim"}
    sigma : float
        Initial exploration (1 = the subset's scales: 0.05 rad of θ, …).
    popsize : int or None
    stop_when_solved : bool
    n_jobs : int
        Worker processes that cost one update's rollouts in parallel (joblib's
        loky backend, as the sweeps: :func:`app.parallel.backend`); 1 = the
        batch in one call in this process, -1 = all cores. Ignored with
        ``dask``. The costs are the same on every backend.
    dask : str, optional
        A Dask scheduler's address (``tcp://host:8786``): the rollouts run on
        its workers through joblib's dask backend.
    dask_timeout : float
        Seconds to wait for the scheduler.
    """

    params: str = "top:5"
    order: str = "entry"
    with_basis: bool = False
    method: str = "cma"
    rollouts: int = 300
    seed: int = 0
    solver: str = "kinematic"
    sigma: float = 1.0
    popsize: int | None = None
    stop_when_solved: bool = False
    n_jobs: int = 1
    dask: str | None = None
    dask_timeout: float = 10.0
    search: SearchOptions = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.n_jobs, bool) or not isinstance(self.n_jobs, int) or not (self.n_jobs >= 1
                                                                                      or self.n_jobs == -1):
            raise ValueError(f"n_jobs: expected a whole number >= 1 or -1 (all cores), got {self.n_jobs!r}")
        object.__setattr__(self, "search", SearchOptions(
            method=self.method, rollouts=self.rollouts, seed=self.seed, sigma=self.sigma, popsize=self.popsize,
            stop_when_solved=self.stop_when_solved))


@dataclass
class ImproveResult:
    """The improved primitive, the search and the costs before/after."""

    primitive: Any
    search: SearchResult
    subset: ParameterSubset
    problem: TaskProblem
    parent_row: dict[str, Any]
    best_row: dict[str, Any]
    seconds: float
    backend: str = "sequential"


def improve_primitive(prim: Any, task: Any, robot: Any, options: ImproveOptions, *,
                      parent: dict[str, Any] | None = None, plant: Any = None,
                      progress: Callable[[dict[str, Any]], bool | None] | None = None,
                      problem: TaskProblem | None = None) -> ImproveResult:
    """Search ``options.params`` of ``prim`` against ``task`` on ``robot`` (module docstring).

    Parameters
    ----------
    prim : Primitive
    task : ViaPointSpec, ServeSpec, path or dict
    robot : Robot
    options : ImproveOptions
    parent : dict, optional
        Provenance of the parent (path, sha256, run id ...).
    progress : callable, optional
        Called after every update with the search's info (:func:`app.improve.search.run_search`'s, plus
        ``best_x``: the best rollout's parameters and ``subset``: its ``features``, ``with_basis``, ``demo``,
        for :func:`app.improve.subset.primitive_with`); False cancels.
    problem : TaskProblem, optional
        An already bound task (skips binding and the reach check).
    """
    start = time.perf_counter()
    spec = task if hasattr(task, "kind") and hasattr(task, "common") else load_task(task)
    if problem is None:
        problem = bind_task(spec, prim, robot, solver=options.solver, plant=plant, seed=options.seed)
    features = select_features(prim, options.params, options.order, options.seed)
    subset = ParameterSubset(prim, features, problem.t, demo=problem.demo, with_basis=options.with_basis)
    assert problem.parent_costs is not None
    parent_row = problem.parent_costs.row(0)
    parent_cost = parent_row["cost"] if parent_row["cost"] is not None else math.inf

    with backend(options.n_jobs, options.dask, options.dask_timeout, error=TaskError) as chosen:
        cost_fn = _cost_fn(problem, subset, chosen)

        where = {"features": subset.describe()["features"], "with_basis": subset.with_basis, "demo": subset.demo}

        def told(info: dict[str, Any]) -> bool | None:
            return None if progress is None else progress({**info, "best_x": subset.x_of(info["best_z"]),
                                                           "subset": where})

        result = run_search(cost_fn, subset.size, options.search, parent_cost=parent_cost, progress=told)
    best = subset.primitive_of(result.best_z)
    best_costs = problem.evaluate_primitive(best, record=True)
    path = best_costs.info.pop("ball_path", None)
    best_costs.info.pop("ball_path_t", None)
    best_row = best_costs.row(0)
    lineage = {
        "parent": {**_parent_entry(parent), "cost": parent_row["cost"]}, "task": spec.to_json(),
        "subset": {"params": options.params, "order": options.order, "features": subset.describe()["features"],
                   "with_basis": options.with_basis},
        "method": options.method, "seed": options.seed, "solver": options.solver,
        "rollouts": result.n_rollouts, "backend": chosen.description,
    }
    provenance = {   # the search's outcome (the lineage is the model file's own `lineage`)
        "parent_cost": parent_row["cost"], "task_kind": spec.kind, "budget": options.rollouts,
        "rollouts": result.n_rollouts, "updates": result.updates,
        "cancelled": result.cancelled, "first_solved": result.first_solved,
        "best_cost": best_row["cost"], "best_terms": {k: v for k, v in best_row.items()
                                                      if isinstance(v, (int, float, bool, str)) or v is None},
        "landing": best_row.get("landing"),
    }
    if path is not None:   # the serve: the best rollout's ball flight (world, m), for drawing
        pts = path[0][np.all(np.isfinite(path[0]), axis=1)]
        idx = np.unique(np.linspace(0, len(pts) - 1, min(len(pts), 200)).round().astype(int)) if len(pts) else []
        provenance["ball_path"] = pts[idx].tolist()
    kept = {k: v for k, v in prim.metrics.items() if k in ("n_parameters",)}
    note = (f"improved by {options.method} on {options.params} ({options.order} order"
            f"{', with basis' if options.with_basis else ''}) against a {spec.kind} task, seed {options.seed}, "
            f"{result.n_rollouts} rollouts: cost {_fmt(parent_row['cost'])} → {_fmt(best_row['cost'])}")
    best.metrics = {**kept, "improvement": provenance}
    best.lineage = validate_lineage(lineage, best.n_features)
    best.notes = [*prim.notes, note]
    return ImproveResult(primitive=best, search=result, subset=subset, problem=problem, parent_row=parent_row,
                         best_row=best_row, seconds=time.perf_counter() - start,
                         backend=chosen.description)


#: In a worker process (loky, Dask): the (problem, subset) of the search being run, loaded once.
_LOADED: dict[str, tuple[TaskProblem, ParameterSubset]] = {}


def _costs(problem: TaskProblem, subset: ParameterSubset, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Costs (B,) and solved flags (B,) of the search points Z (B, P): one vectorised batch."""
    costs = problem.run(*subset.trajectories(Z))
    return costs.total, problem.task.solved(costs) & np.isfinite(costs.total)


def _remote_costs(key: str, blob: bytes, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_costs` in a worker; the pickled problem is unpickled once per process and search."""
    got = _LOADED.get(key)
    if got is None:
        import pickle

        got = pickle.loads(blob)  # noqa: S301 - our own bytes, made by _cost_fn
        _LOADED.clear()
        _LOADED[key] = got
    return _costs(got[0], got[1], Z)


def _cost_fn(problem: TaskProblem, subset: ParameterSubset, chosen: Backend,
             ) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The search's cost function on the chosen backend.

    Sequential: one batch in this process. loky / Dask: an update's rollouts
    split into one chunk per worker, each a batch; the bound problem and the
    subset travel once per search as cloudpickle bytes (a worker keeps the last
    one it loaded), the chunk's search points with every call. The costs are
    the same on every backend.
    """
    if chosen.sequential:
        return lambda Z: _costs(problem, subset, Z)
    import cloudpickle
    from joblib import Parallel, delayed

    try:
        blob = cloudpickle.dumps((problem, subset))
    except Exception as exc:  # e.g. a simulator that cannot be sent to another process
        raise TaskError(f"the {problem.spec.kind} task with this solver cannot be sent to worker processes "
                        f"({type(exc).__name__}: {exc}); run it with --jobs 1") from None
    key = hashlib.sha256(blob).hexdigest()
    parallel = Parallel(**chosen.kwargs)

    def cost_fn(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        parts = parallel(delayed(_remote_costs)(key, blob, chunk)
                         for chunk in np.array_split(Z, min(chosen.workers, Z.shape[0])))
        return np.concatenate([c for c, _ in parts]), np.concatenate([s for _, s in parts])

    return cost_fn


def _parent_entry(parent: dict[str, Any] | None) -> dict[str, Any]:
    """The lineage's ``parent`` from what the caller knows of it (path, sha256, run_id, primitive_id)."""
    out = {k: v for k, v in (parent or {}).items() if k in ("path", "sha256", "run_id", "primitive_id")}
    return out or {"path": "(in memory)"}


def _fmt(v: Any) -> str:
    return "n/a" if v is None else f"{float(v):.4g}"


def write_curve(path: str | Path, result: SearchResult) -> None:
    """The learning curve as CSV ``rollout,cost,best_cost`` (one row per rollout; NaN cost empty)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["rollout", "cost", "best_cost"])
        for i, c, b in result.curve_rows():
            w.writerow([i, "" if not math.isfinite(c) else repr(c), "" if not math.isfinite(b) else repr(b)])


def read_model(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """The primitive of a model file and its provenance entry (path, SHA-256)."""
    from app.core import Primitive

    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"{p}: model file not found") from None
    try:
        prim = Primitive.from_json(data)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None
    return prim, {"path": str(p), "sha256": hashlib.sha256(data).hexdigest()}


def improve_file(model: str | Path, task: str | Path, out: str | Path, options: ImproveOptions, *,
                 robot: Any, log: str | Path | None = None,
                 progress: Callable[[dict[str, Any]], bool | None] | None = None) -> ImproveResult:
    """Read MODEL and the task, improve, write OUT (and the curve to ``log``); nothing is written on error."""
    prim, parent = read_model(model)
    result = improve_primitive(prim, task, robot, options, parent=parent, progress=progress)
    out = Path(out)
    tmp = out.with_name(out.name + ".part")
    tmp.write_text(result.primitive.to_json(indent=1), encoding="utf-8")
    tmp.replace(out)
    if log is not None:
        write_curve(log, result.search)
    return result
