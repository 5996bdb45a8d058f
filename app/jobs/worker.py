"""The worker process: runs training jobs one at a time, reports over a pipe.

:func:`worker_main` is the spawn target. Importing this module has no side
effects and imports no numpy (thread limits are set first). Protocol, one
pickled dict per message on ``events`` (worker to parent):

- ``{"kind": "ready", "pid", "startup_seconds", "warmup_seconds"}`` once warm;
- ``{"kind": "started", "run_id", "pid"}``;
- ``{"kind": "progress", "run_id", "info"}`` at most every ``progress_interval``
  seconds (info: iteration, cost, residual, n_features, seconds, progress, ...);
- ``{"kind": "done", "run_id", "primitive_json", "history", "fit_seconds", "notes"}``;
- ``{"kind": "cancelled", "run_id", "history", "fit_seconds"}``, plus
  ``"partial_json"`` (the model reached so far, noted as partial) when the
  cancel asked to keep it and the method returned one;
- ``{"kind": "failed", "run_id", "message", "traceback", "history", "fit_seconds"}``.

``tasks`` (parent to worker) carries a :class:`~app.jobs.spec.JobSpec` per job
and ``None`` to stop. ``cancel`` is a shared integer: when it equals the
running job's ``run_id`` the fit callback returns False; ``-run_id`` does the
same and asks for the partial model (``JobManager.cancel(..., keep_partial=True)``).
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from typing import Any

_T0 = time.perf_counter()


def _warm_up(preload: tuple[str, ...] | list[str] = ()) -> None:
    """Import the numerics and run the cheap closed-form fits once.

    LSDP itself is not fitted here (its cost depends on the data); importing
    its modules, scipy.optimize and scikit-learn's linear models is what
    makes the first job slow otherwise.
    """
    import importlib

    import numpy as np

    for module in ("scipy.optimize", "scipy.linalg", "sklearn.linear_model", "app.core",
                   "app.core.model.primitive", "app.core.fit.basis", "app.core.fit.enet", "app.core.lsdp",
                   "app.core.baselines", "app.core.model.metrics", "app.core.rank.ranking",
                   *preload):
        try:
            importlib.import_module(module)
        except Exception:  # noqa: BLE001 - best effort: a module may not exist yet
            pass
    from app.jobs.methods import _core

    t = np.linspace(0.0, 0.2, 40)
    q = np.stack([np.sin(6 * t), np.cos(4 * t)], axis=1)
    for name in ("RidgeRBF", "DMP"):
        try:
            _core(name)().fit(t, q)
        except Exception:  # noqa: BLE001 - warm-up is best effort
            pass


def _watch_parent(interval: float = 0.5) -> None:
    """Exit when the parent process has gone (a crashed server leaves no orphan fits)."""
    import threading

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=watch, name="lsdp-worker-watchdog", daemon=True).start()


def _send(conn: Any, msg: dict[str, Any]) -> None:
    conn.send(msg)


def run_job(spec: Any, events: Any, cancel: Any, progress_interval: float) -> None:
    """Run one job and report its outcome on ``events``."""
    from app.jobs.spec import finish_primitive, resolve_target

    run_id = int(spec.run_id)
    history: list[dict[str, Any]] = []
    last_sent = [0.0]
    start = time.perf_counter()
    _send(events, {"kind": "started", "run_id": run_id, "pid": os.getpid()})

    def callback(info: dict[str, Any]) -> bool:
        entry = {k: _plain(v) for k, v in dict(info).items()}
        history.append(entry)
        now = time.perf_counter()
        if now - last_sent[0] >= progress_interval:
            last_sent[0] = now
            _send(events, {"kind": "progress", "run_id": run_id, "info": entry})
        return cancel.value not in (run_id, -run_id)

    try:
        fn = resolve_target(spec.target)
        result = fn(spec, callback)
        fit_seconds = time.perf_counter() - start
        if cancel.value in (run_id, -run_id):
            msg = {"kind": "cancelled", "run_id": run_id, "history": history, "fit_seconds": fit_seconds}
            if cancel.value == -run_id and result is not None:
                msg["partial_json"] = _partial(result, spec, len(history))
            _send(events, msg)
            return
        if isinstance(result, str):
            text = result
        else:
            text = finish_primitive(result, spec).to_json()
        _send(events, {"kind": "done", "run_id": run_id, "primitive_json": text,
                       "history": history, "fit_seconds": fit_seconds,
                       "notes": list(getattr(spec, "notes", []))})
    except Exception as exc:  # noqa: BLE001 - every failure is reported, the worker lives on
        fit_seconds = time.perf_counter() - start
        if cancel.value in (run_id, -run_id):  # stopped by the cancel: nothing to keep
            _send(events, {"kind": "cancelled", "run_id": run_id, "history": history,
                           "fit_seconds": fit_seconds})
            return
        _send(events, {"kind": "failed", "run_id": run_id,
                       "message": f"{type(exc).__name__}: {exc}",
                       "traceback": traceback.format_exc(limit=20),
                       "history": history, "fit_seconds": fit_seconds})


#: Note a kept partial model carries (``lsdp train --keep-partial`` writes the same kind of note).
PARTIAL_NOTE = "training cancelled after {n} iteration(s); partial model (the best reached so far)"


def _partial(result: Any, spec: Any, n_iterations: int) -> str:
    """JSON of the model a cancelled fit reached, with :data:`PARTIAL_NOTE`."""
    from app.core.model.primitive import Primitive
    from app.jobs.spec import finish_primitive

    prim = Primitive.from_json(result) if isinstance(result, str) else finish_primitive(result, spec)
    prim.notes = [*prim.notes, PARTIAL_NOTE.format(n=n_iterations)]
    return prim.to_json()


def _plain(v: Any) -> Any:
    """numpy scalars to Python numbers (for pickling and JSON)."""
    item = getattr(v, "item", None)
    if item is not None and getattr(v, "ndim", 1) == 0:
        return item()
    return v


def worker_main(
    tasks: Any,
    events: Any,
    cancel: Any,
    *,
    threads: int | None = 1,
    nice: int = 5,
    progress_interval: float = 0.05,
    warm_up: bool = True,
    preload: tuple[str, ...] | list[str] = (),
    memory_limit: int | None = None,
) -> None:
    """Entry point of a worker process (the spawn target).

    Parameters
    ----------
    tasks : multiprocessing.connection.Connection
        Receives JobSpec objects, ``None`` to stop.
    events : multiprocessing.connection.Connection
        Sends the messages described in the module docstring.
    cancel : multiprocessing shared ``ctypes`` int
        Run id to cancel (0: none).
    threads : int or None
        BLAS / OpenMP thread limit inside the worker (None: no limit).
    nice : int
        Added niceness, so the dashboard stays responsive while a fit runs.
    progress_interval : float
        Minimum seconds between progress messages.
    warm_up : bool
        Import the numerics and run a tiny fit before reporting ready.
    preload : sequence of str
        Further modules to import while warming up (those of registered methods).
    memory_limit : int or None
        ``RLIMIT_AS`` in bytes, set after warming up (None: unchanged).
    """
    # Ctrl-C in a terminal reaches the whole process group: the parent shuts the
    # workers down itself (JobManager.shutdown), so a worker must not die of it
    # with a KeyboardInterrupt traceback on the user's terminal.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _watch_parent()
    if threads is not None:
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(threads)
    if nice:
        try:
            os.nice(nice)
        except OSError:  # pragma: no cover - not permitted
            pass
    t_warm = time.perf_counter()
    if warm_up:
        try:
            _warm_up(preload)
        except Exception:  # noqa: BLE001 - a missing core shows up in the jobs instead
            pass
    if threads is not None:
        try:
            from threadpoolctl import threadpool_limits

            threadpool_limits(limits=threads)
        except Exception:  # noqa: BLE001 - best effort
            pass
    if memory_limit is not None:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = int(memory_limit) if hard == resource.RLIM_INFINITY else min(int(memory_limit), hard)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    now = time.perf_counter()
    try:
        _send(events, {"kind": "ready", "pid": os.getpid(),
                       "startup_seconds": now - _T0, "warmup_seconds": now - t_warm})
        while True:
            try:
                spec = tasks.recv()
            except (EOFError, OSError):
                break  # the parent has gone
            if spec is None:
                break
            run_job(spec, events, cancel, progress_interval)
    except (BrokenPipeError, EOFError, OSError):
        pass  # the parent has gone: nothing to report to
