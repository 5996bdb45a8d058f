"""The runs side of the review loop in headless Chromium (issue 10): a
trade-off point picked under the plot loads its run in this tab, and Cancel
asks whether to keep the partial model (defect 11)."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.jobs import register_method, unregister_method
from app.ui.train.settings import TrainSettings
from tests.test_jobs_partial import LONG, slow_lsdp
from tests.test_ui_review import ridge_runs
from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, panel_of
from tests.ui_helpers import chromium, make_dashboard, open_page, require_chromium, row, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]


def test_pick_a_trade_off_point_and_keep_a_partial_model(tmp_path: Path) -> None:
    require_chromium()
    register_method("slow-lsdp", slow_lsdp)
    try:
        with make_dashboard(tmp_path / "s.sqlite", attach=True, per_client=True) as ds, chromium() as ctx:
            page = open_page(ctx, ds.url)
            view = ds.dash
            panel = panel_of(ds)
            assert ds.jobs.wait_ready(RUN_TIMEOUT)
            demo_id = add_small_demo(ds)
            runs = ridge_runs(ds, demo_id, [1e-6, 1e-3, 1.0])
            view.ctx.poll()
            compare = view.panels["compare"]
            plot = compare.tradeoff
            assert wait_for(lambda: sorted(p[2] for p in plot.points) == sorted(runs), 20)

            # pick a point in the list under the plot: its run is loaded in this tab
            page.get_by_role("tab", name="Compare").first.click()
            target = plot.points[-1]
            label = plot.pick.options[len(plot.points) - 1]
            picker = row(page, "Trade-off point").locator("input").first
            picker.wait_for(timeout=30_000)  # a loaded machine draws the tab slowly
            picker.click()
            page.get_by_role("option", name=label).first.click(timeout=30_000)
            assert wait_for(lambda: plot.pick.value == label, 10)
            page.get_by_role("button", name="Load point").first.click()
            assert wait_for(lambda: view.ghost_runs()[:1] == [target[2]] and panel.shown_run == target[2], 20)
            # "Nearest to" a typed position selects the closest point
            first = plot.points[0]
            box = row(page, "Nearest to").locator("input").first
            box.fill(f"{first[3] * 1.02:.6g}, {first[4] * 0.98:.6g}")
            box.press("Enter")
            assert wait_for(lambda: plot.pick.value == plot.pick.options[0], 10), plot.pick.value

            # Cancel a running fit and keep its partial model
            page.get_by_role("tab", name="Train").first.click()
            run_id = panel.train(settings=TrainSettings("slow-lsdp", 0.05, 1e-6, dict(LONG)))
            assert run_id is not None
            assert wait_for(lambda: ds.store.get_run(run_id).status == "running" and panel._status.get(run_id) == "running"
                            and not panel.cancel_button.disabled, RUN_TIMEOUT)
            page.get_by_role("button", name="Cancel", exact=True).locator("visible=true").first.click()
            page.get_by_text(f"Cancel run #{run_id}?").first.wait_for(timeout=30_000)
            page.get_by_role("button", name="Keep partial model").first.click()
            assert wait_for(lambda: ds.store.get_run(run_id).is_partial, 30), ds.store.get_run(run_id)
            assert panel.wait_shown(run_id, 20)
            page.get_by_text(f"run #{run_id} cancelled · partial model kept").first.wait_for(timeout=30_000)
            assert "cancelled (partial model)" in panel.runs_html.content
            options = panel.run_selector.options
            assert any(o.startswith(f"#{run_id} ") and o.endswith("(partial)") for o in options)
            prim = ds.store.primitive_for_run(run_id)
            assert any("partial model" in n for n in prim.notes)
    finally:
        unregister_method("slow-lsdp")
