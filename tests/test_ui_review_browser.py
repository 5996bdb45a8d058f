"""The review loop in headless Chromium (issue 10): two tabs with independent
playback, playback keys (and arrows on a slider leave the camera alone),
several ghosts with their legend, the trade-off plot and its CSV download,
trim and sets from the form, and no phantom upload notification on reload."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.test_ui_browser import file_input
from tests.test_ui_review import ridge_runs
from tests.test_ui_server import csv_bytes, one_serve
from tests.ui_helpers import chromium, make_dashboard, open_page, require_chromium, row, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]


def _blur(page) -> None:
    page.evaluate("() => { if (document.activeElement) document.activeElement.blur(); }")


def test_review_loop_in_two_tabs(tmp_path: Path) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)
        v1 = ds.dash
        runs = ridge_runs(ds, v1.current_demo_id(), [1e-6, 1e-3, 1.0])
        page2 = open_page(ctx, ds.url)
        v2 = next(v for v in ds.app.wait_views(2) if v is not v1)
        v1.ctx.poll()
        dur = v1.player.duration
        assert dur > 0.5 and v2.player.time == 0.0

        def settled() -> bool:
            p0 = np.array(v1.client.camera.position, dtype=float)
            page.wait_for_timeout(400)
            return bool(np.allclose(np.array(v1.client.camera.position, dtype=float), p0, atol=1e-9))

        assert wait_for(settled, 15)
        cam = np.array(v1.client.camera.position, dtype=float)
        # keys in tab 1 move tab 1 only (and ←/→ are step keys: the camera stays)
        _blur(page)
        page.keyboard.press("End")
        assert wait_for(lambda: abs(v1.player.time - dur) < 1e-9, 5), v1.player.time
        page.keyboard.press("Home")
        assert wait_for(lambda: v1.player.time == 0.0, 5)
        page.keyboard.press("ArrowRight")
        dt = float(v1._clip.t[1] - v1._clip.t[0])
        assert wait_for(lambda: abs(v1.player.time - dt) < 1e-9, 5), v1.player.time
        page.keyboard.press("Shift+ArrowRight")
        assert wait_for(lambda: abs(v1.player.time - (dt + 0.1)) < 1e-9, 5), v1.player.time
        page.keyboard.press("Space")
        assert wait_for(lambda: v1.player.playing, 5)
        assert not v2.player.playing and v2.player.time == 0.0  # the other tab did not move
        page.keyboard.press("Space")
        assert wait_for(lambda: not v1.player.playing, 5)

        # arrows on a focused slider move the slider, never the camera
        thumb = row(page, "Speed ×").locator('[role="slider"]').first
        thumb.focus()
        thumb.press("ArrowLeft")
        assert wait_for(lambda: v1.player.speed == 0.75, 5), v1.player.speed
        page.wait_for_timeout(400)
        assert np.allclose(np.array(v1.client.camera.position, dtype=float), cam, atol=1e-6)
        assert v2.player.speed == 1.0

        # tab 2 reviews another demonstration; tab 1 keeps its own
        other = [d.id for d in ds.store.list_demonstrations(v1.selected_recording_id())][1]
        first = v1.current_demo_id()
        v2.select(v2.selected_recording_id(), other)
        assert v2.current_demo_id() == other and v1.current_demo_id() == first

        # several ghosts with their legend, and the trade-off plot
        page.get_by_role("tab", name="Compare").first.click()
        v1.set_ghosts(runs)
        for r in runs:
            page.get_by_text(f"run #{r} ridge").first.wait_for(timeout=10_000)
        page.get_by_text("solid: the demonstration").first.wait_for(timeout=10_000)
        assert len(v1.scene.ghosts) >= 3 and sum(g.frame.visible for g in v1.scene.ghosts) == 3
        assert v2.ghost_runs() == [max(runs)] or v2.ghost_runs() == []  # tab 2 has its own ghosts
        page.get_by_text("Trade-off and frontier").first.wait_for(timeout=10_000)
        compare = v1.panels["compare"]
        assert wait_for(lambda: compare.tradeoff.frontier is not None, 60)
        buttons = page.get_by_role("button", name="Download CSV", exact=True).locator("visible=true")
        with page.expect_download(timeout=20_000) as dl:
            buttons.first.click()
        text = Path(dl.value.path()).read_text()
        assert dl.value.suggested_filename == "tradeoff.csv" and "frontier" in text and "ridge" in text

        # trim from the numbers, and a set named in the form
        page.get_by_role("tab", name="Recordings").first.click()
        cur = v1.curation
        for label, value in (("Start [s]", "0.1"), ("Stop [s]", "0.7")):
            box = row(page, label).locator("input").first
            box.fill(value)
            box.press("Enter")
        assert wait_for(lambda: abs(float(cur.stop.value) - 0.7) < 1e-9 and abs(float(cur.start.value) - 0.1) < 1e-9, 10)
        page.get_by_role("button", name="Apply trim").first.click()
        d = ds.store.list_demonstrations(v1.selected_recording_id())[0]
        rate = ds.store.list_recordings()[0].sample_rate
        assert wait_for(lambda: (ds.store.list_demonstrations(v1.selected_recording_id())[0].start,
                                 ds.store.list_demonstrations(v1.selected_recording_id())[0].stop)
                        == (round(0.1 * rate), round(0.7 * rate)), 10), d
        assert wait_for(lambda: abs(v1._clip.duration - (round(0.7 * rate) - round(0.1 * rate) - 1) / rate) < 1e-9, 10)
        page.get_by_text("Sets", exact=True).first.click()
        box = row(page, "Set name").locator("input").first
        box.fill("good ones")
        box.press("Enter")
        assert wait_for(lambda: cur.set_name.value == "good ones", 10)
        page.get_by_role("button", name="New", exact=True).locator("visible=true").first.click()
        assert wait_for(lambda: [s.name for s in ds.store.list_sets()] == ["good ones"], 10)
        assert ds.store.list_sets()[0].demo_ids == (first,)

        # an upload in tab 1, then tab 2 reloads: no phantom "Uploading undefined" (defect 1)
        t, q = one_serve(ds.robot)
        path = tmp_path / "serve_x.csv"
        path.write_bytes(csv_bytes(t, q, ds.robot.joint_names))
        n = len(ds.store.list_recordings())
        file_input(page, v1).set_input_files(str(path))
        assert wait_for(lambda: len(ds.store.list_recordings()) == n + 1, 15)
        page2.reload()
        page2.get_by_role("button", name="Play").first.wait_for(timeout=30_000)
        page2.wait_for_timeout(1500)
        assert page2.get_by_text("undefined").count() == 0
        assert page2.get_by_text("uploaded successfully").count() == 0
