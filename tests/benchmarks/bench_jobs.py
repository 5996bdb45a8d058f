"""Figures for the job machinery (``make bench``; prints with ``-s``).

- worker startup: ``JobManager(...)`` to every worker warm (spawn, imports, warm-up);
- overhead: submit to done for a method that does no work (queue, spec from the
  store, pipes, store writes, events);
- submit to done for the baselines and for LSDP on one demonstration (cold),
  and a warm-started LSDP re-fit at a neighbouring λ1;
- cancel latency (cooperative and by killing a worker that does not listen);
- recovery after SIGKILL: kill to "failed" event, and to the next run done.

Run: ``.venv/bin/python -m pytest -s -q tests/benchmarks/bench_jobs.py``.
"""

from __future__ import annotations

import os
import queue
import signal
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.core.model.primitive import Primitive
from app.jobs import JobManager, JobSpec, register_method, unregister_method
from app.store import Store

#: Longest a single LSDP run may take here before the figure is reported as such.
LSDP_BUDGET_S = 120.0


def noop_fit(spec: JobSpec, callback: Any) -> Primitive:
    """No numerical work: a constant primitive (measures the machinery alone)."""
    d = spec.demos[0]
    n = d.q.shape[1]
    if spec.options.get("spin"):  # calls back every 10 ms until told to stop
        deadline = time.monotonic() + 60
        i = 0
        while time.monotonic() < deadline:
            i += 1
            if callback({"iteration": i, "cost": 1.0, "residual": 1.0, "n_features": 1,
                         "seconds": 0.0}) is False:
                break
            time.sleep(0.01)
    if spec.options.get("deaf"):
        time.sleep(60)
    return Primitive(method="ridge", joint_names=d.joint_names, t_start=float(d.t[0]),
                     t_end=float(d.t[-1]), lambda1=0.0, lambda2=0.0,
                     centers=np.zeros((n, 1)), widths=np.ones((n, 1)),
                     theta=np.zeros((1, n)), intercepts=d.q.mean(axis=0)[:, None],
                     coupling="joint")


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int]]:
    from app.data.segment import segment
    from app.data.synthetic import teach_in_session

    path = tmp_path_factory.mktemp("bench") / "session.sqlite"
    rec = teach_in_session(seed=0)
    with Store(path) as s:
        rec_id = s.add_recording(rec)
        demos = segment(rec, 3, duration=1.0)
        ids = s.add_demonstrations(rec_id, [(d.start, d.stop) for d in demos])
    register_method("bench_noop", noop_fit)
    yield path, ids
    unregister_method("bench_noop")


def _fmt(xs: list[float]) -> str:
    if len(xs) == 1:
        return f"{xs[0] * 1000:.0f} ms"
    return (f"median {statistics.median(xs) * 1000:.0f} ms, min {min(xs) * 1000:.0f}, "
            f"max {max(xs) * 1000:.0f} (n={len(xs)})")


def test_worker_startup(session: tuple[Path, list[int]]) -> None:
    path, ids = session
    starts, firsts = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        with JobManager(path) as m:
            assert m.wait_ready(120)
            starts.append(time.perf_counter() - t0)
            t1 = time.perf_counter()
            run = m.wait(m.train("bench_noop", 0.0, 0.0, ids[:1], {}), 60)
            assert run.status == "done"
            firsts.append(time.perf_counter() - t1)
    print(f"\n[jobs] worker startup (JobManager() to warm worker, {os.cpu_count()} CPUs): "
          f"{_fmt(starts)}")
    print(f"[jobs] first run on a fresh warm worker, submit to done (no-op method): "
          f"{_fmt(firsts)}")


def test_submit_to_done(session: tuple[Path, list[int]]) -> None:
    path, ids = session
    with JobManager(path) as m:
        assert m.wait_ready(120)
        events: queue.Queue[dict[str, Any]] = queue.Queue()
        m.subscribe(events.put)

        def timed(method: str, l1: float, l2: float, opts: dict[str, Any],
                  budget: float = 60.0) -> tuple[float, Any]:
            t0 = time.perf_counter()
            run = m.wait(m.train(method, l1, l2, ids[:1], opts), budget)
            return time.perf_counter() - t0, run

        noop = [timed("bench_noop", 0, 0, {})[0] for _ in range(10)]
        print(f"\n[jobs] overhead, submit to done, no-op method: {_fmt(noop)}")
        for method, l2, opts in (("ridge", 1e-6, {}), ("dmp", 0.0, {})):
            xs = []
            for _ in range(5):
                dt, run = timed(method, 0.0, l2, opts)
                assert run.status == "done", run.error
                xs.append(dt)
            print(f"[jobs] {method} on one 1 s demonstration (500 x 7), submit to done: "
                  f"{_fmt(xs)}")
        dt, run = timed("lsdp", 0.3, 3e-6, {}, LSDP_BUDGET_S)
        if run.status != "done":
            m.cancel(run.id)
            m.wait(run.id, 10)
            print(f"[jobs] lsdp (λ1 0.3, λ2 3e-6) on one 1 s demonstration: not done "
                  f"after {dt:.1f} s (status {run.status}, {run.error})")
            return
        fit = run.timings.get("fit") or 0.0
        print(f"[jobs] lsdp (λ1 0.3, λ2 3e-6) cold, one 1 s demonstration, submit to done: "
              f"{dt * 1000:.0f} ms (fit {fit * 1000:.0f} ms, overhead "
              f"{(dt - fit) * 1000:.0f} ms, {len(run.history)} iterations)")
        dt2, warm = timed("lsdp", 0.4, 3e-6, {"warm_start_run": run.id}, LSDP_BUDGET_S)
        fit2 = warm.timings.get("fit") or 0.0
        print(f"[jobs] lsdp warm re-fit (λ1 0.3 -> 0.4, from run {run.id}), submit to done: "
              f"{dt2 * 1000:.0f} ms (fit {fit2 * 1000:.0f} ms, status {warm.status}, "
              f"{len(warm.history)} iterations)")


def test_cancel_and_kill_latency(session: tuple[Path, list[int]]) -> None:
    path, ids = session
    with JobManager(path) as m:
        assert m.wait_ready(120, spares=True)
        events: queue.Queue[dict[str, Any]] = queue.Queue()
        m.subscribe(events.put)

        def wait_event(run_id: int, kind: str, timeout: float = 30) -> float:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                try:
                    e = events.get(timeout=0.05)
                except queue.Empty:
                    continue
                if e["run_id"] == run_id and e["kind"] == kind:
                    return time.perf_counter()
            raise AssertionError(f"no {kind} for run {run_id}")

        coop = []
        for _ in range(5):
            r = m.train("bench_noop", 0, 0, ids[:1], {"spin": True})
            wait_event(r, "progress")
            t0 = time.perf_counter()
            m.cancel(r)
            coop.append(wait_event(r, "cancelled") - t0)
        print(f"\n[jobs] cancel -> 'cancelled' event, cooperative (callback every 10 ms): "
              f"{_fmt(coop)}")
        r = m.train("bench_noop", 0, 0, ids[:1], {"deaf": True})
        wait_event(r, "started")
        t0 = time.perf_counter()
        m.cancel(r)
        killed = wait_event(r, "cancelled") - t0
        print(f"[jobs] cancel -> 'cancelled' event, worker not listening (killed after "
              f"{m.cancel_grace:.2f} s grace): {killed * 1000:.0f} ms")
        t1 = time.perf_counter()
        assert m.wait(m.train("bench_noop", 0, 0, ids[:1], {}), 60).status == "done"
        print(f"[jobs] next run after the kill (the spare worker takes it while a new one "
              f"starts), submit to done: {(time.perf_counter() - t1) * 1000:.0f} ms")
        assert m.wait_ready(120, spares=True)
        print(f"[jobs] replacement worker warm again, since the kill: "
              f"{(time.perf_counter() - t1) * 1000:.0f} ms")
        r = m.train("bench_noop", 0, 0, ids[:1], {"spin": True})
        wait_event(r, "progress")
        pid = m.worker_pid(r)
        assert pid is not None
        t0 = time.perf_counter()
        os.kill(pid, signal.SIGKILL)
        failed = wait_event(r, "failed") - t0
        t1 = time.perf_counter()
        assert m.wait(m.train("bench_noop", 0, 0, ids[:1], {}), 60).status == "done"
        print(f"[jobs] SIGKILL -> 'failed' event: {failed * 1000:.0f} ms; next run done "
              f"{(time.perf_counter() - t1) * 1000:.0f} ms later (on the spare)")
    with JobManager(path, spare_workers=0) as m:
        assert m.wait_ready(120)
        r = m.train("bench_noop", 0, 0, ids[:1], {"deaf": True})
        wait_deadline = time.monotonic() + 30
        while m.worker_pid(r) is None and time.monotonic() < wait_deadline:
            time.sleep(0.01)
        m.cancel(r)
        t1 = time.perf_counter()
        assert m.wait(r, 30).status == "cancelled"
        assert m.wait(m.train("bench_noop", 0, 0, ids[:1], {}), 60).status == "done"
        print(f"[jobs] without a spare (spare_workers=0): next run after a killed cancel, "
              f"done {(time.perf_counter() - t1) * 1000:.0f} ms after the cancel")
