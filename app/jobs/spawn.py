"""Starting and closing the JobManager's worker processes.

:func:`spawn_worker` starts one warm worker (:func:`app.jobs.worker.worker_main`)
with its task pipe, event pipe and shared cancel flag, without
multiprocessing's re-import of the parent's ``__main__`` and with Ctrl-C held
off while it starts (:func:`_sigint_ignored`); :func:`close_worker` closes what
the parent holds of a dead one; :func:`describe_exit` says why one ended.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any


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
    """Ctrl-C held off from a child started in the block.

    Ctrl-C goes to the whole process group; a worker still starting (importing
    modules before :func:`~app.jobs.worker.worker_main` ignores SIGINT) would
    die with a traceback. From the main thread SIGINT is ignored for the block
    (an ignored signal stays ignored across fork + exec). Only the main thread
    may change a disposition, so from another thread (spares and respawns, on
    the manager's thread) SIGINT is blocked in that thread for the block: the
    child inherits the blocked mask across exec, and a Ctrl-C meanwhile stays
    pending in it until worker_main ignores SIGINT (which discards it). The
    parent's handler is never changed from another thread, and its other
    threads still take a Ctrl-C.
    """
    if threading.current_thread() is not threading.main_thread():
        if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
            yield
            return
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def preload_modules() -> list[str]:
    """Modules of the registered methods, imported by workers while warming up."""
    from app.jobs.spec import registered_methods

    return sorted({path.partition(":")[0] for path in registered_methods().values()})


def spawn_worker(mp_ctx: Any, index: int, *, threads: int, warm_up: bool, preload: list[str],
                 memory_limit: int | None) -> _Worker:
    """Start worker ``index`` (a ``multiprocessing`` spawn context's process) and
    return the parent's handle of it (state ``"starting"`` until it says ready)."""
    from app.jobs.worker import worker_main

    task_r, task_w = mp_ctx.Pipe(duplex=False)
    event_r, event_w = mp_ctx.Pipe(duplex=False)
    cancel = mp_ctx.RawValue("q", 0)
    proc = mp_ctx.Process(
        target=worker_main,
        args=(task_r, event_w, cancel),
        kwargs={"threads": threads, "warm_up": warm_up, "preload": preload, "memory_limit": memory_limit},
        name=f"lsdp-worker-{index}",
        daemon=True,
    )
    # A worker still starting must not die of a Ctrl-C to the group (worker_main then
    # keeps SIGINT ignored; the parent stops its workers): see _sigint_ignored.
    with _sigint_ignored(), _no_main_reimport():
        proc.start()
    task_r.close()  # the child has its copies
    event_w.close()
    return _Worker(index=index, process=proc, tasks=task_w, events=event_r, cancel=cancel,
                   spawned=time.perf_counter(), pid=proc.pid)


def close_worker(w: _Worker) -> None:
    """Close the parent's ends of a worker's pipes and its process object (once)."""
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
