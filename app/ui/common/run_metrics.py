"""Table-1 numbers of a run recomputed on a demonstration (never the numbers
a model file carries: defect 6).

They are computed once per run and demonstration window and cached in the
run's store row (``runs.metrics``, see :meth:`app.store.Store.set_run_metrics`),
so a store of 500 runs lists its table from one query: a refresh evaluates
at most :data:`SYNC_MAX` primitives itself (a run that just finished, a
trimmed window) and leaves the rest to one background thread, which writes
them to the store in batches (every view then redraws from the store).
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from app.ui.common.clips import demo_column, evaluate_on, to_robot_order

#: Missing metrics one refresh computes itself (the rest: the background thread).
SYNC_MAX = 8
#: Seconds between two batched writes of background-computed metrics.
WRITE_EVERY_S = 0.5

Window = tuple[int, int]


def demo_windows(store: Any) -> dict[int, Window]:
    """``{demo_id: (start, stop)}`` of every demonstration (one query)."""
    return {int(d.id): (int(d.start), int(d.stop)) for d in store.list_demonstrations()}


def target_demo(run: Any, demo_id: int | None) -> int | None:
    """The demonstration a run's numbers are measured on: ``demo_id`` when the
    run used it (or has none: an uploaded model), else its first one."""
    ids = list(getattr(run, "demo_ids", ()) or ())
    if demo_id is not None and (demo_id in ids or not ids):
        return int(demo_id)
    return int(ids[0]) if ids else None


_MISSING = object()


def stored(run: Any, demo_id: int, window: Window) -> Any:
    """The cached numbers of ``run`` on ``demo_id`` at ``window``: a dict, None
    (the primitive cannot play it), or ``_MISSING`` (not cached, or another window)."""
    entry = (getattr(run, "metrics", None) or {}).get(str(demo_id))
    if not isinstance(entry, dict) or (entry.get("start"), entry.get("stop")) != tuple(window):
        return _MISSING
    return None if entry.get("none") else entry


def compute(ctx: Any, run: Any, demo_id: int, window: Window) -> dict[str, Any]:
    """Evaluate ``run``'s primitive on demonstration ``demo_id`` (its ``window``).

    Returns the entry the store caches: ``start``, ``stop`` and
    ``n_parameters``, ``parameters`` (label), ``residual_norm`` [rad],
    ``acceleration_norm`` [rad/s²]; or ``{"start", "stop", "none": True}``
    when there is no primitive or it cannot play the demonstration.
    """
    key = ("run", int(run.id), "metrics", int(demo_id), *window)

    def work() -> dict[str, Any]:
        from app.core.model import metrics

        head: dict[str, Any] = {"start": int(window[0]), "stop": int(window[1])}
        prim = ctx.primitive(int(run.id))
        if prim is None:
            return {**head, "none": True}
        try:
            demo = ctx.store.get_demonstration(int(demo_id))
            q = to_robot_order(demo.q, demo.joint_names, ctx.robot, f"demonstration {demo_id}")
            t = np.asarray(demo.t, dtype=np.float64)
            col = demo_column(prim, list(run.demo_ids), int(demo_id), demo)
            qh, acc = evaluate_on(prim, t, col, ctx.robot)
        except (KeyError, ValueError):
            return {**head, "none": True}
        return {
            **head,
            "n_parameters": int(metrics.n_parameters(prim)),
            "parameters": metrics.parameter_label(prim),
            "residual_norm": float(np.linalg.norm(q - qh)),
            "acceleration_norm": float(np.linalg.norm(acc)),
        }

    result: dict[str, Any] = ctx.memo(key, work)
    return result


def _persist(ctx: Any, found: dict[int, dict[str, dict[str, Any]]]) -> None:
    if not found:
        return
    try:
        ctx.store.set_run_metrics(found)
    except Exception:  # a read-only or closed store: the in-process memo still has them
        pass


def _has_result(run: Any) -> bool:
    return run.status == "done" or (run.status == "cancelled" and run.primitive_id is not None)


def metrics_for(ctx: Any, runs: Iterable[Any], demo_id: int | None,
                windows: dict[int, Window] | None = None, *, sync_max: int = SYNC_MAX) -> dict[int, dict[str, Any]]:
    """Table-1 numbers of ``runs`` (each on :func:`target_demo`), ``{run_id: numbers}``.

    Cached numbers come from the runs' rows; up to ``sync_max`` missing ones
    are computed here (and stored), the others are queued for the background
    thread and absent from the result until it has stored them.
    """
    windows = demo_windows(ctx.store) if windows is None else windows
    out: dict[int, dict[str, Any]] = {}
    found: dict[int, dict[str, dict[str, Any]]] = {}
    later: list[tuple[Any, int, Window]] = []
    for run in runs:
        if not _has_result(run):
            continue
        target = target_demo(run, demo_id)
        window = windows.get(target) if target is not None else None
        if window is None:
            continue
        hit = stored(run, target, window)
        if hit is _MISSING:
            if len(found) >= sync_max:
                later.append((run, target, window))
                continue
            entry = compute(ctx, run, target, window)
            found[int(run.id)] = {str(target): entry}
            hit = None if entry.get("none") else entry
        if hit is not None:
            out[int(run.id)] = hit
    _persist(ctx, found)
    if later:
        background(ctx).request(later)
    return out


def demo_metrics(ctx: Any, run_id: int, demo_id: int, run: Any = None) -> dict[str, Any] | None:
    """Parameters, residual norm [rad] and acceleration norm [rad/s²] of run
    ``run_id``'s primitive on demonstration ``demo_id`` (its current window),
    from the cache or computed now (and cached).

    Returns None when the run has no primitive, the demonstration is gone or
    the primitive cannot play it (other joints).
    """
    store = ctx.store
    window = demo_windows(store).get(int(demo_id))
    if window is None:
        return None
    try:
        run = store.get_run(int(run_id)) if run is None else run
    except KeyError:
        return None
    hit = stored(run, int(demo_id), window)
    if hit is not _MISSING:
        return hit  # type: ignore[no-any-return]
    entry = compute(ctx, run, int(demo_id), window)
    _persist(ctx, {int(run.id): {str(int(demo_id)): entry}})
    return None if entry.get("none") else entry


def run_metrics(ctx: Any, run: Any, demo_id: int | None = None) -> dict[str, Any] | None:
    """:func:`demo_metrics` on :func:`target_demo` (``demo_id`` when the run
    used it, else its first demonstration; an uploaded model: ``demo_id``).
    None when there is nothing to measure on."""
    target = target_demo(run, demo_id)
    if target is None:
        return None
    return demo_metrics(ctx, int(run.id), int(target), run=run)


class BackgroundMetrics:
    """One thread computing queued metrics; stores them in batches."""

    def __init__(self, ctx: Any) -> None:
        self.ctx = ctx
        self._lock = threading.Lock()
        self._queue: dict[tuple[int, int, Window], Any] = {}
        self._busy = False
        self._closed = False
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-metrics")

    def request(self, items: list[tuple[Any, int, Window]]) -> None:
        """Queue ``(run, demo_id, window)`` items (repeats are ignored)."""
        with self._lock:
            if self._closed:
                return
            for run, demo_id, window in items:
                self._queue.setdefault((int(run.id), int(demo_id), tuple(window)), run)
            if self._busy or not self._queue:
                return
            self._busy = True
        try:
            self._pool.submit(self._work)
        except RuntimeError:  # closed
            pass

    def _work(self) -> None:
        found: dict[int, dict[str, dict[str, Any]]] = {}
        last = time.monotonic()
        while True:
            with self._lock:
                if self._closed or not self._queue:
                    break
                (run_id, demo_id, window), run = self._queue.popitem()
            wait = getattr(self.ctx, "wait_quiet", None)
            if wait is not None:  # (a pause in the GUI callbacks first)
                wait()
            try:
                found.setdefault(run_id, {})[str(demo_id)] = compute(self.ctx, run, demo_id, window)
            except Exception:
                traceback.print_exc()
            if time.monotonic() - last >= WRITE_EVERY_S:
                _persist(self.ctx, found)
                found, last = {}, time.monotonic()
        _persist(self.ctx, found)  # before "idle": a waiter then finds them in the store
        with self._lock:
            self._busy = False
            again = bool(self._queue) and not self._closed
            if again:
                self._busy = True
        if again:  # queued between the last look and now
            try:
                self._pool.submit(self._work)
            except RuntimeError:
                pass

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the queue is empty (tests, benchmarks)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self._lock:
                if not self._busy and not self._queue:
                    return True
            time.sleep(0.02)
        return False

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._queue.clear()
        self._pool.shutdown(wait=False, cancel_futures=True)


def background(ctx: Any) -> BackgroundMetrics:
    """The background metrics thread shared by every view of ``ctx``."""
    with ctx.lock:
        bg = ctx.extras.get("metrics")
        if bg is None:
            bg = ctx.extras["metrics"] = BackgroundMetrics(ctx)
        return bg  # type: ignore[no-any-return]


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
