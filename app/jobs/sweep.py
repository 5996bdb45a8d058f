"""λ sweeps in parallel: joblib processes on one machine, the same code on a Dask cluster.

:func:`run_sweep` hands the tasks of :func:`app.core.evaluate.crossval.plan` to
:class:`joblib.Parallel` on the backend :func:`app.parallel.backend` chooses — its ``loky``
process backend with ``n_jobs`` workers, or, given a scheduler address, joblib's ``dask``
backend on a :class:`distributed.Client` connected to it (every worker of the cluster; no
scheduling of our own). Rows come back as fits finish (``on_row``), so
progress is live and a stop request (``should_stop``) abandons the tasks not
yet done. Tasks are handed out in a fixed shuffled order (:func:`_spread`), so that a sweep stopped
early has points across the whole grid.

:func:`fit_sweep` is the job method ``"sweep"`` of the
:class:`~app.jobs.manager.JobManager`: a sweep run's options say what to
sweep, its history is the rows, and its primitive is the fit the chosen rule
picked (re-fitted with its ranking).

Sweep run options
-----------------
``sweep_method`` ("lsdp" | "clsdp"), ``lambda1s``, ``lambda2s`` (lists),
``cv`` ("none" | "demos" | "samples"), ``k`` (sample folds), ``n_jobs``,
``dask`` (scheduler address or None), ``choose`` ("knee" | "target" |
"cv"), ``tolerance`` (for "target", e.g. "0.5%"), ``frontier`` (bool) and
``estimator`` (a dict of estimator keyword arguments).
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.parallel import ParallelError, backend

if TYPE_CHECKING:
    from app.core.evaluate.crossval import Task
    from app.core.evaluate.selection import Choice
    from app.jobs.spec import Callback, JobSpec

__all__ = ["SweepOptions", "SweepResult", "plan_sweep", "sweep", "run_sweep", "choices", "at_edge", "write_csv",
           "read_csv", "fit_sweep", "submit_sweep", "SweepError"]

Row = dict[str, Any]


class SweepError(ParallelError):
    """A sweep could not run (e.g. the Dask scheduler cannot be reached)."""


@dataclass(frozen=True)
class SweepOptions:
    """What a sweep fits and where (``lsdp sweep`` and the dashboard's sweep runs alike).

    Attributes
    ----------
    method : str
        "lsdp" (each demonstration on its own) or "clsdp" (all jointly).
    lambda1s, lambda2s : sequence of float
        The grid (scale-free unless ``estimator`` says ``penalty="raw"``).
    cv : str
        "none", "demos" or "samples" (see :func:`app.core.evaluate.crossval.plan`).
    folds : int
        Sample folds for ``cv="samples"``.
    estimator : dict
        Keyword arguments of every fit's estimator.
    frontier : bool
        Compute each fit's frontier ratio (a smoothing-spline search per fit).
    n_jobs : int
        joblib worker processes (-1: all cores); ignored with ``dask``.
    dask : str or None
        Address of a Dask scheduler to run on.
    connect_timeout : float
        Seconds to wait for the Dask scheduler.
    """

    method: str = "lsdp"
    lambda1s: Sequence[float] = ()
    lambda2s: Sequence[float] = ()
    cv: str = "none"
    folds: int = 5
    estimator: dict[str, Any] = field(default_factory=dict)
    frontier: bool = True
    n_jobs: int = 1
    dask: str | None = None
    connect_timeout: float = 10.0


def plan_sweep(n_demos: int, options: SweepOptions) -> list[Task]:
    """The fits of a sweep over ``n_demos`` demonstrations (ValueError: a sweep that cannot be planned)."""
    from app.core.evaluate import crossval

    return crossval.plan(options.method, n_demos, list(options.lambda1s), list(options.lambda2s), cv=options.cv,
                         k=options.folds, options=dict(options.estimator), frontier=options.frontier)


@dataclass
class SweepResult:
    """Rows of a sweep (in plan order) and how it ran.

    Attributes
    ----------
    rows : list of dict
        One per finished task (see :mod:`app.core.evaluate.crossval`), sorted by ``task``.
    n_tasks : int
        Tasks planned.
    cancelled : bool
        Whether it was stopped before every task finished.
    seconds : float
        Wall time.
    backend : str
        ``"loky (n processes)"``, ``"dask (tcp://… , n workers)"`` or ``"sequential"``.
    """

    rows: list[Row]
    n_tasks: int
    cancelled: bool
    seconds: float
    backend: str
    notes: list[str] = field(default_factory=list)


def _needed(task: Task, demos: Sequence[Any]) -> dict[int, Any]:
    """Only the demonstrations a task uses (less to send to a worker)."""
    return {j: demos[j] for j in (*task.train, *task.test)}


def _run(task: Task, demos: dict[int, Any]) -> Row:
    from app.core.evaluate.crossval import run_task

    return run_task(task, demos)


def run_sweep(
    demos: Sequence[Any],
    tasks: Sequence[Task],
    *,
    n_jobs: int = 1,
    dask: str | None = None,
    on_row: Callable[[Row, int, int], Any] | None = None,
    should_stop: Callable[[], bool] | None = None,
    connect_timeout: float = 10.0,
) -> SweepResult:
    """Run the tasks in parallel and collect their rows.

    Parameters
    ----------
    demos : sequence of (t, q)
        The demonstrations the tasks index.
    tasks : sequence of Task
        From :func:`app.core.evaluate.crossval.plan`.
    n_jobs : int
        joblib worker processes (loky backend; 1 runs in this process; -1 all
        cores). Ignored with ``dask``.
    dask : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): the tasks run on
        its workers through joblib's dask backend.
    on_row : callable, optional
        ``on_row(row, done, total)`` in this process as each fit finishes
        (in completion order).
    should_stop : callable, optional
        Checked after each row; True abandons the tasks not yet finished
        (``cancelled`` in the result).
    connect_timeout : float
        Seconds to wait for the Dask scheduler.

    Raises
    ------
    SweepError
        The scheduler cannot be reached.
    """
    import joblib

    start = time.perf_counter()
    rows: list[Row] = []
    cancelled = False
    total = len(tasks)
    with backend(int(n_jobs), dask, float(connect_timeout), error=SweepError) as chosen:
        described = chosen.description
        parallel = joblib.Parallel(return_as="generator_unordered", **chosen.kwargs)
        gen = parallel(joblib.delayed(_run)(tasks[i], _needed(tasks[i], demos)) for i in _spread(total))
        try:
            for row in gen:
                rows.append(row)
                if on_row is not None:
                    on_row(row, len(rows), total)
                if should_stop is not None and should_stop() and len(rows) < total:
                    cancelled = True
                    break
        finally:
            close = getattr(gen, "close", None)
            if close is not None:
                with warnings.catch_warnings():  # joblib says how many it abandoned: we know
                    warnings.simplefilter("ignore", UserWarning)
                    close()  # abandons what is still queued
    rows.sort(key=lambda r: int(r["task"]))
    return SweepResult(rows=rows, n_tasks=total, cancelled=cancelled,
                       seconds=time.perf_counter() - start, backend=described)


def sweep(
    demos: Sequence[Any],
    options: SweepOptions,
    *,
    tasks: Sequence[Task] | None = None,
    on_row: Callable[[Row, int, int], Any] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> SweepResult:
    """Plan (unless ``tasks`` are given, from :func:`plan_sweep`) and run the sweep ``options`` describe.

    ``demos`` are (t, q) pairs; ``on_row`` and ``should_stop`` as in :func:`run_sweep`.
    """
    if tasks is None:
        tasks = plan_sweep(len(demos), options)
    return run_sweep(demos, tasks, n_jobs=options.n_jobs, dask=options.dask, on_row=on_row,
                     should_stop=should_stop, connect_timeout=options.connect_timeout)


def at_edge(choice: Choice, lambda1s: Sequence[float], lambda2s: Sequence[float]) -> list[str]:
    """Which λ's of a choice sit at an end of their grid (of 3 values or more): the rule may want beyond it.

    Returns phrases such as ``"λ2 at the top of its grid"`` (empty when both are inside).
    """
    out = []
    for name, value, values in (("λ1", choice.lambda1, lambda1s), ("λ2", choice.lambda2, lambda2s)):
        g = sorted({float(v) for v in values})
        if len(g) < 3 or not math.isfinite(value):
            continue
        if math.isclose(value, g[0], rel_tol=1e-9):
            out.append(f"{name} at the bottom of its grid")
        elif math.isclose(value, g[-1], rel_tol=1e-9):
            out.append(f"{name} at the top of its grid")
    return out


def _spread(n: int) -> list[int]:
    """The order tasks are handed out in: a fixed shuffle of the plan.

    A sweep stopped early (Ctrl-C, Cancel, a time budget) then has points all over the grid, not
    its first rows only, and the costly corner of a grid (small λ's: many features) does not all
    come at once; the rows are put back in plan order at the end.
    """
    import numpy as np

    return [int(i) for i in np.random.default_rng(n).permutation(n)]


def choices(rows: Sequence[Row], *, tolerance: str | None = None, cv_rule: str = "1se") -> dict[str, Choice]:
    """What each rule picks from a sweep's rows (on the mean over demonstrations per λ pair).

    Returns a dict with ``"knee"`` (when the front has a bend), ``"target"``
    (when ``tolerance`` is given) and ``"cv"`` (when the rows carry held-out
    scores); a rule that cannot decide is left out.
    """
    from app.core.evaluate import selection

    points = selection.aggregate(rows)
    out: dict[str, Choice] = {}
    if points:
        with contextlib.suppress(ValueError):
            out["knee"] = selection.choose_knee(points)
        if tolerance is not None:
            out["target"] = selection.choose_target(points, tolerance)
    with contextlib.suppress(ValueError):
        out["cv"] = selection.choose_cv(selection.cv_curve(rows), cv_rule)
    return out


# --------------------------------------------------------------------------- CSV


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def write_csv(rows: Sequence[Row], path: str | Path) -> Path:
    """Write the rows as CSV (header :data:`app.core.evaluate.crossval.ROW_KEYS`), atomically.

    The file appears complete or not at all (a temporary file in the same
    directory, then an atomic rename); NaN is an empty cell.
    """
    import csv

    from app.core.evaluate.crossval import ROW_KEYS

    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(ROW_KEYS)
            for r in rows:
                writer.writerow([_cell(r.get(k)) for k in ROW_KEYS])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return target


_TEXT = {"kind", "method", "demo", "fold", "status", "warnings"}


def read_csv(path: str | Path) -> list[Row]:
    """Read a sweep CSV back (numbers as float, empty cells as NaN, ``task`` as int)."""
    import csv

    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for rec in csv.DictReader(fh):
            row: Row = {}
            for k, v in rec.items():
                if k in _TEXT:
                    row[k] = v
                elif k == "task":
                    row[k] = int(v)
                else:
                    row[k] = float(v) if v not in ("", None) else math.nan
            out.append(row)
    return out


# --------------------------------------------------------------------------- the "sweep" job method


def _plain(row: Row) -> Row:
    """NaN → None (JSON for the store and the browser)."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


def fit_sweep(spec: JobSpec, callback: Callback) -> Any:
    """Job method ``"sweep"``: run the sweep the options describe; return the chosen fit's primitive.

    Each finished fit is reported to ``callback`` (so it lands in the run's
    history, with ``progress``); the callback returning False stops the
    sweep. The primitive is the chosen λ pair re-fitted with its ranking on
    all demonstrations (cLSDP) or on the first one (LSDP); its notes say
    which rule chose it and why.
    """
    from app.core.evaluate import crossval

    opts = dict(spec.options)
    method = str(opts.get("sweep_method", "lsdp"))
    est_opts = dict(opts.get("estimator") or {})
    demos = [(d.t, d.q) for d in spec.demos]
    options = SweepOptions(method=method, lambda1s=opts.get("lambda1s") or [spec.lambda1],
                           lambda2s=opts.get("lambda2s") or [spec.lambda2], cv=str(opts.get("cv", "none")),
                           folds=int(opts.get("k", 5)), estimator=est_opts, frontier=bool(opts.get("frontier", True)),
                           n_jobs=int(opts.get("n_jobs", 1)), dask=opts.get("dask"))
    stop = {"now": False}

    def on_row(row: Row, done: int, total: int) -> None:
        info = {**_plain(row), "iteration": done, "progress": 99.0 * done / total,
                "residual": row.get("residual_norm"), "kind_of_entry": "sweep row"}
        if callback(info) is False:
            stop["now"] = True

    result = sweep(demos, options, on_row=on_row, should_stop=lambda: stop["now"])
    if result.cancelled:
        raise RuntimeError("sweep cancelled")  # the worker reports the cancel (callback said stop)
    picked = choices(result.rows, tolerance=opts.get("tolerance"))
    rule = str(opts.get("choose", "knee"))
    choice = picked.get(rule) or picked.get("knee")
    ok = [r for r in result.rows if r.get("status") == "ok" and r.get("kind") == "fit"]
    if choice is None:
        if not ok:
            raise ValueError("every fit of the sweep failed: " + (result.rows[0]["status"] if result.rows else "no fits"))
        best = min(ok, key=lambda r: float(r["residual_norm"]))
        l1, l2, why = float(best["lambda1"]), float(best["lambda2"]), "least residual (no rule could decide)"
    else:
        l1, l2, why = choice.lambda1, choice.lambda2, f"{choice.rule}: {choice.reason}"
    train = list(range(len(demos))) if method == "clsdp" else [0]
    provenance = [spec.demos[j].provenance for j in train]
    est = crossval.fit_model(method, l1, l2, [demos[j][0] for j in train], [demos[j][1] for j in train],
                             {**est_opts, "compute_ranking": True,
                              "joint_names": spec.demos[0].joint_names})
    prim = est.primitive_
    prim.demonstrations = [dict(p) for p in provenance]
    prim.notes = list(prim.notes) + [
        f"chosen by a sweep of {len(result.rows)} fits ({result.backend}, {result.seconds:.1f} s): {why}"]
    return prim


def submit_sweep(manager: Any, demo_ids: Sequence[int], *, method: str = "lsdp",
                 lambda1s: Sequence[float], lambda2s: Sequence[float], cv: str = "none",
                 n_jobs: int = 1, dask: str | None = None, choose: str = "knee",
                 tolerance: str | None = None, estimator: dict[str, Any] | None = None,
                 frontier: bool = True, label: str | None = None) -> int:
    """Queue a sweep run on a :class:`~app.jobs.manager.JobManager`; returns its run id.

    The run's own λ's are the grid's smallest (the chosen pair is in its
    primitive); the options carry the grid (see the module docstring).
    """
    from app.core.evaluate import crossval

    # fail here, in the caller, for a sweep that cannot be planned
    crossval.plan(method, len(demo_ids), lambda1s, lambda2s, cv=cv, options=estimator)
    options: dict[str, Any] = {
        "sweep_method": method, "lambda1s": [float(v) for v in lambda1s],
        "lambda2s": [float(v) for v in lambda2s], "cv": cv, "n_jobs": int(n_jobs), "dask": dask,
        "choose": choose, "tolerance": tolerance, "estimator": dict(estimator or {}), "frontier": frontier,
    }
    if label is not None:
        options["label"] = label
    return int(manager.train("sweep", float(min(lambda1s)), float(min(lambda2s)), list(demo_ids), options))
