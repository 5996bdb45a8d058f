"""The dashboard in headless Chromium (skipped without /usr/bin/chromium)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.test_ui_server import csv_bytes, one_serve
from tests.ui_helpers import (
    canvas_is_not_uniform,
    chromium,
    make_dashboard,
    open_page,
    require_chromium,
    row,
    slider_value,
    wait_for,
)

pytestmark = [pytest.mark.browser, pytest.mark.timeout(120)]


def file_input(page, dash, handle=None, index: int = 0):
    """The hidden <input type=file> of an upload button (default "Upload recording";
    ``index`` is its place among the page's file inputs, the fallback)."""
    inputs = page.locator('input[type="file"]')
    uuid = (handle or dash.recordings.upload)._impl.uuid
    own = page.locator(f'[id="{uuid}"] input[type="file"], input[type="file"][id="{uuid}"]')
    return own.first if own.count() else inputs.nth(index)


def test_dashboard_in_browser_play_upload_second_tab(tmp_path: Path) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)
        # the robot is drawn: the canvas is not one colour
        assert wait_for(lambda: canvas_is_not_uniform(page), 15)

        # Play advances the Time slider, the button reads Pause, then Play again
        before = slider_value(page, "Time")
        page.get_by_role("button", name="Play", exact=True).first.click()
        page.get_by_role("button", name="Pause", exact=True).first.wait_for(timeout=5000)
        assert wait_for(lambda: slider_value(page, "Time") > before + 0.05, 5)
        page.get_by_role("button", name="Pause", exact=True).first.click()
        page.get_by_role("button", name="Play", exact=True).first.wait_for(timeout=5000)
        assert not ds.dash.player.playing

        # scrubbing the Time slider moves the playback clock (server side)
        player = ds.dash.player
        # start well inside the 1 s clip: under load the pause may land near its end,
        # where the slider cannot move further right
        player.seek(0.3)
        assert wait_for(lambda: abs(slider_value(page, "Time") - round(player.time, 2)) < 0.006, 5)
        start = slider_value(page, "Time")
        thumb = row(page, "Time").locator('[role="slider"]').first
        thumb.focus()
        for _ in range(5):
            thumb.press("ArrowRight")
        assert wait_for(
            lambda: slider_value(page, "Time") > start + 0.045
            and abs(player.time - slider_value(page, "Time")) < 0.006,
            5,
        ), (start, slider_value(page, "Time"), player.time)
        assert not player.playing

        # a second tab, then an upload from the first
        page2 = open_page(ctx, ds.url)
        t, q = one_serve(ds.robot)
        path = tmp_path / "my_serve.csv"
        path.write_bytes(csv_bytes(t, q, ds.robot.joint_names))
        n_before = len(ds.store.list_recordings())
        file_input(page, ds.dash).set_input_files(str(path))
        assert wait_for(lambda: len(ds.store.list_recordings()) == n_before + 1, 15)
        rec = ds.store.list_recordings()[-1]
        assert rec.name == "my_serve" and rec.n_samples == t.size
        assert np.allclose(ds.store.get_recording(rec.id).q, q, atol=1e-6)
        # the uploader sees the notification and the new recording selected; the
        # second tab lists it too but keeps its own selection (one view per tab)
        page.get_by_text("Recording uploaded").first.wait_for(timeout=10000)
        label = f"{rec.id}: my_serve"
        selected = row(page, "Recording").locator("input").first
        assert wait_for(lambda: label in selected.input_value(), 10)
        views = ds.app.wait_views(2)
        other = next(v for v in views if v is not ds.dash)
        assert wait_for(lambda: any(label in o for o in other.recordings.recording.options), 10)
        assert other.selected_recording_id() != rec.id
        assert label not in row(page2, "Recording").locator("input").first.input_value()

        # attach a ball file to it: the scene shows the balls
        tb = np.linspace(0.05, 0.9, 30)
        ball_path = tmp_path / "ball_9.txt"
        np.savetxt(ball_path, np.column_stack([tb, -0.7 + 0 * tb, -2.0 + tb, -0.4 + 0.2 * tb]), fmt="%.4e")
        file_input(page, ds.dash, ds.dash.recordings.ball_upload, 1).set_input_files(str(ball_path))
        assert wait_for(lambda: ds.store.list_recordings()[-1].has_balls, 15)
        assert wait_for(lambda: ds.dash._clip.balls is not None and ds.dash.scene.balls.visible, 10)
        page.get_by_text("Ball file attached").first.wait_for(timeout=10000)

        # delete its demonstration, then the recording, each with the confirmation dialog
        page.get_by_text("Manage", exact=True).first.click()
        (demo_id,) = [d.id for d in ds.store.list_demonstrations(rec.id)]
        page.get_by_role("button", name="Delete demonstration").first.click()
        page.get_by_text("Its recording stays").first.wait_for(timeout=5000)
        page.get_by_role("button", name="Delete", exact=True).first.click()
        assert wait_for(lambda: ds.store.list_demonstrations(rec.id) == [], 10)
        # the store changes first, the dashboard's selection right after it
        assert wait_for(lambda: ds.dash.current_demo_id() is None
                        and ds.dash.selected_recording_id() == rec.id, 10)
        assert len(ds.store.list_recordings()) == n_before + 1 and demo_id not in ds.dash.selected_demo_ids()
        page.get_by_role("button", name="Delete recording").first.click()
        page.get_by_text("This cannot be undone").first.wait_for(timeout=5000)
        page.get_by_role("button", name="Delete", exact=True).first.click()
        assert wait_for(lambda: len(ds.store.list_recordings()) == n_before, 10)
        assert wait_for(lambda: ds.dash.selected_recording_id() != rec.id, 10)
