"""The JobManager's supervisor: the one thread that owns all job state.

:class:`Supervisor` (a mixin of :class:`~app.jobs.manager.JobManager`) waits
on the workers' event pipes, their sentinels and a wake-up pipe; it handles
submits and cancels, worker messages (ready, progress, done, cancelled with or
without a partial model, failed) and deaths, dispatches queued runs FIFO to
idle workers, writes every state change to the store and then tells the
subscribers. Everything here runs on that thread (``_emit`` and ``_finish``
also from the manager's constructor and shutdown).
"""

from __future__ import annotations

import collections
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from typing import Any

from app.jobs.spawn import _Worker, close_worker, describe_exit
from app.jobs.spec import build_spec
from app.store.store import RunInfo, Store

log = logging.getLogger("app.jobs.manager")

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


class Supervisor:
    """The supervisor loop and its handlers (see the module docstring)."""

    # (set by JobManager.__init__)
    _store: Store
    _lock: threading.RLock
    _subscribers: list[Subscriber]
    _commands: queue.SimpleQueue[tuple[Any, ...]]
    _wake_r: Any
    _pending: collections.deque[_Job]
    _jobs: dict[int, _Job]
    _workers: list[_Worker | None]
    _startup_failures: int
    _finished: threading.Condition
    _ready: threading.Condition
    _stopping: bool
    startup_times: list[float]
    startup_timeout: float
    progress_write_interval: float
    cancel_grace: float
    n_workers: int

    def _spawn(self, index: int) -> _Worker:  # pragma: no cover - JobManager's
        raise NotImplementedError

    def _emit(self, run_id: int, kind: str, **fields: Any) -> None:
        event: Event = {
            "run_id": run_id, "kind": kind, "progress": None, "iteration": None, "cost": None,
            "residual": None, "n_features": None, "seconds": None, "message": None,
            "status": None, "primitive_id": None, "detail": None,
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
                       message=self._live_line(info), detail=info.get("detail"))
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
        exitcode = w.process.exitcode  # read before close_worker: a closed process object raises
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
        close_worker(w)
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
