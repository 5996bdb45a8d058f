"""Defect 11 (issue 10): a cancelled training keeps its partial model when
asked, as ``lsdp train --keep-partial`` does. A real JobManager, a real worker
process, a real LSDP fit stopped cooperatively mid-way."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from app.jobs import JobManager, JobSpec, register_method, unregister_method
from app.jobs.manager import CANCELLED_PARTIAL
from app.jobs.methods import fit_lsdp
from app.store import Store
from tests.test_jobs import Events, _recording

pytestmark = pytest.mark.timeout(180)

LONG = {"tol": 1e-12, "max_iter": 400, "init": "grid", "n_init": 30}


def slow_lsdp(spec: JobSpec, callback: Any) -> Any:
    """The real LSDP fit, held after its first iteration until it is cancelled
    (small movements converge in 2-3 iterations: the test must not race them).
    While held, the callback is asked again every 0.1 s (each ask is a progress entry)."""

    def held(info: dict[str, Any]) -> Any:
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            if callback(info) is False:
                return False
            time.sleep(0.1)
        return True

    return fit_lsdp(spec, held)


@pytest.fixture(scope="module")
def manager(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JobManager]:
    path = tmp_path_factory.mktemp("partial") / "s.sqlite"
    with Store(path) as s:
        r = s.add_recording(_recording())
        s.add_demonstrations(r, [(0, 200)])
    register_method("slow-lsdp", slow_lsdp)
    try:
        with JobManager(path, spare_workers=0) as m:
            assert m.wait_ready(90)
            yield m
    finally:
        unregister_method("slow-lsdp")


def _running(manager: JobManager, events: Events) -> int:
    demo = manager.store.list_demonstrations()[0].id
    run_id = manager.train("slow-lsdp", 0.05, 1e-6, [demo], dict(LONG))
    events.wait_for(run_id, "progress", timeout=60)  # the first iteration is complete: the fit is held there
    return run_id


def test_keep_partial_stores_the_model_reached_so_far(manager: JobManager) -> None:
    events = Events()
    unsubscribe = manager.subscribe(events)
    try:
        run_id = _running(manager, events)
        manager.cancel(run_id, keep_partial=True)
        end = events.wait_for(run_id, "cancelled", timeout=30)
        run = manager.wait(run_id, 10)
        assert run.status == "cancelled" and run.is_partial and run.error == CANCELLED_PARTIAL
        assert end["primitive_id"] == run.primitive_id is not None
        prim = manager.store.primitive_for_run(run_id)
        assert any("partial model" in n and "cancelled after" in n for n in prim.notes), prim.notes
        assert prim.method == "lsdp" and prim.n_features > 0
        assert run.history and run.history[0]["iteration"] == 1   # the history is kept
        assert prim.metrics["n_iterations"] == 1                  # the state the fit was held at
        demo = manager.store.get_demonstration(run.demo_ids[0])
        assert np.isfinite(prim.evaluate(demo.t)).all()
        assert prim.demonstrations[0]["demo_id"] == run.demo_ids[0]
        # a plain cancel keeps nothing (as before)
        plain = _running(manager, events)
        manager.cancel(plain)
        events.wait_for(plain, "cancelled", timeout=30)
        after = manager.wait(plain, 10)
        assert after.status == "cancelled" and not after.is_partial
        assert manager.store.primitive_for_run(plain) is None
        # a queued run has no model yet: keep_partial cancels it without one
        blocker = _running(manager, events)
        queued = manager.train("slow-lsdp", 0.05, 1e-6, list(after.demo_ids), dict(LONG))
        manager.cancel(queued, keep_partial=True)
        assert manager.wait(queued, 10).status == "cancelled" and not manager.store.get_run(queued).is_partial
        manager.cancel(blocker)
        assert manager.wait(blocker, 30).status == "cancelled"
    finally:
        unsubscribe()
