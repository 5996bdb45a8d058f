"""The training panels in headless Chromium (skipped without /usr/bin/chromium).

Set the λ's, click Train, watch the progress bar reach 100 %, see the path
plot, select a feature, and download a model file that loads back.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, exceeding_primitive, fast_lsdp_settings, panel_of
from tests.ui_helpers import by_uuid, chromium, make_dashboard, open_page, require_chromium, row, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]


def upload_input(page, handle):
    """The hidden <input type=file> of a viser upload button."""
    uuid = handle._impl.uuid
    own = page.locator(f'[id="{uuid}"] input[type="file"], input[type="file"][id="{uuid}"]')
    return own.first if own.count() else page.locator('input[type="file"]').last


def open_tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).first.click()


def test_train_rank_and_download_in_browser(tmp_path: Path) -> None:
    require_chromium()
    from app.core import Primitive

    with make_dashboard(tmp_path / "s.sqlite", attach=True, per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)  # the tab's view (and its panels) exist once it connects
        panel = panel_of(ds)
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        add_small_demo(ds)
        fast_lsdp_settings(panel)  # small grid, few iterations: a short real LSDP fit
        open_tab(page, "Train")

        # λ1: type into the number box next to the slider; λ2: the slider thumb's arrow keys
        box = row(page, "log10 λ1").locator("input.mantine-NumberInput-input").first
        box.fill("-1")
        box.press("Enter")
        assert wait_for(lambda: abs(panel.log_l1.value - (-1.0)) < 1e-9, 10), panel.log_l1.value
        # the slider starts at the estimator's default: put it 5 steps above -6 first
        box2 = row(page, "log10 λ2").locator("input.mantine-NumberInput-input").first
        box2.fill("-5.95")
        box2.press("Enter")
        assert wait_for(lambda: abs(panel.log_l2.value - (-5.95)) < 1e-9, 10), panel.log_l2.value
        thumb = row(page, "log10 λ2").locator('[role="slider"]').first
        thumb.focus()
        for _ in range(5):
            thumb.press("ArrowLeft")
        assert wait_for(lambda: abs(panel.log_l2.value - (-6.0)) < 1e-6, 10), panel.log_l2.value
        page.get_by_text("λ1 = 0.1").first.wait_for(timeout=10_000)  # λ itself is shown

        # Train: a run starts, the progress bar reaches 100 %, the result line appears
        n_runs = len(ds.store.list_runs())
        page.get_by_role("button", name="Train").first.click()
        assert wait_for(lambda: len(ds.store.list_runs()) == n_runs + 1, 10)
        run_id = max(r.id for r in ds.store.list_runs())
        assert panel.wait_shown(run_id, RUN_TIMEOUT), ds.store.get_run(run_id)
        bar = by_uuid(page, panel.progress).locator('[role="progressbar"]').first
        if not bar.count():
            bar = page.locator('[role="progressbar"]').first
        assert wait_for(lambda: bar.get_attribute("aria-valuenow") == "100", 10), bar.get_attribute("aria-valuenow")
        page.get_by_text(f"run #{run_id} done").first.wait_for(timeout=10_000)
        run = ds.store.get_run(run_id)
        assert run.status == "done" and run.lambda1 == pytest.approx(0.1) and run.lambda2 == pytest.approx(1e-6)

        # Ranking: the path plot is drawn; a feature can be selected
        open_tab(page, "Ranking")
        rk = panel.ranking
        assert rk.run_id == run_id and rk.rows
        canvas = page.locator(".uplot canvas")
        assert wait_for(lambda: canvas.count() > 0 and any(canvas.nth(i).is_visible() for i in range(canvas.count())), 10)
        page.get_by_text("Elastic Net path").first.wait_for(timeout=10_000)
        top = rk.rows[0]["feature"]
        label = next(o for o in rk.feature.options if f"feature {top} " in o)
        row(page, "Feature").locator("input").first.click()
        page.get_by_role("option", name=label).first.click()
        assert wait_for(lambda: rk.selected == top, 10)
        assert wait_for(lambda: ds.dash.plots._basis is not None and (ds.dash.plots._basis == ds.dash.plots._basis).any(), 5)

        # Export: Download model yields a valid model file (confirm if it exceeds a limit)
        open_tab(page, "Export")
        with page.expect_download(timeout=20_000) as dl:
            page.get_by_role("button", name="Download model").first.click()
            if panel.safety.report is not None and not panel.safety.report.ok:
                page.get_by_role("button", name="Download anyway").first.click()
        path = dl.value.path()
        assert dl.value.suggested_filename.endswith(".json")
        loaded = Primitive.from_json(Path(path).read_text())
        assert loaded == ds.store.primitive_for_run(run_id)

        # Upload a model that exceeds a limit: stored as a run, played, and its
        # download needs the explicit confirmation in a modal
        bad = exceeding_primitive(ds.robot)
        model = tmp_path / "too-fast.json"
        model.write_text(bad.to_json())
        n_runs = len(ds.store.list_runs())
        upload_input(page, panel.safety.upload_button).set_input_files(str(model))
        assert wait_for(lambda: len(ds.store.list_runs()) == n_runs + 1, 20)
        up = max(r.id for r in ds.store.list_runs())
        # the run, its primitive and "done" are stored in one transaction (store_uploaded)
        assert wait_for(lambda: ds.store.primitive_for_run(up) is not None, 10)
        assert ds.store.primitive_for_run(up) == bad
        assert wait_for(lambda: panel.safety.run_id == up, 10)
        page.get_by_text("FAIL").first.wait_for(timeout=10_000)
        page.get_by_role("button", name="Download model").first.click()
        confirm = page.get_by_role("button", name="Download anyway").first
        confirm.wait_for(timeout=10_000)
        with page.expect_download(timeout=20_000) as dl2:
            confirm.click()
        assert Primitive.from_json(Path(dl2.value.path()).read_text()) == bad
