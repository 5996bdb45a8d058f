"""The Ranking tab's tools in headless Chromium (skipped without /usr/bin/chromium).

Tick "Keep top k" and move its slider (the ghost follows), perturb the top
feature (the family and the limits check appear), run the stability job
(progress, plot and verdict appear).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, fast_lsdp_settings, panel_of
from tests.test_ui_training_browser import open_tab
from tests.ui_helpers import by_uuid, chromium, make_dashboard, open_page, require_chromium, row, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]


def test_keep_top_k_perturb_and_stability_in_browser(tmp_path: Path) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", attach=True, per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)
        panel = panel_of(ds)
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        add_small_demo(ds)
        fast_lsdp_settings(panel)
        panel.log_l1.value = -2.0
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT)
        tools = panel.ranking.tools
        K = ds.store.primitive_for_run(run_id).n_features
        assert K >= 2
        open_tab(page, "Ranking")

        # Keep top k: tick the box, then step the slider down with the arrow keys
        by_uuid(page, tools.keep).check()  # the uuid is the <input> itself
        assert wait_for(lambda: tools.kept is not None, 10)
        start = tools.kept.n_features
        thumb = row(page, "k").locator('[role="slider"]').first
        thumb.focus()
        thumb.press("ArrowLeft")
        assert wait_for(lambda: tools.kept is not None and tools.kept.n_features == max(start - 1, 1), 10)
        assert wait_for(lambda: ds.dash._pinned[0] is tools.kept, 10)            # the ghost follows
        page.get_by_text(f"Top {tools.kept.n_features} of {K}").first.wait_for(timeout=10_000)
        page.get_by_text("residual against k").first.wait_for(timeout=10_000)

        # Perturb: select the top feature, open the folder, tick the box
        top = panel.ranking.rows[0]["feature"]
        label = next(o for o in panel.ranking.feature.options if f"feature {top} " in o)
        row(page, "Feature").locator("input").first.click()
        page.get_by_role("option", name=label).first.click()
        assert wait_for(lambda: tools.feature == top, 10)
        page.get_by_text("Perturb a feature").first.click()
        by_uuid(page, tools.perturb).check()
        assert wait_for(lambda: tools.family is not None, 10)
        page.get_by_text("std: residual block bootstrap").first.wait_for(timeout=10_000)
        page.get_by_text(f"feature {top} perturbed").first.wait_for(timeout=10_000)

        # Stability: few resamples, fixed features; the verdict and the plot appear
        box = row(page, "resamples").locator("input").first
        box.fill("6")
        box.press("Enter")
        assert wait_for(lambda: int(tools.resamples.value) == 6, 10)
        page.get_by_role("button", name="Ranking stability").first.click()
        assert wait_for(lambda: tools.stability is not None, RUN_TIMEOUT)
        verdict = tools.stability["verdict"]
        page.get_by_text(verdict.split(":")[0]).first.wait_for(timeout=10_000)
        page.get_by_text("ranking stability").first.wait_for(timeout=10_000)
        assert tools.stab_plot.visible
