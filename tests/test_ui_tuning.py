"""The Tuning tab: a sweep as a job, its points, λ-choice rules, loading a point.

A real dashboard, a real job worker and a real (small) LSDP sweep; the last
test drives it from headless Chromium (skipped without /usr/bin/chromium).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.test_ui_training import RUN_TIMEOUT
from tests.ui_helpers import by_uuid, chromium, make_dashboard, open_page, require_chromium, wait_for


def _small_sweep(panel: Any) -> None:
    """7 short fits along λ2 (a few seconds on a busy machine)."""
    panel.grid1.value = "0.01"
    panel.grid2.value = "1e-8:1e-2:7"
    panel.max_iter.value = 2
    panel.n_jobs.value = 1


def add_noisy_demo(ds: Any, n: int = 100) -> int:
    """A short movement with 0.01 rad of noise: its trade-off curve has a knee (at the noise level)."""
    import numpy as np

    from app.data.recording import Recording
    from tests.test_ui_training import small_movement

    t, q = small_movement(ds.robot, n)
    q = q + 0.01 * np.random.default_rng(0).standard_normal(q.shape)
    rec_id = ds.store.add_recording(Recording(t=t, q=q, joint_names=tuple(ds.robot.joint_names),
                                              sample_rate=n / 1.0, name="noisy"))
    (demo_id,) = ds.store.add_demonstrations(rec_id, [(0, n)])
    ds.dash.select(rec_id, demo_id)
    return int(demo_id)


def _tuning(ds: Any) -> Any:
    from app.ui.train import tuning

    if not any(p.name == "tuning" for p in ds.app.ctx.panels):
        tuning.register(ds.app)
    return ds.dash.panels["tuning"]


class FakeTradeoff:
    """Stands in for the Compare tab's plot API (set_points / on_point_click) until it lands."""

    def __init__(self) -> None:
        self.series: dict[str, tuple[list, list]] = {}
        self.clicks: dict[str, Any] = {}

    def set_points(self, key, residual, acceleration, label=None, color=None):
        self.series[key] = (list(residual), list(acceleration))

    def on_point_click(self, key, callback):
        self.clicks[key] = callback


def test_a_sweep_job_fills_the_points_and_the_rules_load_them(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        add_noisy_demo(ds)
        if "compare" not in ds.dash.panels:          # the real plot when review's Compare tab is there
            ds.dash.panels["compare"] = type("Compare", (), {"tradeoff": FakeTradeoff()})()
        panel = _tuning(ds)
        _small_sweep(panel)
        with pytest.raises(ValueError, match="no sweep points"):
            panel.choose("knee")
        run_id = panel.start_sweep()
        assert wait_for(lambda: ds.store.get_run(run_id).status == "done", RUN_TIMEOUT), ds.store.get_run(run_id)
        assert wait_for(lambda: len(panel.points) == 7 and panel.progress.value == 100.0, 10)
        assert "done: 7 fits, 7 λ pairs" in panel.status.content
        assert len(panel.point.options) == 7 and panel.point.options[0].startswith("#1  λ1")
        plot = ds.dash.panels["compare"].tradeoff
        if isinstance(plot, FakeTradeoff):
            res, acc = plot.series["sweep"]
            assert len(res) == 7 and all(r > 0 for r in res)

        # a rule picks a point and loads its fit (a new run at exactly those λ's)
        choice = panel.choose("knee")
        assert "knee of the trade-off" in panel.reason.content
        new = max(r.id for r in ds.store.list_runs())
        assert wait_for(lambda: panel.loaded_run == new, RUN_TIMEOUT), ds.store.get_run(new)
        run = ds.store.get_run(new)
        assert run.method == "lsdp" and run.lambda1 == pytest.approx(choice.lambda1)
        assert run.lambda2 == pytest.approx(choice.lambda2)
        row = next(p for p in panel.points if p["lambda1"] == choice.lambda1 and p["lambda2"] == choice.lambda2)
        prim = ds.store.primitive_for_run(new)
        assert prim.n_features == row["n_features"]                  # the sweep's point, fitted again
        assert prim.metrics["residual_norm"] == pytest.approx(row["residual_norm"], rel=1e-6)

        # loading it again reuses the stored run; a target nobody meets says so
        assert panel.load_point(panel.points.index(row)) == new
        panel.tolerance.value = "1e-9rad"
        panel.choose("target")
        assert "no fit reaches" in panel.reason.content
        with pytest.raises(ValueError, match="cross-validation"):
            panel.choose("cv")
        if isinstance(plot, FakeTradeoff) and "sweep" in plot.clicks:
            plot.clicks["sweep"](0)
            assert wait_for(lambda: panel.loaded_run is not None, RUN_TIMEOUT)
        panel.close()


def test_bad_requests_are_refused(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", attach=True, with_jobs=False) as ds:
        panel = _tuning(ds)
        with pytest.raises(ValueError, match="no job worker"):
            panel.start_sweep()
        panel.close()


@pytest.mark.browser
@pytest.mark.timeout(240)
def test_sweep_in_the_browser(tmp_path: Path) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", attach=True, per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)   # attach_part2 gave every tab its Tuning tab
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        add_noisy_demo(ds)
        panel = ds.dash.panels["tuning"]
        _small_sweep(panel)
        page.get_by_role("tab", name="Tuning").first.click()
        page.get_by_role("button", name="Start sweep").first.click()
        assert wait_for(lambda: panel.run_id is not None, 10)
        assert wait_for(lambda: len(panel.points) == 7, RUN_TIMEOUT), panel.status.content
        bar = by_uuid(page, panel.progress).locator('[role="progressbar"]').first
        if not bar.count():
            bar = page.locator('[role="progressbar"]').first
        assert wait_for(lambda: bar.get_attribute("aria-valuenow") == "100", 20)
        page.get_by_text("done: 7 fits").first.wait_for(timeout=10_000)
        n_runs = len(ds.store.list_runs())
        page.get_by_role("button", name="Knee").first.click()
        page.get_by_text("knee of the trade-off").first.wait_for(timeout=10_000)
        assert wait_for(lambda: len(ds.store.list_runs()) == n_runs + 1, 10)
        assert wait_for(lambda: panel.loaded_run == max(r.id for r in ds.store.list_runs()), RUN_TIMEOUT)
        page.get_by_text(f"Showing run #{panel.loaded_run}").first.wait_for(timeout=10_000)
