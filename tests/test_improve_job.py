"""The improve job in a real worker process, on a real store: progress, result, lineage, cancel."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from app.data.recording import Recording
from app.jobs import JobManager
from app.jobs.improve import submit_improve
from app.robots import get_robot
from app.store import Store
from improve_helpers import HOME, JOINTS


@pytest.fixture(scope="module")
def manager(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JobManager]:
    path = tmp_path_factory.mktemp("improvejob") / "session.sqlite"
    t = 0.004 * np.arange(250)
    q = HOME + 0.3 * np.stack([np.sin(2 * np.pi * t / 1.0 + i) for i in range(7)], axis=1)
    with Store(path) as s:
        r = s.add_recording(Recording(t=t, q=q, joint_names=JOINTS, sample_rate=250.0, source="synthetic"))
        s.add_demonstrations(r, [(0, 250)])
    with JobManager(path) as m:
        assert m.wait_ready(90)
        yield m


def test_improve_runs_in_the_worker_with_lineage(manager: JobManager) -> None:
    demo = manager.store.list_demonstrations()[0].id
    fit = manager.train("lsdp", 0.01, 1e-6, [demo])
    assert manager.wait(fit, 120).status == "done"
    parent = manager.store.primitive_for_run(fit)
    robot = get_robot("wam7", load_meshes=False)
    p = robot.fk_path(parent.evaluate(np.array([0.5])), "racket")[0] + [0.0, 0.0, 0.02]
    task = {"kind": "viapoint", "time": 0.5, "point": p.tolist(), "tolerance": 0.01}
    run_id = submit_improve(manager, fit, task, params="all", method="pibb", rollouts=30, seed=1)
    run = manager.wait(run_id, 180)
    assert run.status == "done", run.error
    assert [h["iteration"] for h in run.history] == [1, 2, 3]
    costs = [h["cost"] for h in run.history]
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    prim = manager.store.primitive_for_run(run_id)
    prov = prim.metrics["improvement"]
    assert prov["parent"]["run_id"] == fit and prov["rollouts"] == 30 and prov["method"] == "pibb"
    assert prov["best_cost"] <= prov["parent_cost"]
    np.testing.assert_array_equal(manager.store.primitive_for_run(fit).theta, parent.theta)   # parent kept
    bad = manager.train("improve", 0.01, 1e-6, [demo], {"task": task})
    failed = manager.wait(bad, 60)
    assert failed.status == "failed" and "warm_start_run" in (failed.error or "")
