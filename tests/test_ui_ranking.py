"""The Ranking tab's tools (keep top k, perturb, stability) on a real server, store and worker.

Driven through the methods the widgets call; the browser test
(tests/test_ui_ranking_browser.py) drives the same through Chromium.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from app.core.rank.topk import feature_order
from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, fast_lsdp_settings, panel_of
from tests.ui_helpers import make_dashboard, wait_for

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def shown(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A dashboard showing a finished LSDP run on a small movement."""
    path = tmp_path_factory.mktemp("rankui") / "s.sqlite"
    with make_dashboard(path, attach=True) as ds:
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        panel = panel_of(ds)
        add_small_demo(ds)
        fast_lsdp_settings(panel)
        panel.log_l1.value = -2.0
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT), ds.store.get_run(run_id)
        yield ds, panel, run_id
        panel.close()


def test_keep_top_k_drives_the_ghost_and_the_curve(shown: Any) -> None:
    ds, panel, run_id = shown
    tools = panel.ranking.tools
    prim = ds.store.primitive_for_run(run_id)
    K = prim.n_features
    assert K >= 2, prim.metrics
    assert tools.problem is not None and tools.problem.target == "demonstrations"
    assert tools.k.max == max(K, 2) and not tools.keep.disabled and tools.curve_plot.visible
    # residual against k: x = 1 … K; both orders, the exhaustive best, the marker
    data = tools.curve_plot.data
    assert list(data[0]) == list(range(1, K + 1)) and len(data) == 5
    best = np.asarray(data[3])
    assert np.all(best <= np.asarray(data[1]) + 1e-9) and np.all(best <= np.asarray(data[2]) + 1e-9)
    tools.set_keep(True)
    tools.set_k(1)
    ghost, shown_run = ds.dash._pinned
    assert shown_run == run_id and ghost.n_features == 1
    assert ghost.ranking["kept"]["features"] == feature_order(tools.problem, "entry")[:1]
    assert "Top **1**" in tools.keep_line.content and "shown as the ghost" in tools.keep_line.content
    q1 = np.array(ds.dash._clip.q_ghost)
    tools.set_order("contribution")
    tools.set_k(K)
    ghost, _ = ds.dash._pinned
    assert ghost.n_features == K and ghost.ranking["kept"]["order_kind"] == "contribution"
    assert not np.allclose(ds.dash._clip.q_ghost, q1)           # the ghost moved
    assert np.isfinite(np.asarray(tools.curve_plot.data[4])).sum() == 1
    tools.set_keep(False)
    assert ds.dash._pinned[0] is tools.primitive and not tools.kept
    tools.set_order("entry")


def test_perturb_the_selected_feature(shown: Any) -> None:
    ds, panel, run_id = shown
    tools = panel.ranking.tools
    assert tools.perturb.disabled
    top = panel.ranking.rows[0]["feature"]
    panel.ranking.select_feature(top)
    assert not tools.perturb.disabled and tools.feature == top
    tools.set_perturb(True)
    fam = tools.family
    assert fam is not None and fam.feature == top and len(fam.primitives) == 5
    assert all(r is not None for r in fam.reports)                 # the WAM's limits were checked
    assert "std: residual block bootstrap" in tools.perturb_line.content
    assert ("All within the robot's limits" in tools.perturb_line.content) == fam.all_ok
    assert tools.family_plot.visible and len(tools.family_plot.data) == 6
    tools.set_perturb(False)
    assert tools.family is None and not tools.family_plot.visible
    panel.ranking.select_feature(None)
    assert tools.perturb.disabled


def test_stability_job_progress_verdict_and_plot(shown: Any) -> None:
    ds, panel, run_id = shown
    tools = panel.ranking.tools
    tools.resamples.value = 6
    tools.mode.value = "features fixed"
    stab = tools.start_stability()
    assert tools.stab_button.disabled and tools.stab_progress.visible
    assert wait_for(lambda: tools.stability is not None, RUN_TIMEOUT), ds.store.get_run(stab)
    assert ds.store.get_run(stab).method == "ranking-stability"
    assert tools.stability["n_resamples"] == 6 and tools.stab_plot.visible
    assert tools.stability["verdict"] in tools.verdict.content
    assert not tools.stab_button.disabled and not tools.stab_progress.visible
    K = ds.store.primitive_for_run(run_id).n_features
    assert len(tools.stab_plot.data[0]) == K
    # a shown primitive that carries stability figures shows them at once
    tools.show(stab, ds.store.primitive_for_run(stab))
    assert tools.stab_plot.visible and tools.stability["n_resamples"] == 6


def test_showing_a_run_again_reuses_its_analysis(shown: Any) -> None:
    """The keep-top-k analysis (orders, curves, exhaustive best, θ spread) is computed once per run."""
    ds, panel, run_id = shown
    tools = panel.ranking.tools
    prim = ds.store.primitive_for_run(run_id)
    tools.show(run_id, prim)
    first = (tools.problem, tools.orders, tools.std)
    again = ds.store.primitive_for_run(run_id)          # a fresh object from the store, same run
    assert again is not prim
    tools.show(run_id, again)
    assert tools.problem is first[0] and tools.orders is first[1] and tools.std is first[2]
    assert tools.primitive is again                     # but the tab shows the object it was given
    assert tools.k.max == max(prim.n_features, 2) and not tools.keep.disabled


def test_feature_curves_carry_a_clsdp_joints_sign() -> None:
    """The per-joint bump of a feature is what the feature adds to that joint's curve: with the
    model's sign −1 for a joint, the bump points the other way (and sums back to the movement)."""
    from dataclasses import replace

    from app.core.model.primitive import Primitive
    from app.ui.ranking.panel import feature_basis_curves

    rng = np.random.default_rng(0)
    n, k, d = 2, 3, 2
    p = Primitive(method="clsdp", joint_names=("a", "b"), t_start=0.0, t_end=1.0, lambda1=0.1,
                  lambda2=1e-6, centers=rng.uniform(0.2, 0.8, (n, k)), widths=np.full((n, k), 0.01),
                  theta=rng.normal(size=(k, d)), intercepts=rng.normal(size=(n, d)), coupling="demo")
    signed = replace(p, signs=np.array([1.0, -1.0]))
    t = np.linspace(0.0, 1.0, 101)
    for demo in range(d):
        total = np.zeros((t.size, n))
        for f in range(k):
            a = feature_basis_curves(p, f, t, demo=demo)
            b = feature_basis_curves(signed, f, t, demo=demo)
            np.testing.assert_array_equal(b[0][1], a[0][1])
            off = p.intercepts[1, demo]
            np.testing.assert_allclose(b[1][1] - off, -(a[1][1] - off), atol=1e-14)
            total += np.column_stack([b[i][1] - signed.intercepts[i, demo] for i in range(n)])
        np.testing.assert_allclose(total + signed.intercepts[:, demo], signed.evaluate(t, 0, demo), atol=1e-12)
