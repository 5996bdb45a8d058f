"""The ranking-stability job in a real worker process, on a real store."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from app.data.recording import Recording
from app.jobs import JobManager
from app.jobs.ranking import submit_stability
from app.store import Store


@pytest.fixture(scope="module")
def manager(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JobManager]:
    path = tmp_path_factory.mktemp("rankjob") / "session.sqlite"
    t = 0.01 * np.arange(240)
    q = np.stack([np.sin(2 * np.pi * t / 1.2 + i) * (1 + 0.3 * i) for i in range(3)], axis=1)
    q += 0.002 * np.random.default_rng(0).normal(size=q.shape)
    with Store(path) as s:
        r = s.add_recording(Recording(t=t, q=q, joint_names=("j1", "j2", "j3"), sample_rate=100.0,
                                      source="synthetic"))
        s.add_demonstrations(r, [(0, 120), (120, 240)])
    with JobManager(path) as m:
        assert m.wait_ready(90)
        yield m


def test_stability_runs_in_the_worker_and_lands_in_the_model_file(manager: JobManager) -> None:
    demo = manager.store.list_demonstrations()[0].id
    fit = manager.train("lsdp", 0.01, 1e-6, [demo])
    assert manager.wait(fit, 120).status == "done"
    base = manager.store.primitive_for_run(fit)
    run_id = submit_stability(manager, fit, n_resamples=4, mode="fixed", top_k=2)
    run = manager.wait(run_id, 120)
    assert run.status == "done", run.error
    assert [h["iteration"] for h in run.history] == [1, 2, 3, 4]
    assert all(0 < h["progress"] < 100 for h in run.history)
    prim = manager.store.primitive_for_run(run_id)
    st = prim.ranking["stability"]
    assert st["n_resamples"] == 4 and st["top_k"] == 2 and st["scheme"] == "residual-blocks"
    assert st["verdict"] and len(st["top_k_frequency"]) == base.n_features
    assert np.array_equal(prim.theta, base.theta)             # the same model, with its figures
    assert sorted(prim.ranking["contribution_order"]) == list(range(base.n_features))
    # nothing to assess: a run of a stability job needs a primitive
    bad = manager.train("ranking-stability", 0.01, 1e-6, [demo], {"n_resamples": 2})
    failed = manager.wait(bad, 60)
    assert failed.status == "failed" and "warm_start_run" in (failed.error or "")
