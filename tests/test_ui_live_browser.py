"""The Live panel in headless Chromium: record several movements replayed into a running server."""

from __future__ import annotations

import argparse
import re
import subprocess
import time
from pathlib import Path

import numpy as np

from app.data.formats import write_npz
from app.data.recording import Recording
from app.ui.live.panel import start_for
from test_cli import ENV, LSDP
from tests.live_helpers import moves_with_rests
from tests.ui_helpers import chromium, make_dashboard, open_page, wait_for


def test_record_replayed_movements_in_the_browser(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", per_client=True, load_builtin=False) as ds, chromium() as ctx:
        robot_names = tuple(ds.robot.joint_names)
        base, where = moves_with_rests(4, n_joints=len(robot_names), rate=500.0, seed=6, t0=20.0, rest=0.8)
        rec = Recording(t=base.t, q=base.q, joint_names=robot_names, sample_rate=500.0, source="moves")
        write_npz(tmp_path / "moves.npz", rec)
        live = start_for(ds.app, argparse.Namespace(listen="127.0.0.1:0", zmq=None, watch=None))
        try:
            port = live.hub.sources[0].port
            page = open_page(ctx, ds.url)
            page.get_by_role("tab", name="Live").click()
            page.get_by_text(re.compile(r"listening on udp://127\.0\.0\.1")).wait_for(timeout=30_000)
            page.get_by_role("button", name="Record", exact=True).click()
            page.get_by_text("● recording").wait_for(timeout=30_000)
            replay = subprocess.Popen([*LSDP, "replay", "moves.npz", "--to", f"udp://127.0.0.1:{port}", "--speed",
                                       "1", "--quiet"], cwd=tmp_path, env=ENV, stderr=subprocess.PIPE, text=True)
            try:
                # while receiving at 500 Hz the strip shows a curve on a y axis with a finite range (item 5)
                uuid = ds.dash.panels["live"].strip._impl.uuid
                page.get_by_text(re.compile(r"receiving \d+ Hz")).wait_for(timeout=60_000)
                page.wait_for_function(
                    """uuid => { const c = window.__viserTestpoints?.uplots?.[uuid]?.chart;
                    return c && c.data[1].length > 100 && Math.max(...c.data[1]) > 0.5
                        && Number.isFinite(c.scales.y.min) && Number.isFinite(c.scales.y.max)
                        && c.scales.y.max > c.scales.y.min; }""", arg=uuid, timeout=60_000)
            finally:
                assert replay.wait(timeout=300) == 0, replay.stderr.read() if replay.stderr else ""
            page.get_by_text(f"samples {rec.n_samples}").wait_for(timeout=60_000)
            page.get_by_text(re.compile(rf"{len(where)} movement\(s\) kept")).wait_for(timeout=30_000)
            text = ds.dash.panels["live"].candidates_md.content  # numbered as listed: #1 … #4 (item 5)
            assert all(f"#{k} " in text for k in range(1, len(where) + 1)) and f"#{len(where) + 1} " not in text
            view = ds.dash
            assert view.panels["live"]._pose_version > 0  # the tab's robot followed the stream
            # a tab opened after the source stopped does not take the last live pose as the robot's (item 5)
            wait_for(lambda: live.hub.status()["state"] == "silent", timeout_s=30)
            before = set(map(id, live.ui.panels()))
            open_page(ctx, ds.url)
            assert wait_for(lambda: len(live.ui.panels()) > len(before), timeout_s=30)
            time.sleep(0.5)  # several pose ticks
            fresh = [p for p in live.ui.panels() if id(p) not in before]
            assert fresh and all(p._pose_version == -1 for p in fresh)
            page.get_by_role("button", name="Stop recording", exact=True).click()
            assert wait_for(lambda: len(ds.store.list_recordings()) == 1, timeout_s=60)
        finally:
            live.close()
        (info,) = ds.store.list_recordings()
        got = ds.store.get_recording(info.id)
        np.testing.assert_array_equal(got.q, rec.q)  # every sample arrived, in order
        assert got.t[0] == rec.t[0] and got.joint_names == robot_names
        demos = ds.store.list_demonstrations(info.id)
        assert len(demos) == len(where)
        for d, (a, b) in zip(demos, where, strict=True):  # the demonstrations are the movements
            assert d.start <= a and d.stop >= b
        assert wait_for(lambda: view.selected_recording_id() == info.id, timeout_s=30)
