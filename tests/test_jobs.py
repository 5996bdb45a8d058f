"""JobManager with real worker processes and a real SQLite store.

The methods below are test-only training functions registered from this
module; the spawned worker imports them by path (``test_jobs:toy_fit``), the
same way it imports the built-in ``app.jobs.methods:fit_lsdp``.
"""

from __future__ import annotations

import os
import queue
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.core.model.primitive import Primitive
from app.data.recording import Recording
from app.jobs import JobManager, JobSpec, register_method, unregister_method
from app.store import INTERRUPTED_RUNNING, Store

# --------------------------------------------------------------------------- test methods
# (module level: the worker process imports them)


def toy_fit(spec: JobSpec, callback: Any) -> Primitive:
    """A small RBF least-squares fit, refined over ``iterations`` steps.

    Options: ``iterations`` (default 5), ``sleep`` seconds per iteration. A
    warm start begins from the given primitive's θ and records it in notes.
    """
    d = spec.demos[0]
    t, q = d.t, d.q
    k = 6
    centers = np.linspace(t[0], t[-1], k)
    widths = np.full(k, ((t[-1] - t[0]) / k) ** 2)
    psi = np.exp(-((t[:, None] - centers) ** 2) / (2 * widths))
    mean = q.mean(axis=0)
    target, *_ = np.linalg.lstsq(psi, q - mean, rcond=None)
    warm = spec.warm_start()
    theta = np.zeros_like(target) if warm is None else warm.theta.copy()
    notes = [] if warm is None else [f"warm start from run {spec.warm_start_run}"]
    iterations = int(spec.options.get("iterations", 5))
    for i in range(iterations):
        theta = theta + 0.5 * (target - theta)
        resid = float(np.linalg.norm(q - mean - psi @ theta))
        if callback({"iteration": i + 1, "cost": resid**2, "residual": resid,
                     "n_features": k, "seconds": 0.0,
                     "progress": 100.0 * (i + 1) / iterations}) is False:
            break
        time.sleep(float(spec.options.get("sleep", 0.0)))
    n = q.shape[1]
    return Primitive(
        method="ridge", joint_names=d.joint_names, t_start=float(t[0]), t_end=float(t[-1]),
        lambda1=0.0, lambda2=spec.lambda2, centers=np.tile(centers, (n, 1)),
        widths=np.tile(widths, (n, 1)), theta=theta, intercepts=mean[:, None],
        coupling="joint", metrics={"residual_norm": resid}, notes=notes,
    )


def stubborn_fit(spec: JobSpec, callback: Any) -> Primitive:
    """Never calls back: only killing the worker stops it."""
    time.sleep(60.0)
    raise AssertionError("not reached")


def failing_fit(spec: JobSpec, callback: Any) -> Primitive:
    callback({"iteration": 1, "cost": 1.0, "residual": 1.0, "n_features": 3, "seconds": 0.0})
    raise RuntimeError("boom: the fit diverged at iteration 1")


def hog_fit(spec: JobSpec, callback: Any) -> Primitive:
    """Allocates ``options["bytes"]`` bytes (more than the worker's memory limit)."""
    block = np.ones(int(spec.options["bytes"]) // 8)
    raise AssertionError(f"allocated {block.nbytes} bytes")


METHODS = {"toy": toy_fit, "stubborn": stubborn_fit, "failing": failing_fit, "hog": hog_fit}


# --------------------------------------------------------------------------- fixtures


def _recording() -> Recording:
    t = 0.01 * np.arange(200)
    q = np.stack([np.sin(2 * np.pi * t + i) for i in range(3)], axis=1)
    return Recording(t=t, q=q, joint_names=("j1", "j2", "j3"), sample_rate=100.0,
                     source="synthetic")


@pytest.fixture(scope="module")
def store_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("jobs") / "session.sqlite"
    with Store(path) as s:
        r = s.add_recording(_recording())
        s.add_demonstrations(r, [(0, 100), (100, 200)])
    return path


@pytest.fixture(scope="module", autouse=True)
def _methods() -> Iterator[None]:
    for name, fn in METHODS.items():
        register_method(name, fn)
    yield
    for name in METHODS:
        unregister_method(name)


class Events:
    """Collects manager events; ``wait_for(run_id, kind)`` blocks until one arrives."""

    def __init__(self) -> None:
        self.q: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []

    def __call__(self, event: dict[str, Any]) -> None:
        self.q.put(event)

    def wait_for(self, run_id: int, kind: str, timeout: float = 20.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        for e in self.seen:
            if e["run_id"] == run_id and e["kind"] == kind:
                return e
        while time.monotonic() < deadline:
            try:
                e = self.q.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(e)
            if e["run_id"] == run_id and e["kind"] == kind:
                return e
        raise AssertionError(f"no {kind!r} event for run {run_id}; saw {self.seen}")

    def drain(self) -> list[dict[str, Any]]:
        while True:
            try:
                self.seen.append(self.q.get_nowait())
            except queue.Empty:
                return self.seen

    def kinds(self, run_id: int) -> list[str]:
        return [e["kind"] for e in self.drain() if e["run_id"] == run_id]


@pytest.fixture(scope="module")
def manager(store_path: Path) -> Iterator[JobManager]:
    with JobManager(store_path) as m:
        assert m.wait_ready(90, spares=True)
        yield m


@pytest.fixture
def events(manager: JobManager) -> Iterator[Events]:
    ev = Events()
    unsubscribe = manager.subscribe(ev)
    yield ev
    unsubscribe()


def demo_ids(manager: JobManager) -> list[int]:
    return [d.id for d in manager.store.list_demonstrations()]


# --------------------------------------------------------------------------- tests


def test_the_spawn_target_imports_without_side_effects() -> None:
    import subprocess
    import sys

    code = ("import sys, app.jobs.worker, app.jobs.spec\n"
            "assert 'numpy' not in sys.modules and 'sqlite3' not in sys.modules, 'heavy import'\n"
            "import threading; assert threading.active_count() == 1\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60,
                   cwd=Path(__file__).resolve().parents[1])


def test_a_run_completes_and_its_primitive_is_stored(manager: JobManager, events: Events) -> None:
    d = demo_ids(manager)
    run_id = manager.train("toy", 0.0, 1e-6, d[:1], {"iterations": 4})
    run = manager.wait(run_id, 30)
    assert run.status == "done", run.error
    assert run.progress == 100.0
    assert [h["iteration"] for h in run.history] == [1, 2, 3, 4]
    assert run.timings["fit"] > 0 and run.timings["total"] >= run.timings["fit"]
    assert run.started is not None and run.finished is not None
    prim = manager.store.primitive_for_run(run_id)
    assert prim is not None and prim.joint_names == ("j1", "j2", "j3")
    assert prim.demonstrations[0]["recording_id"] is not None  # provenance filled in
    assert prim.demonstrations[0]["demo_id"] == d[0]
    done = events.wait_for(run_id, "done")
    assert done["primitive_id"] == run.primitive_id and done["progress"] == 100.0
    kinds = events.kinds(run_id)
    assert kinds[0] == "started" and kinds[-1] == "done"
    assert set(done) >= {"run_id", "kind", "progress", "iteration", "cost", "residual",
                         "n_features", "message"}


def test_progress_events_carry_the_live_line(manager: JobManager, events: Events) -> None:
    run_id = manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1],
                           {"iterations": 6, "sleep": 0.06})
    e = events.wait_for(run_id, "progress")
    assert e["iteration"] >= 1 and e["n_features"] == 6 and e["residual"] > 0
    assert 0 < e["progress"] < 100 and "iteration" in e["message"]
    assert manager.wait(run_id, 30).status == "done"


def test_runs_queue_fifo(manager: JobManager, events: Events) -> None:
    d = demo_ids(manager)[:1]
    ids = [manager.train("toy", 0.0, 0.0, d, {"iterations": 2, "sleep": 0.02})
           for _ in range(3)]
    for run_id in ids:
        assert manager.wait(run_id, 30).status == "done"
    started = [e["run_id"] for e in events.drain() if e["kind"] == "started"]
    assert [r for r in started if r in ids] == ids


def test_cancel_a_running_run(manager: JobManager, events: Events) -> None:
    run_id = manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1],
                           {"iterations": 1000, "sleep": 0.05})
    events.wait_for(run_id, "progress")
    pid = manager.worker_pid(run_id)
    manager.cancel(run_id)
    events.wait_for(run_id, "cancelled", timeout=5)
    run = manager.store.get_run(run_id)
    assert run.status == "cancelled" and "cancelled" in (run.error or "")
    assert manager.store.primitive_for_run(run_id) is None
    assert pid in manager.worker_pids  # cooperative: the same worker lives on
    nxt = manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1], {"iterations": 1})
    assert manager.wait(nxt, 30).status == "done"


def test_cancel_a_queued_run(manager: JobManager, events: Events) -> None:
    d = demo_ids(manager)[:1]
    first = manager.train("toy", 0.0, 0.0, d, {"iterations": 20, "sleep": 0.02})
    second = manager.train("toy", 0.0, 0.0, d, {"iterations": 1})
    manager.cancel(second)
    assert manager.wait(second, 10).status == "cancelled"
    assert "before it started" in (manager.store.get_run(second).error or "")
    assert manager.wait(first, 30).status == "done"
    assert "started" not in events.kinds(second)


def test_cancel_kills_a_worker_that_does_not_listen(manager: JobManager, events: Events) -> None:
    assert manager.wait_ready(90, spares=True)
    run_id = manager.train("stubborn", 0.0, 0.0, demo_ids(manager)[:1], {})
    events.wait_for(run_id, "started")
    old_pid = manager.worker_pid(run_id)
    manager.cancel(run_id)
    events.wait_for(run_id, "cancelled", timeout=5)
    run = manager.store.get_run(run_id)
    assert run.status == "cancelled" and "killed" in (run.error or "")
    nxt = manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1], {"iterations": 1})
    assert manager.wait(nxt, 60).status == "done"
    assert old_pid not in manager.worker_pids


def test_sigkill_of_the_worker_fails_the_run_and_a_new_worker_takes_over(
    manager: JobManager, events: Events
) -> None:
    assert manager.wait_ready(90, spares=True)
    run_id = manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1],
                           {"iterations": 1000, "sleep": 0.05})
    events.wait_for(run_id, "progress")
    pid = manager.worker_pid(run_id)
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    failed = events.wait_for(run_id, "failed")
    assert "SIGKILL" in failed["message"]
    run = manager.store.get_run(run_id)
    assert run.status == "failed" and "killed by SIGKILL" in (run.error or "")
    nxt = manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1], {"iterations": 2})
    assert manager.wait(nxt, 60).status == "done"
    assert pid not in manager.worker_pids


def test_a_method_that_raises_fails_the_run_with_its_message(manager: JobManager) -> None:
    run_id = manager.train("failing", 0.0, 0.0, demo_ids(manager)[:1], {})
    run = manager.wait(run_id, 30)
    assert run.status == "failed"
    assert run.error == "RuntimeError: boom: the fit diverged at iteration 1"
    assert run.history and run.history[0]["iteration"] == 1


def test_bad_runs_fail_with_a_reason(manager: JobManager) -> None:
    d = demo_ids(manager)
    cases = [
        (("nope", 0.0, 0.0, d[:1], {}), "unknown method 'nope'"),
        (("ridge", 0.0, 1e-6, d[:1], {"bogus": 1}),
         "option 'bogus' is not accepted by RidgeRBF"),
        (("dmp", 0.0, 0.0, d, {}), "exactly one demonstration"),
        (("toy", 0.0, 0.0, d[:1], {"warm_start_run": 10**6}), "does not exist"),
    ]
    for args, message in cases:
        run = manager.wait(manager.train(*args), 30)
        assert run.status == "failed" and message in (run.error or ""), run.error
    with pytest.raises(ValueError, match="only queued runs"):
        manager.submit(run.id)
    with pytest.raises(KeyError):
        manager.submit(10**6)


def test_builtin_baselines_train_in_the_worker(manager: JobManager) -> None:
    d = demo_ids(manager)[:1]
    for method, options in (("ridge", {"n_features": 8}), ("dmp", {"n_basis": 10})):
        run = manager.wait(manager.train(method, 0.0, 1e-6, d, options), 30)
        assert run.status == "done", run.error
        prim = manager.store.primitive_for_run(run.id)
        assert prim is not None and prim.method == method
        demo = manager.store.get_demonstration(d[0])
        assert np.abs(prim.evaluate(demo.t) - demo.q).max() < 0.5


def test_warm_start_passes_the_previous_primitive(manager: JobManager) -> None:
    d = demo_ids(manager)[:1]
    first = manager.wait(manager.train("toy", 0.0, 0.0, d, {"iterations": 8}), 30)
    warm = manager.wait(
        manager.train("toy", 0.0, 0.0, d, {"iterations": 1, "warm_start_run": first.id}), 30)
    assert warm.status == "done"
    assert warm.timings["warm_start_run"] == first.id
    prim = manager.store.primitive_for_run(warm.id)
    assert f"warm start from run {first.id}" in prim.notes
    cold = manager.wait(manager.train("toy", 0.0, 0.0, d, {"iterations": 1}), 30)
    assert warm.history[-1]["residual"] < cold.history[-1]["residual"]
    # a warm start from a run without a primitive falls back to a cold start, noted
    failed = manager.wait(manager.train("failing", 0.0, 0.0, d, {}), 30)
    fallback = manager.wait(
        manager.train("toy", 0.0, 0.0, d, {"iterations": 1, "warm_start_run": failed.id}), 30)
    assert fallback.status == "done"
    assert any("started cold" in n for n in manager.store.primitive_for_run(fallback.id).notes)


def test_a_failing_subscriber_does_not_stop_the_manager(manager: JobManager) -> None:
    def bad(event: dict[str, Any]) -> None:
        raise ValueError("subscriber bug")

    unsubscribe = manager.subscribe(bad)
    try:
        run = manager.wait(manager.train("toy", 0.0, 0.0, demo_ids(manager)[:1],
                                         {"iterations": 1}), 30)
        assert run.status == "done"
    finally:
        unsubscribe()


def test_runs_survive_a_restart_and_crashed_runs_are_marked_failed(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        r = s.add_recording(_recording())
        (d,) = s.add_demonstrations(r, [(0, 100)])
        # what a server that crashed mid-run leaves behind
        crashed = s.create_run("toy", 0.0, 0.0, [d], {})
        s.update_run(crashed, status="running", progress=30)
    with JobManager(path, warm_up=False, spare_workers=0, memory_limit=1 << 30) as m:
        assert m.store.get_run(crashed).status == "failed"
        assert m.store.get_run(crashed).error == INTERRUPTED_RUNNING
        done = m.wait(m.train("toy", 0.0, 0.0, [d], {"iterations": 3}), 60)
        assert done.status == "done"
        # beyond the worker's memory limit: MemoryError, the worker lives on
        hog = m.wait(m.train("hog", 0.0, 0.0, [d], {"bytes": 2 << 30}), 60)
        assert hog.status == "failed" and hog.error.startswith("MemoryError"), hog.error
        assert m.wait(m.train("toy", 0.0, 0.0, [d], {}), 60).status == "done"
        long = m.train("toy", 0.0, 0.0, [d], {"iterations": 1000, "sleep": 0.05})
        queued = m.train("toy", 0.0, 0.0, [d], {})
        deadline = time.monotonic() + 30
        while m.store.get_run(long).status != "running" and time.monotonic() < deadline:
            time.sleep(0.02)
        before = m.store.list_runs()
    # shut down with one run running and one queued: both cancelled, the rest kept
    with Store(path) as s:
        after = {r_.id: r_ for r_ in s.list_runs()}
        assert after[done.id] == done
        assert s.primitive_for_run(done.id) is not None
        assert after[long].status == "cancelled" and "shut down" in (after[long].error or "")
        assert after[queued].status == "cancelled"
        assert [r_.id for r_ in before] == list(after)


FAST_LSDP = {"n_init": 10, "max_iter": 2, "beta_max_iter": 5}


def test_lsdp_and_clsdp_train_in_the_worker_with_warm_refit(manager: JobManager,
                                                            events: Events) -> None:
    d = demo_ids(manager)
    run = manager.wait(manager.train("lsdp", 0.3, 3e-6, d[:1], dict(FAST_LSDP)), 60)
    assert run.status == "done", run.error
    assert run.history and {"iteration", "cost", "residual", "n_features"} <= set(run.history[0])
    prim = manager.store.primitive_for_run(run.id)
    # λ1 as given is relative (issue 11); the model file keeps eq. (1)'s raw value beside it
    assert prim.method == "lsdp" and prim.penalties["lambda1_relative"] == 0.3
    assert prim.lambda1 == pytest.approx(0.3 * prim.penalties["lambda1_max"])
    assert prim.demonstrations[0]["demo_id"] == d[0]
    progress = [e for e in events.drain() if e["run_id"] == run.id and e["kind"] == "progress"]
    assert all(0 <= e["progress"] <= 100 for e in progress)
    warm = manager.wait(manager.train("lsdp", 0.4, 3e-6, d[:1],
                                      {**FAST_LSDP, "warm_start_run": run.id}), 60)
    assert warm.status == "done", warm.error
    assert warm.timings["warm_start_run"] == run.id
    coupled = manager.wait(manager.train("clsdp", 0.3, 3e-6, d, dict(FAST_LSDP)), 60)
    assert coupled.status == "done", coupled.error
    cprim = manager.store.primitive_for_run(coupled.id)
    assert cprim.method == "clsdp" and cprim.n_demos == 2
    assert [p["demo_id"] for p in cprim.demonstrations] == d
