"""The Improve tab and the improve job on a real server, store and worker.

The tab: via-point, search, live curve, ghost, Accept. The job (app.jobs.improve) through the same
worker: history per update, lineage, the parent kept, a run without a parent refused.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, fast_lsdp_settings, panel_of
from tests.ui_helpers import make_dashboard, wait_for

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def shown(tmp_path_factory: pytest.TempPathFactory) -> Any:
    path = tmp_path_factory.mktemp("improveui") / "s.sqlite"
    with make_dashboard(path, attach=True) as ds:
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        panel = panel_of(ds)
        add_small_demo(ds)
        fast_lsdp_settings(panel)
        panel.log_l1.value = -2.0
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT), ds.store.get_run(run_id)
        yield ds, run_id


def test_improve_tab_searches_shows_and_accepts(shown: Any) -> None:
    ds, run_id = shown
    tab = ds.dash.panels["improve"]
    tab.refresh()
    prim = ds.store.primitive_for_run(run_id)
    assert not tab.start.disabled and tab.k.max == max(2, prim.n_features)
    assert "✓" in tab.ranked.content                              # the searched features marked
    point = tab.place_viapoint(offset=(0.0, 0.0, 0.02))
    racket = ds.robot.fk_path(prim.evaluate(np.array([tab.time.value])), "racket")[0]
    assert np.allclose(np.asarray(point) - racket, [0.0, 0.0, 0.02])
    tab.mode.value = "all"
    tab.rollouts.value = 30
    new = tab.start_search()
    assert wait_for(lambda: tab.result is not None, RUN_TIMEOUT), ds.store.get_run(new)
    assert [r for r, _, _ in tab.points] == list(range(1, 31))       # the curve per rollout
    best = [b for _, _, b in tab.points]
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:]))
    assert best[-1] == pytest.approx(tab.result.metrics["improvement"]["best_cost"])
    from app.jobs.improve import best_so_far

    history = ds.store.get_run(new).history
    assert [c for _, c, _ in tab.points] == pytest.approx(
        [np.nan if c is None else c for h in history for c in h["detail"]["costs"]], nan_ok=True)
    assert tab.live_ghosts, "no ghost during the search"          # played while it ran, not only at the end
    done, live = tab.live_ghosts[0]
    entry = next(h for h in history if h["rollouts"] == done)
    np.testing.assert_array_equal(live.theta, best_so_far(prim, entry["detail"]).theta)
    lin = tab.result.lineage
    assert lin["parent"]["run_id"] == run_id and lin["task"]["point"] == pytest.approx(point)
    ghost, ghost_run = ds.dash._pinned
    assert ghost_run == new and np.array_equal(ghost.theta, tab.result.theta)
    assert "→" in tab.result_md.content
    assert tab.accept_result() == new
    info = ds.store.get_run(new, history=False)
    assert info.pinned and "accepted" in (info.name or "")
    kept = ds.store.primitive_for_run(new)                           # Accept wrote the lineage
    assert kept.lineage["accepted"]["run_id"] == new and kept.lineage["parent"]["run_id"] == run_id
    assert kept.lineage["parent"]["primitive_id"] in [p.id for p in ds.store.list_primitives() if p.run_id == run_id]
    assert kept.lineage["subset"]["params"] == "all" and kept.lineage["method"] == "cma"
    np.testing.assert_array_equal(kept.theta, tab.result.theta)
    assert np.array_equal(ds.store.primitive_for_run(run_id).theta, prim.theta)   # the parent unchanged


def test_improve_job_history_lineage_and_refusal(shown: Any) -> None:
    from app.jobs.improve import submit_improve

    ds, run_id = shown
    parent = ds.store.primitive_for_run(run_id)
    p = ds.robot.fk_path(parent.evaluate(np.array([0.5])), "racket")[0] + [0.0, 0.0, 0.02]
    task = {"kind": "viapoint", "time": 0.5, "point": p.tolist(), "tolerance": 0.01}
    new = submit_improve(ds.jobs, run_id, task, params="all", method="pibb", rollouts=30, seed=1)
    run = ds.jobs.wait(new, RUN_TIMEOUT)
    assert run.status == "done", run.error
    assert [h["iteration"] for h in run.history] == [1, 2, 3]          # 30 rollouts, 10 per update
    costs = [h["cost"] for h in run.history]
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    improved = ds.store.primitive_for_run(new)
    prov, lin = improved.metrics["improvement"], improved.lineage
    assert lin["parent"]["run_id"] == run_id and lin["rollouts"] == 30 and lin["method"] == "pibb"
    assert lin["subset"]["params"] == "all" and lin["seed"] == 1 and lin["task"]["kind"] == "viapoint"
    assert prov["best_cost"] <= prov["parent_cost"]
    demo = run.demo_ids[0]
    bad = ds.jobs.train("improve", 0.01, 1e-6, [demo], {"task": task})
    failed = ds.jobs.wait(bad, 60)
    assert failed.status == "failed" and "warm_start_run" in (failed.error or "")
