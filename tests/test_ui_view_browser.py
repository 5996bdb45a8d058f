"""The dashboard's page in headless Chromium at 1400 px (issue 10, part B):

- keys pressed on a panel control (a slider clicked or focused, a button)
  never move the 3D camera, while ←/→ still step the playback and ↑ still
  turns the camera when the 3D view has the focus;
- the tab strip is one row and no tab label is cut; no plot's y tick labels
  are cut at the plot's left or top edge (joint plots, segmentation, ranking
  path and tools, trade-off; defect 9);
- the Ranking tab's path plot downloads as CSV, SVG and PNG;
- a fresh upload of seven real serves previews seven windows, whatever the
  recording viewed before had (defect 4).
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.test_ui_browser import file_input
from tests.test_ui_server import csv_bytes, one_serve
from tests.ui_helpers import chromium, make_dashboard, open_page, require_chromium, row, slider_value, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]

#: Per shown uPlot canvas: in its y-axis band (left of the plot area, full
#: height), the first column and the first row holding ink of the tick labels (-1: none drawn).
_AXIS_INK_JS = """() => Array.from(document.querySelectorAll('.uplot')).filter(u => u.offsetParent !== null).map(u => {
  const c = u.querySelector('canvas'), over = u.querySelector('.u-over');
  const left = Math.round(parseFloat(over.style.left) * devicePixelRatio);
  const h = Math.round((parseFloat(over.style.top) + parseFloat(over.style.height)) * devicePixelRatio);
  const px = c.getContext('2d').getImageData(0, 0, Math.max(left, 1), Math.max(h, 1)).data;
  let first = -1, top = -1;
  for (let x = 0; x < left && first < 0; x++)
    for (let y = 0; y < h; y++) if (px[(y * left + x) * 4 + 3] > 40) { first = x; break; }
  for (let y = 0; y < h && top < 0; y++)  // the tick labels, not the 10 px tick marks next to the plot
    for (let x = 0; x < left - 12; x++) if (px[(y * left + x) * 4 + 3] > 40) { top = y; break; }
  const title = u.querySelector('.u-title');
  return {title: title ? title.textContent : '', first: first, top: top, band: left};
})"""

_TABS_JS = """() => { const tabs = Array.from(document.querySelectorAll('[data-dock-strip] > [data-dock-tab]'));
  const strip = tabs[0].parentElement.getBoundingClientRect();
  return {labels: tabs.map(t => t.textContent.trim()),
          rows: new Set(tabs.map(t => Math.round(t.getBoundingClientRect().top))).size,
          cut: tabs.filter(t => { const s = t.querySelector('span'); return s.scrollWidth > s.clientWidth + 0.5; })
                   .map(t => t.textContent.trim()),
          inside: tabs.every(t => t.getBoundingClientRect().right <= strip.right + 0.5),
          first_row: tabs.filter(t => Math.round(t.getBoundingClientRect().top) === Math.round(tabs[0].getBoundingClientRect().top))
                         .map(t => t.textContent.trim())}; }"""


def _axis_ink(page: Any) -> list[dict[str, Any]]:
    """:data:`_AXIS_INK_JS` once every shown plot has drawn its labels (a slow machine draws late)."""
    got: list[dict[str, Any]] = []

    def drawn() -> bool:
        got[:] = page.evaluate(_AXIS_INK_JS)
        return bool(got) and all(p["first"] >= 0 for p in got)

    wait_for(drawn, 20, period=0.3)
    return got


def _camera(view: Any) -> np.ndarray:
    cam = view.client.camera
    return np.concatenate([np.asarray(cam.position, float), np.asarray(cam.wxyz, float)])


def _settle(page: Any, view: Any) -> np.ndarray:
    """Wait until the camera the tab reports stops moving; returns its pose."""
    def still() -> bool:
        p0 = _camera(view)
        page.wait_for_timeout(400)
        return bool(np.allclose(_camera(view), p0, atol=1e-9))

    assert wait_for(still, 20)
    return _camera(view)


def _hold(page: Any, key: str, ms: int = 300) -> None:
    """Hold ``key`` down (viser's camera moves while a key is held)."""
    page.keyboard.down(key)
    page.wait_for_timeout(ms)
    page.keyboard.up(key)


def _lsdp_run(ds: Any, demo_id: int) -> tuple[int, Any]:
    """A finished LSDP run with its ranking path on ``demo_id`` (fitted here, no worker)."""
    from app.core import LSDP

    demo = ds.store.get_demonstration(demo_id)
    prim = LSDP().fit(demo.t, demo.q).primitive_
    with ds.store.transaction():
        rid = ds.store.create_run("lsdp", prim.lambda1, prim.lambda2, [demo_id], {})
        ds.store.save_primitive(rid, prim)
        ds.store.update_run(rid, status="done", progress=100.0)
    return rid, prim


def _download(page: Any, button: Any) -> tuple[str, bytes]:
    with page.expect_download(timeout=30_000) as dl:
        button.click()
    return dl.value.suggested_filename, Path(dl.value.path()).read_bytes()


def _no_dead_writes(recwarn: pytest.WarningsRecorder) -> None:
    """viser warns when a handle of a gone tab (or a stopped server) is updated."""
    dead = [str(w.message) for w in recwarn if "closed connection" in str(w.message)]
    assert not dead, dead


def test_page_keys_layout_and_ranking_figures_at_1400px(tmp_path: Path, recwarn: pytest.WarningsRecorder) -> None:
    require_chromium()
    from app.ui.live.panel import start_for

    with make_dashboard(tmp_path / "s.sqlite", per_client=True, attach=True, with_jobs=False) as ds, \
            chromium((1400, 900)) as ctx:
        live = start_for(ds.app, argparse.Namespace(listen="none", zmq=None, watch=None))  # the Live tab, as served
        try:
            page = open_page(ctx, ds.url)
            view = ds.dash
            page.get_by_role("tab", name="Live").first.wait_for(timeout=30_000)

            # --- the tab strip: every label whole (defect 9), the teach-in tabs on the first row
            tabs: dict[str, Any] = {}
            expected = {"Recordings", "Plots", "Live", "Train", "Ranking", "Export", "Compare", "Tuning",
                        "Improve", "Generalise"}  # Execute only with a target (lsdp serve --sim-robot)

            def laid_out() -> bool:  # the dock places a tab one render after it is registered
                tabs.update(page.evaluate(_TABS_JS))
                return expected <= set(tabs["labels"])

            assert wait_for(laid_out, 30, period=0.3), tabs
            assert tabs["rows"] <= 2 and not tabs["cut"] and tabs["inside"], tabs
            assert tabs["first_row"][:3] == ["Recordings", "Plots", "Live"] and "Export" in tabs["first_row"], tabs

            # --- keys on panel controls leave the camera alone
            cam = _settle(page, view)
            speed = row(page, "Speed ×")
            speed.locator(".mantine-Slider-root").first.click()  # a click focuses the track, not the thumb
            assert wait_for(lambda: view.player.speed == slider_value(page, "Speed ×"), 10)
            before = view.player.speed
            for key, step in (("ArrowUp", 0.25), ("ArrowDown", -0.25), ("ArrowRight", 0.25), ("ArrowLeft", -0.25)):
                _hold(page, key)
                assert wait_for(lambda: abs(view.player.speed - (before + step)) < 1e-9, 5), (key, view.player.speed)
                before = view.player.speed
                page.wait_for_timeout(300)
                assert np.allclose(_camera(view), cam, atol=1e-6), key
            thumb = row(page, "Time").locator('[role="slider"]').first
            thumb.focus()
            for key in ("ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"):
                _hold(page, key)
                page.wait_for_timeout(300)
                assert np.allclose(_camera(view), cam, atol=1e-6), ("Time slider", key)
            page.get_by_role("button", name="◀ back").first.focus()
            for key in ("ArrowUp", "ArrowDown", "w"):
                _hold(page, key)
                page.wait_for_timeout(300)
                assert np.allclose(_camera(view), cam, atol=1e-6), ("button", key)
            # nothing focused: ←/→ step the playback, and do not turn the camera
            page.evaluate("() => document.activeElement && document.activeElement.blur()")
            view.player.pause()
            view.player.seek(0.0)
            assert wait_for(lambda: view.player.time == 0.0, 5)
            page.keyboard.press("ArrowRight")
            dt = float(view._clip.t[1] - view._clip.t[0])
            assert wait_for(lambda: abs(view.player.time - dt) < 1e-9, 5), view.player.time
            page.keyboard.press("ArrowLeft")
            assert wait_for(lambda: view.player.time == 0.0, 5), view.player.time
            page.wait_for_timeout(300)
            assert np.allclose(_camera(view), cam, atol=1e-6)
            # the 3D view clicked: ←/→ still step; ↑ turns the camera, as viser intends
            page.locator("canvas[data-engine]").click(position={"x": 300, "y": 700})
            cam = _settle(page, view)
            page.keyboard.press("ArrowRight")
            assert wait_for(lambda: abs(view.player.time - dt) < 1e-9, 5), view.player.time
            page.wait_for_timeout(300)
            assert np.allclose(_camera(view), cam, atol=1e-6)
            _hold(page, "ArrowUp", 1000)
            assert wait_for(lambda: not np.allclose(_camera(view), cam, atol=1e-3), 5)

            # --- y tick labels are whole: no ink in a plot's first columns (defect 9)
            shown: list[dict[str, Any]] = []
            page.get_by_role("tab", name="Recordings").first.click()
            page.wait_for_timeout(800)
            shown += _axis_ink(page)
            page.get_by_role("tab", name="Plots").first.click()
            page.wait_for_timeout(800)
            # accelerations have the widest labels
            row(page, "Joint plots show").locator("input").first.click()
            page.get_by_role("option", name="acceleration [rad/s²]").first.click()
            assert wait_for(lambda: view.plots.quantity.value == "acceleration [rad/s²]", 10)
            page.wait_for_timeout(800)
            shown += _axis_ink(page)

            # --- the ranking path: plot, then CSV / SVG / PNG of it
            rid, prim = _lsdp_run(ds, view.current_demo_id())
            ranking = view.training_panel.ranking
            ranking.show(rid, prim)
            page.get_by_role("tab", name="Ranking").first.click()
            page.get_by_text("Path figure").first.wait_for(timeout=20_000)
            page.wait_for_timeout(800)
            shown += _axis_ink(page)
            page.get_by_role("tab", name="Compare").first.click()
            view.set_ghosts([rid])
            compare = view.panels["compare"]
            assert wait_for(lambda: compare.tradeoff.frontier is not None, 120)
            page.get_by_text("Trade-off and frontier").first.wait_for(timeout=20_000)
            page.wait_for_timeout(800)
            shown += _axis_ink(page)
            titles = [p["title"] for p in shown]
            assert any(t.startswith("q1") for t in titles) and any("Elastic Net path" in t for t in titles), titles
            assert any("joint speed" in t for t in titles), titles
            cut = [p for p in shown if p["first"] < 2 or p["top"] < 1]  # -1: no labels drawn at all
            assert not cut, cut  # every y-axis band has its labels inside the canvas

            assert any("Trade-off" in t for t in titles), titles
            page.get_by_role("tab", name="Ranking").first.click()
            group = row(page, "Path figure")
            name, data = _download(page, group.get_by_role("button", name="Download CSV"))
            assert name == "ranking-path.csv"
            rows = list(csv.reader(io.StringIO(data.decode())))
            order = prim.ranking["order"]
            assert rows[0][0] == "‖θ‖₂₁ / max" and rows[0][1:] == [f"#{r + 1} feature {j}" for r, j in enumerate(order)]
            x = np.asarray(prim.ranking["x_norm"], float)
            got = np.array([[float(v) if v else np.nan for v in r] for r in rows[1:]])
            np.testing.assert_allclose(got[:, 0], x)
            np.testing.assert_allclose(got[:, 1], np.asarray(prim.ranking["curves"], float)[order[0]])
            name, data = _download(page, group.get_by_role("button", name="SVG"))
            assert name == "ranking-path.svg" and data.startswith(b"<?xml") and b"</svg>" in data
            assert f"#1 feature {order[0]}".encode() in data and f"run {rid}".encode() in data
            name, data = _download(page, group.get_by_role("button", name="PNG"))
            assert name == "ranking-path.png" and data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 5000
            assert [n for n, _ in view.downloads][-3:] == ["ranking-path.csv", "ranking-path.svg", "ranking-path.png"]

            # --- the tab closes: its view is torn down, and nothing more is drawn or sent to it
            rec_id, demo_id = view.selected_recording_id(), view.current_demo_id()
            other = [d.id for d in ds.store.list_demonstrations(rec_id) if d.id != demo_id][0]
            page.close()
            assert wait_for(lambda: view not in ds.app.views(), 20)
            # the view leaves the list before its teardown has stopped the player: wait for both
            assert wait_for(lambda: view.closed and not view.player.alive, 20)
            view.select(rec_id, other)
            view.show_primitive(prim, rid)
            view.shade("limits", [(0.1, 0.2)])
            ranking.show(rid, prim)  # a panel's own handles, as a late job result would
            ds.store.rename_recording(rec_id, "renamed while the tab is gone")
            ds.app.ctx.poll()
            assert view.current_demo_id() == demo_id  # the gone tab's view did not move
            # checked while the server runs (a write after it stopped is shutdown order, harmless)
            _no_dead_writes(recwarn)
        finally:
            live.close()


def seven_serves_text(serves_dir: Path, ids: range = range(14, 21), rate: float = 500.0) -> bytes:
    """The seven real serves robot_14 … robot_20 as one SL text dump (8 columns,
    a constant time stamp like the lab's), each held 0.5 s before and after,
    joined by slow moves (peak joint speed 0.15 rad/s, far below a serve's)."""
    parts, prev = [], None
    for i in ids:
        q = np.loadtxt(serves_dir / f"robot_{i}.txt")[:, 1:8]
        if prev is not None:
            dq = q[0] - prev
            duration = max(2.0, 1.875 * float(np.linalg.norm(dq)) / 0.15)  # min-jerk peak speed 1.875 |dq| / T
            s = np.arange(1, int(duration * rate)) / (duration * rate)
            parts.append(prev + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, dq))
        hold = int(0.5 * rate)
        parts += [np.repeat(q[:1], hold, axis=0), q, np.repeat(q[-1:], hold, axis=0)]
        prev = q[-1]
    q = np.vstack(parts)
    stamp = np.full((q.shape[0], 1), 241.65)
    buf = io.StringIO()
    np.savetxt(buf, np.hstack([stamp, q]), fmt="%.4e", delimiter="\t")
    return buf.getvalue().encode()


def test_fresh_seven_serve_upload_previews_seven_windows(tmp_path: Path, serves_dir: Path,
                                                        recwarn: pytest.WarningsRecorder) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)
        view = ds.dash
        panel = view.recordings
        # first a single serve (stored as one demonstration): d follows it to 1
        t, q = one_serve(ds.robot)
        single = tmp_path / "one serve.csv"
        single.write_bytes(csv_bytes(t, q, ds.robot.joint_names))
        file_input(page, view).set_input_files(str(single))
        assert wait_for(lambda: len(ds.store.list_recordings()) == 2, 30)
        assert wait_for(lambda: int(panel.seg_d.value) == 1, 10), panel.seg_d.value
        # then seven serves in one file: its own count, seven windows previewed
        seven = tmp_path / "serves_14-20.txt"
        seven.write_bytes(seven_serves_text(serves_dir))
        file_input(page, view).set_input_files(str(seven))
        assert wait_for(lambda: len(ds.store.list_recordings()) == 3, 60)
        assert wait_for(lambda: panel._preview is not None and len(panel._preview[1]) == 7, 30), panel._preview
        page.get_by_text("Preview: 7 window(s) of 1 s").first.wait_for(timeout=20_000)
        assert int(panel.seg_d.value) == 7
        rate = 500.0
        starts = [a / rate for a, _ in panel._preview[1]]
        assert all(b - a > 1.0 for a, b in zip(starts, starts[1:]))  # seven distinct movements
        page.get_by_role("button", name="Accept segmentation").first.click()
        rec_id = view.selected_recording_id()
        assert wait_for(lambda: len(ds.store.list_demonstrations(rec_id)) == 7, 20)
        # checked while the server runs: a background thread finishing after the server
        # stopped (shutdown order) may queue one last update, which is harmless
        _no_dead_writes(recwarn)
