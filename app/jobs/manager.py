"""JobManager: training runs in persistent warm worker processes.

Design
------
- ``n_workers`` worker processes (``multiprocessing`` *spawn* context) import
  numpy / scikit-learn / ``app.core`` once and run a tiny warm-up fit, then
  wait for jobs. Each worker has its own task pipe and event pipe (no shared
  queue locks, so killing one worker cannot wedge another).
- One supervisor thread in the parent owns all job state. It waits on the
  event pipes, the worker processes' sentinels and a wake-up pipe; it
  dispatches queued runs FIFO to idle workers, writes every state change to
  the store (the parent is the store's only writer for runs) and then calls
  the subscribers.
- ``spare_workers`` more warm processes wait idle (started once the first
  worker is warm), so after a worker is killed (a cancel that did not stop in
  time, SIGKILL, out of memory) the next run starts at once instead of
  waiting seconds for a new interpreter; at most ``n_workers`` runs train at
  the same time.
- Cancel is cooperative first (the fit callback returns False); a worker that
  has not answered within ``cancel_grace`` seconds is killed, the run marked
  cancelled and a fresh worker started.
- A worker that dies (SIGKILL, out of memory, a crash in native code) fails
  its run with the reason; a new worker is started. Exceptions raised by a
  method fail the run with the message; the worker lives on.
- On start, runs a previous server left ``running`` or ``queued`` are marked
  failed (see :meth:`app.store.Store.fail_interrupted_runs`); on
  :meth:`JobManager.shutdown`, queued and running runs are marked cancelled.

Modules: this one holds :class:`JobManager`'s public API and its start and
shutdown; :mod:`app.jobs.supervisor` the supervisor thread's loop and
handlers; :mod:`app.jobs.spawn` starting and closing worker processes (with
Ctrl-C held off while one starts, from any thread).

Event dicts passed to subscribers always have the keys ``run_id``, ``kind``
(``"started" | "progress" | "done" | "failed" | "cancelled"``), ``progress``
(0..100), ``iteration``, ``cost``, ``residual``, ``n_features``, ``seconds``,
``message``, ``status`` (the run's status after the event), ``primitive_id``
(``done`` only) and ``detail`` (``progress`` only: the history entry's
``detail``, a method's own extra, e.g. the improve job's per-rollout costs);
values that do not apply are None.
"""

from __future__ import annotations

import collections
import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.jobs.spawn import _Worker, close_worker, describe_exit, preload_modules, spawn_worker
from app.jobs.supervisor import (
    CANCELLED_KILLED,
    CANCELLED_PARTIAL,
    CANCELLED_QUEUED,
    CANCELLED_RUNNING,
    PARTIAL_GRACE,
    SHUTDOWN_QUEUED,
    SHUTDOWN_RUNNING,
    Event,
    Subscriber,
    Supervisor,
    _Job,
)
from app.store.store import TERMINAL_STATUSES, RunInfo, Store

log = logging.getLogger(__name__)

__all__ = [
    "CANCELLED_KILLED", "CANCELLED_PARTIAL", "CANCELLED_QUEUED", "CANCELLED_RUNNING", "PARTIAL_GRACE",
    "SHUTDOWN_QUEUED", "SHUTDOWN_RUNNING", "Event", "JobManager", "Subscriber", "describe_exit",
]

class JobManager(Supervisor):
    """Run training jobs from the store in warm worker processes.

    Parameters
    ----------
    store_path : str, Path or Store
        The session store file (the manager opens its own connection) or an
        open :class:`Store` to share.
    n_workers : int
        Number of runs trained at the same time (one per worker process).
    spare_workers : int
        Extra warm worker processes kept idle so a killed worker is replaced
        at once (0 to save memory).
    cancel_grace : float
        Seconds a worker gets to stop cooperatively before it is killed.
    threads : int or None
        BLAS thread limit per worker; default ``max(1, cpu_count - 1)``
        divided among the workers, so the dashboard keeps a core.
    warm_up : bool
        Let workers run a tiny fit on start (faster first job).
    memory_limit : int or None
        Address-space limit per worker in bytes (``RLIMIT_AS``): a fit that
        needs more fails with ``MemoryError`` instead of inviting the kernel's
        OOM killer. None: no limit.
    recover : bool
        Mark runs a previous server left running / queued as failed.

    Notes
    -----
    The manager starts its workers at once; :meth:`wait_ready` blocks until
    they are warm. Use as a context manager or call :meth:`shutdown`.
    """

    def __init__(
        self,
        store_path: str | Path | Store,
        *,
        n_workers: int = 1,
        spare_workers: int = 1,
        cancel_grace: float = 0.6,
        threads: int | None = None,
        warm_up: bool = True,
        recover: bool = True,
        memory_limit: int | None = None,
    ) -> None:
        if n_workers < 1:
            raise ValueError(f"n_workers must be >= 1, got {n_workers}")
        if isinstance(store_path, Store):
            self._store = store_path
            self._own_store = False
        else:
            self._store = Store(store_path)
            self._own_store = True
        self.store_path = self._store.path
        self.n_workers = int(n_workers)
        self.spare_workers = max(0, int(spare_workers))
        self.cancel_grace = float(cancel_grace)
        #: Seconds a new worker may take to become ready before it is killed.
        self.startup_timeout = 120.0
        #: Minimum seconds between progress writes to the store (events are not throttled).
        self.progress_write_interval = 0.25
        if threads is None:
            threads = max(1, ((os.cpu_count() or 2) - 1) // self.n_workers)
        self._threads = threads
        self._warm_up = warm_up
        self._memory_limit = memory_limit
        self._ctx = mp.get_context("spawn")
        self._lock = threading.RLock()
        self._subscribers: list[Subscriber] = []
        self._commands: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
        self._wake_r, self._wake_w = self._ctx.Pipe(duplex=False)
        self._pending: collections.deque[_Job] = collections.deque()
        self._jobs: dict[int, _Job] = {}  # pending or running
        self._workers: list[_Worker | None] = [None] * (self.n_workers + self.spare_workers)
        self._startup_failures = 0
        self._finished = threading.Condition(self._lock)
        self._ready = threading.Condition(self._lock)
        self._stopping = False
        self._stopped = False
        self.startup_times: list[float] = []  # spawn -> ready, seconds, per worker start
        if recover:
            for run_id in self._store.fail_interrupted_runs():
                log.warning("run %d was left unfinished by a previous server: marked failed", run_id)
        self._preload = preload_modules()
        for i in range(self.n_workers):  # spares follow once one worker is warm
            self._spawn(i)
        self._thread = threading.Thread(target=self._loop, name="lsdp-jobs", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ public API

    def __enter__(self) -> JobManager:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    @property
    def store(self) -> Store:
        """The store the manager writes to."""
        return self._store

    def submit(self, run_id: int) -> None:
        """Queue run ``run_id`` (status ``"queued"``, created by ``store.create_run``).

        FIFO; returns at once. A run whose spec cannot be built (unknown
        method, missing demonstration, bad option) ends ``"failed"`` with the
        reason rather than raising here.

        Raises
        ------
        KeyError
            No such run.
        ValueError
            The run is not queued (already running or finished).
        """
        run = self._store.get_run(run_id)
        if run.status != "queued":
            raise ValueError(
                f"run {run_id} is {run.status}; only queued runs can be submitted "
                "(create a new run to train again)"
            )
        self._command("submit", int(run_id), time.time(), time.perf_counter())

    def train(
        self,
        method: str,
        lambda1: float,
        lambda2: float,
        demo_ids: list[int],
        options: dict[str, Any] | None = None,
    ) -> int:
        """``store.create_run(...)`` then :meth:`submit`; returns the run id."""
        run_id = self._store.create_run(method, lambda1, lambda2, demo_ids, options or {})
        self.submit(run_id)
        return run_id

    def cancel(self, run_id: int, *, keep_partial: bool = False) -> None:
        """Cancel run ``run_id``: a queued run at once, a running one within ~1 s.

        The run ends ``"cancelled"``. With ``keep_partial`` a running fit stops at
        its next iteration and the model reached so far is stored as the run's
        primitive (a note in it says so; ``RunInfo.is_partial``), as ``lsdp train
        --keep-partial`` does; the worker then gets :data:`PARTIAL_GRACE` seconds.
        Cancelling a finished or unknown run, or after :meth:`shutdown`, does nothing.
        """
        try:
            self._command("cancel", int(run_id), bool(keep_partial))
        except RuntimeError:
            pass  # shut down: every run is finished already

    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Call ``callback(event)`` on every job event; returns an unsubscribe function.

        Callbacks run on the manager's thread after the store has been
        written; keep them short (an exception is logged and ignored).
        """
        with self._lock:
            self._subscribers.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._subscribers:
                    self._subscribers.remove(callback)

        return unsubscribe

    def wait(self, run_id: int, timeout: float | None = None) -> RunInfo:
        """Block until run ``run_id`` is finished (or ``timeout`` s passed); return it."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._finished:
            while True:
                run = self._store.get_run(run_id)
                if run.status in TERMINAL_STATUSES and run_id not in self._jobs:
                    return run
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return run
                self._finished.wait(0.5 if remaining is None else min(0.5, remaining))

    def wait_ready(self, timeout: float | None = None, *, spares: bool = False) -> bool:
        """Block until ``n_workers`` workers (plus the spares) are warm and idle.

        Returns True when they are, False after ``timeout`` seconds.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        wanted = self.n_workers + (self.spare_workers if spares else 0)
        with self._ready:
            while True:
                idle = sum(1 for w in self._workers if w is not None and w.state == "idle")
                if idle >= wanted:
                    return True
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                self._ready.wait(0.5 if remaining is None else min(0.5, remaining))

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the live workers (for monitoring, and the kill test)."""
        with self._lock:
            return [int(w.pid) for w in self._workers
                    if w is not None and w.state != "dead" and w.pid is not None]

    def worker_pid(self, run_id: int) -> int | None:
        """Process id of the worker running ``run_id``, or None."""
        with self._lock:
            for w in self._workers:
                if w is not None and w.run_id == run_id and w.state == "busy" and w.pid:
                    return int(w.pid)
        return None

    def queued(self) -> list[int]:
        """Run ids waiting for a worker, in order."""
        with self._lock:
            return [j.run_id for j in self._pending]

    def running(self) -> list[int]:
        """Run ids being trained now."""
        with self._lock:
            return [w.run_id for w in self._workers
                    if w is not None and w.state == "busy" and w.run_id is not None]

    def shutdown(self, timeout: float = 3.0) -> None:
        """Stop: cancel queued and running runs, stop the workers (idempotent)."""
        with self._lock:
            if self._stopped:
                return
        self._command("shutdown")
        self._thread.join(timeout)
        with self._lock:
            workers = [w for w in self._workers if w is not None]
        for w in workers:  # the loop has asked them to stop; make sure
            if w.closed:
                continue
            w.process.join(max(0.1, timeout / 2))
            if w.process.is_alive():
                w.process.kill()
                w.process.join(1.0)
            close_worker(w)
        with self._lock:
            self._stopped = True
        for conn in (self._wake_r, self._wake_w):
            conn.close()
        if self._own_store:
            self._store.close()

    # ------------------------------------------------------------------ internals

    def _command(self, *cmd: Any) -> None:
        with self._lock:
            if self._stopped or (self._stopping and cmd[0] != "shutdown"):
                raise RuntimeError("JobManager is shut down")
        self._commands.put(cmd)
        try:
            self._wake_w.send_bytes(b"!")
        except OSError:  # pragma: no cover - closing
            pass

    def _spawn(self, index: int) -> _Worker:
        w = spawn_worker(self._ctx, index, threads=self._threads, warm_up=self._warm_up,
                         preload=self._preload, memory_limit=self._memory_limit)
        with self._lock:
            self._workers[index] = w
        return w
