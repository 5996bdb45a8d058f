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

Event dicts passed to subscribers always have the keys ``run_id``, ``kind``
(``"started" | "progress" | "done" | "failed" | "cancelled"``), ``progress``
(0..100), ``iteration``, ``cost``, ``residual``, ``n_features``, ``seconds``,
``message``, ``status`` (the run's status after the event) and ``primitive_id``
(``done`` only); values that do not apply are None.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import multiprocessing as mp
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, Iterator

from app.jobs.spec import build_spec
from app.store.store import TERMINAL_STATUSES, RunInfo, Store

log = logging.getLogger(__name__)

Event = dict[str, Any]
Subscriber = Callable[[Event], Any]

#: Error texts written to runs.
SHUTDOWN_RUNNING = "server shut down while running"
SHUTDOWN_QUEUED = "server shut down before the run started"
CANCELLED_RUNNING = "cancelled by the user"
CANCELLED_QUEUED = "cancelled by the user before it started"
CANCELLED_KILLED = "cancelled by the user (worker did not stop within {grace:.2g} s and was killed)"
CANCELLED_PARTIAL = "cancelled by the user; partial model kept (the best reached so far)"
#: Seconds a worker gets to hand over its partial model before it is killed.
PARTIAL_GRACE = 10.0


def describe_exit(exitcode: int | None) -> str:
    """Human-readable reason for a worker's exit code."""
    if exitcode is None:
        return "worker process stopped responding"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = " (out of memory, or killed by another process)" if -exitcode == signal.SIGKILL else ""
        return f"worker process was killed by {name}{hint}"
    return f"worker process exited with code {exitcode}"


@dataclass
class _Worker:
    index: int
    process: Any
    tasks: Connection  # parent end, send
    events: Connection  # parent end, recv
    cancel: Any  # shared int
    spawned: float
    state: str = "starting"  # starting | idle | busy | dead
    pid: int | None = None
    run_id: int | None = None
    run_started: float = 0.0
    cancel_deadline: float | None = None
    cancel_reason: str = ""
    events_open: bool = True
    closed: bool = False
    startup_seconds: float | None = None


@dataclass
class _Job:
    run_id: int
    submitted: float  # time.time()
    submitted_perf: float  # perf_counter
    history: list[dict[str, Any]] = field(default_factory=list)
    spec_seconds: float = 0.0
    warm_start_run: int | None = None
    notes: list[str] = field(default_factory=list)
    last_write: float = 0.0  # perf_counter of the last progress write to the store


_main_lock = threading.Lock()


@contextlib.contextmanager
def _no_main_reimport() -> Iterator[None]:
    """Spawn a worker without multiprocessing's re-import of ``__main__``.

    A worker needs only :mod:`app.jobs.worker` (and the method modules it
    imports by path); re-running the parent's main module in it (the whole
    dashboard for ``python -m app.ui.server``) costs seconds of start-up, during
    which a Ctrl-C to the process group kills it with a traceback. The spawn
    reads ``__main__.__spec__`` / ``__file__`` while it prepares the child; they
    are hidden for that moment and restored.
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    with _main_lock:
        spec = getattr(main, "__spec__", None)
        has_file = "__file__" in vars(main)
        path = vars(main).get("__file__")
        try:
            main.__spec__ = None
            if has_file:
                del main.__file__
            yield
        finally:
            main.__spec__ = spec
            if has_file:
                main.__file__ = path


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored in this process for the block (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class JobManager:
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
        self._preload = self._preload_modules()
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
            self._close_worker(w)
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

    @staticmethod
    def _preload_modules() -> list[str]:
        """Modules of the registered methods, imported by workers while warming up."""
        from app.jobs.spec import registered_methods

        return sorted({path.partition(":")[0] for path in registered_methods().values()})

    def _spawn(self, index: int) -> _Worker:
        from app.jobs.worker import worker_main

        task_r, task_w = self._ctx.Pipe(duplex=False)
        event_r, event_w = self._ctx.Pipe(duplex=False)
        cancel = self._ctx.RawValue("q", 0)
        proc = self._ctx.Process(
            target=worker_main,
            args=(task_r, event_w, cancel),
            kwargs={"threads": self._threads, "warm_up": self._warm_up,
                    "preload": self._preload, "memory_limit": self._memory_limit},
            name=f"lsdp-worker-{index}",
            daemon=True,
        )
        # Ctrl-C goes to the whole process group; a worker still starting (re-importing
        # modules before worker_main can ignore SIGINT) would die with a traceback. An
        # ignored signal stays ignored across fork + exec: start the child with SIGINT
        # ignored (worker_main keeps it so; the parent stops its workers). Only the main
        # thread may change a disposition; a respawn from another thread starts as before.
        with _sigint_ignored(), _no_main_reimport():
            proc.start()
        task_r.close()  # the child has its copies
        event_w.close()
        w = _Worker(index=index, process=proc, tasks=task_w, events=event_r, cancel=cancel,
                    spawned=time.perf_counter(), pid=proc.pid)
        with self._lock:
            self._workers[index] = w
        return w

    @staticmethod
    def _close_worker(w: _Worker) -> None:
        if w.closed:
            return
        w.closed = True
        for conn in (w.tasks, w.events):
            try:
                conn.close()
            except OSError:
                pass
        try:
            w.process.close()
        except ValueError:  # still running
            pass

    def _emit(self, run_id: int, kind: str, **fields: Any) -> None:
        event: Event = {
            "run_id": run_id, "kind": kind, "progress": None, "iteration": None, "cost": None,
            "residual": None, "n_features": None, "seconds": None, "message": None,
            "status": None, "primitive_id": None,
        }
        event.update(fields)
        with self._lock:
            subscribers = list(self._subscribers)
        for cb in subscribers:
            try:
                cb(dict(event))
            except Exception:  # noqa: BLE001 - a subscriber must not stop the manager
                log.exception("job event subscriber %r failed", cb)

    def _notify_finished(self) -> None:
        with self._finished:
            self._finished.notify_all()

    # --- the supervisor loop

    def _loop(self) -> None:
        while True:
            try:
                if self._step():
                    return
            except Exception:  # noqa: BLE001 - the supervisor never dies
                log.exception("job manager loop error")
                time.sleep(0.05)

    def _step(self) -> bool:
        """One round of the loop; True when shut down."""
        with self._lock:
            workers = [w for w in self._workers if w is not None and w.state != "dead"]
        handles: list[Any] = [self._wake_r]
        for w in workers:
            if w.events_open:
                handles.append(w.events)
            handles.append(w.process.sentinel)
        now = time.perf_counter()
        deadlines = [w.cancel_deadline for w in workers if w.cancel_deadline is not None]
        timeout = 0.5 if not deadlines else max(0.0, min(deadlines) - now)
        ready = wait(handles, timeout)
        if self._wake_r in ready:
            while self._wake_r.poll():
                self._wake_r.recv_bytes()
        # 1. worker messages (before deaths: a "done" sent just before exit counts)
        for w in workers:
            if w.events_open and (w.events in ready or w.process.sentinel in ready):
                self._drain(w)
        # 2. commands
        stop = False
        while True:
            try:
                cmd = self._commands.get_nowait()
            except queue.Empty:
                break
            if cmd[0] == "submit":
                self._on_submit(cmd[1], cmd[2], cmd[3])
            elif cmd[0] == "cancel":
                self._on_cancel(cmd[1], keep_partial=bool(cmd[2]) if len(cmd) > 2 else False)
            elif cmd[0] == "shutdown":
                stop = True
        if stop:
            self._on_shutdown()
            return True
        # 3. deaths and overdue cancels
        now = time.perf_counter()
        for w in workers:
            if w.state == "dead":
                continue
            if w.process.exitcode is not None:
                self._drain(w)
                self._on_death(w)
            elif w.cancel_deadline is not None and now >= w.cancel_deadline:
                self._kill_for_cancel(w)
            elif w.state == "starting" and now - w.spawned > self.startup_timeout:
                log.error("worker %s did not become ready within %.0f s: killed", w.pid,
                          self.startup_timeout)
                w.process.kill()  # its death is handled on the next round
        # 4. dispatch
        self._dispatch()
        return False

    def _drain(self, w: _Worker) -> None:
        while w.events_open:
            try:
                if not w.events.poll():
                    return
                msg = w.events.recv()
            except (EOFError, OSError):
                w.events_open = False
                return
            except Exception as exc:  # noqa: BLE001 - a truncated or unpicklable message
                log.warning("worker %s sent an unreadable message: %s", w.pid, exc)
                w.events_open = False
                return
            self._on_message(w, msg)

    # --- handlers (supervisor thread only)

    def _on_submit(self, run_id: int, submitted: float, submitted_perf: float) -> None:
        if run_id in self._jobs:
            return  # already queued or running
        job = _Job(run_id=run_id, submitted=submitted, submitted_perf=submitted_perf)
        with self._lock:
            self._jobs[run_id] = job
            self._pending.append(job)
        if all(w is None or w.state == "dead" for w in self._workers):
            self._startup_failures = 0
            for i, w in enumerate(self._workers):
                if w is None or w.state == "dead":
                    self._spawn(i)

    def _on_cancel(self, run_id: int, *, keep_partial: bool = False) -> None:
        job = self._jobs.get(run_id)
        if job is None:
            run = self._try_get_run(run_id)
            if run is not None and run.status == "queued":  # created, never submitted
                self._finish(run_id, "cancelled", error=CANCELLED_QUEUED, job=None)
            return
        if job in self._pending:
            with self._lock:
                self._pending.remove(job)
            self._finish(run_id, "cancelled", error=CANCELLED_QUEUED, job=job)
            return
        for w in self._workers:
            if w is not None and w.state == "busy" and w.run_id == run_id:
                if keep_partial and w.cancel.value != -run_id:  # also after a plain cancel still pending
                    w.cancel.value = -run_id
                    w.cancel_deadline = time.perf_counter() + max(self.cancel_grace, PARTIAL_GRACE)
                    w.cancel_reason = CANCELLED_RUNNING
                elif w.cancel_deadline is None:
                    w.cancel.value = run_id
                    w.cancel_deadline = time.perf_counter() + self.cancel_grace
                    w.cancel_reason = CANCELLED_RUNNING
                return

    def _on_message(self, w: _Worker, msg: dict[str, Any]) -> None:
        kind = msg.get("kind")
        if kind == "ready":
            w.state = "idle"
            w.startup_seconds = time.perf_counter() - w.spawned
            self.startup_times.append(w.startup_seconds)
            self._startup_failures = 0
            if not self._stopping:
                for i, other in enumerate(self._workers):
                    if other is None:  # the spares start once one worker is warm
                        self._spawn(i)
            with self._ready:
                self._ready.notify_all()
            return
        run_id = msg.get("run_id")
        job = self._jobs.get(run_id) if isinstance(run_id, int) else None
        if job is None or w.run_id != run_id:
            return  # stale (e.g. a run already marked cancelled)
        if kind == "started":
            return
        if kind == "progress":
            info = msg.get("info", {})
            job.history.append(info)
            progress = info.get("progress")
            now = time.perf_counter()
            if now - job.last_write >= self.progress_write_interval:
                # the store (and data_version) at a few Hz; subscribers get every event
                job.last_write = now
                self._safe_update(run_id, progress=progress, history=job.history)
            self._emit(run_id, "progress", **self._info_fields(info), status="running",
                       message=self._live_line(info))
            return
        history = msg.get("history") or job.history
        job.history = history
        timings = self._timings(job, w, msg.get("fit_seconds"))
        if kind == "done":
            self._release(w)
            saved = False
            try:
                # The primitive and the "done" status in one transaction: no reader sees a done
                # run without its primitive. Subscribers run after it (in _finish), not inside.
                with self._store.transaction():
                    prim_id = self._store.save_primitive(run_id, msg["primitive_json"])
                    saved = True
                    self._store.update_run(run_id, status="done", history=history,
                                           timings=timings, progress=100.0)
            except Exception as exc:  # noqa: BLE001 - an invalid primitive fails the run
                what = "could not store the run's result" if saved else \
                    "the method returned an invalid primitive"
                self._finish(run_id, "failed", error=f"{what}: {exc}",
                             job=job, history=history, timings=timings)
                return
            last = history[-1] if history else {}
            notes = msg.get("notes") or []
            self._finish(run_id, "done", job=job, stored=True, progress=100.0, primitive_id=prim_id,
                         message=f"done in {timings.get('total', 0):.2f} s"
                         + (f", {last.get('n_features')} features" if "n_features" in last else "")
                         + ("".join(f"; {n}" for n in notes)),
                         info=last)
        elif kind == "cancelled":
            reason = w.cancel_reason or CANCELLED_RUNNING
            self._release(w)
            if msg.get("partial_json"):
                self._keep_partial(run_id, str(msg["partial_json"]), job, history, timings)
                return
            self._finish(run_id, "cancelled", error=reason, job=job, history=history,
                         timings=timings)
        elif kind == "failed":
            self._release(w)
            message = str(msg.get("message", "failed"))
            if msg.get("traceback"):
                log.info("run %d failed in the worker:\n%s", run_id, msg["traceback"])
            self._finish(run_id, "failed", error=message, job=job, history=history,
                         timings=timings)

    def _keep_partial(self, run_id: int, text: str, job: _Job, history: list[dict[str, Any]],
                      timings: dict[str, Any]) -> None:
        """Store a cancelled fit's partial model with the run (status "cancelled")."""
        try:
            with self._store.transaction():
                prim_id = self._store.save_primitive(run_id, text)
                self._store.update_run(run_id, status="cancelled", error=CANCELLED_PARTIAL,
                                       history=history, timings=timings)
        except Exception as exc:  # noqa: BLE001 - an unusable partial model: cancelled without it
            self._finish(run_id, "cancelled", error=f"{CANCELLED_RUNNING} (partial model not kept: {exc})",
                         job=job, history=history, timings=timings)
            return
        self._finish(run_id, "cancelled", job=job, stored=True, primitive_id=prim_id,
                     message=CANCELLED_PARTIAL, info=history[-1] if history else {})

    def _release(self, w: _Worker) -> None:
        w.state = "idle"
        w.run_id = None
        w.cancel_deadline = None
        w.cancel_reason = ""
        w.cancel.value = 0

    def _on_death(self, w: _Worker) -> None:
        if w.state == "dead":
            return
        was_starting = w.state == "starting"
        exitcode = w.process.exitcode  # read before _close_worker: a closed process object raises
        reason = describe_exit(exitcode)
        run_id = w.run_id
        w.state = "dead"
        if run_id is not None and run_id in self._jobs:
            job = self._jobs[run_id]
            timings = self._timings(job, w, time.perf_counter() - w.run_started)
            if w.cancel_deadline is not None:
                self._finish(run_id, "cancelled", error=w.cancel_reason or CANCELLED_RUNNING,
                             job=job, timings=timings)
            else:
                self._finish(run_id, "failed", error=reason, job=job, timings=timings)
        self._close_worker(w)
        if self._stopping:
            return
        if was_starting:
            self._startup_failures += 1
            if exitcode == 1:
                reason += " while starting; see its traceback on stderr"
            log.error("worker %s could not start: %s", w.pid, reason)
        if self._startup_failures >= 3 * len(self._workers):
            # Do not spin: fail what waits; the next submit tries again.
            while self._pending:
                job = self._pending.popleft()
                self._finish(job.run_id, "failed", job=job,
                             error=f"no worker process could start ({reason})")
            return
        self._spawn(w.index)

    def _kill_for_cancel(self, w: _Worker) -> None:
        w.process.kill()
        w.process.join(1.0)
        self._drain(w)  # a cooperative answer may have arrived meanwhile
        if w.state == "busy":
            w.cancel_reason = CANCELLED_KILLED.format(grace=self.cancel_grace)
        if w.process.exitcode is not None:
            self._on_death(w)

    def _dispatch(self) -> None:
        while self._pending:
            idle = [w for w in self._workers if w is not None and w.state == "idle"]
            busy = sum(1 for w in self._workers if w is not None and w.state == "busy")
            if not idle or busy >= self.n_workers:
                return
            w = idle[0]
            with self._lock:
                job = self._pending.popleft()
            t0 = time.perf_counter()
            try:
                run = self._store.get_run(job.run_id)
                if run.status != "queued":
                    with self._lock:
                        self._jobs.pop(job.run_id, None)
                    continue
                spec = build_spec(self._store, run)
            except Exception as exc:  # noqa: BLE001 - a bad spec fails the run, not the manager
                self._finish(job.run_id, "failed", error=str(exc) if isinstance(exc, (ValueError, KeyError)) else f"{type(exc).__name__}: {exc}", job=job)
                continue
            job.spec_seconds = time.perf_counter() - t0
            job.warm_start_run = spec.warm_start_run if spec.warm_start_json else None
            job.notes = list(spec.notes)
            w.state = "busy"
            w.run_id = job.run_id
            w.run_started = time.perf_counter()
            w.cancel.value = 0
            try:
                w.tasks.send(spec)
            except (OSError, ValueError) as exc:
                # The worker died between checks: fail nothing yet, requeue the job.
                log.warning("could not send run %d to worker %s: %s", job.run_id, w.pid, exc)
                w.run_id = None
                with self._lock:
                    self._pending.appendleft(job)
                w.state = "busy"  # _on_death will handle it on the next round
                return
            self._safe_update(job.run_id, status="running", progress=0.0)
            self._emit(job.run_id, "started", progress=0.0, status="running",
                       message=f"started on worker pid {w.pid}"
                       + ("".join(f"; {n}" for n in spec.notes)))

    def _on_shutdown(self) -> None:
        self._stopping = True
        while self._pending:
            job = self._pending.popleft()
            self._finish(job.run_id, "cancelled", error=SHUTDOWN_QUEUED, job=job)
        for w in self._workers:
            if w is None or w.state == "dead":
                continue
            if w.state == "busy" and w.run_id is not None:
                w.cancel.value = w.run_id
                job = self._jobs.get(w.run_id)
                if job is not None:
                    self._finish(w.run_id, "cancelled", error=SHUTDOWN_RUNNING, job=job,
                                 timings=self._timings(job, w, time.perf_counter() - w.run_started))
                w.run_id = None
            try:
                w.tasks.send(None)
            except (OSError, ValueError):
                pass
            if w.state == "busy":
                w.process.kill()
            w.state = "dead"

    # --- helpers

    def _try_get_run(self, run_id: int) -> RunInfo | None:
        try:
            return self._store.get_run(run_id)
        except KeyError:
            return None

    def _safe_update(self, run_id: int, **fields: Any) -> None:
        try:
            self._store.update_run(run_id, **fields)
        except Exception:  # noqa: BLE001 - the run may have been deleted
            log.exception("could not update run %d", run_id)

    def _timings(self, job: _Job, w: _Worker, fit_seconds: float | None) -> dict[str, Any]:
        now = time.perf_counter()
        timings: dict[str, Any] = {
            "queued": max(0.0, w.run_started - job.submitted_perf) if w.run_started else None,
            "spec": job.spec_seconds,
            "fit": fit_seconds,
            "total": now - job.submitted_perf,
            "worker_pid": w.pid,
        }
        if fit_seconds is not None and w.run_started:
            timings["overhead"] = max(0.0, (now - w.run_started) - float(fit_seconds))
        if job.warm_start_run is not None:
            timings["warm_start_run"] = job.warm_start_run
        return timings

    @staticmethod
    def _info_fields(info: dict[str, Any]) -> dict[str, Any]:
        return {k: info.get(k) for k in ("progress", "iteration", "cost", "residual",
                                         "n_features", "seconds")}

    @staticmethod
    def _live_line(info: dict[str, Any]) -> str:
        parts = []
        if info.get("iteration") is not None:
            parts.append(f"iteration {info['iteration']}")
        if info.get("n_features") is not None:
            parts.append(f"{info['n_features']} features")
        for key in ("cost", "residual"):
            v = info.get(key)
            if isinstance(v, (int, float)):
                parts.append(f"{key} {v:.4g}")
        return ", ".join(parts)

    def _finish(
        self,
        run_id: int,
        status: str,
        *,
        job: _Job | None,
        error: str | None = None,
        history: list[dict[str, Any]] | None = None,
        timings: dict[str, Any] | None = None,
        progress: float | None = None,
        primitive_id: int | None = None,
        message: str | None = None,
        info: dict[str, Any] | None = None,
        stored: bool = False,
    ) -> None:
        """Write the run's final state (unless ``stored``: written already), then tell
        the subscribers and :meth:`wait`."""
        if not stored:
            if timings is None and job is not None:
                timings = {"queued": None, "fit": None,
                           "total": time.perf_counter() - job.submitted_perf}
            self._safe_update(run_id, status=status, error=error, history=history,
                              timings=timings, progress=progress)
        with self._lock:
            self._jobs.pop(run_id, None)
        fields = self._info_fields(info or {})
        fields["progress"] = progress if progress is not None else fields["progress"]
        self._emit(run_id, status, **fields, status=status,
                   message=message if message is not None else error,
                   primitive_id=primitive_id)
        self._notify_finished()
