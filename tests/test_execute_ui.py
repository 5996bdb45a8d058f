"""The Execute tab without a browser: run on the in-process simulated WAM, stored as a recording;
only the tab that pressed Run stops it; the approach is drawn. One browser test sees the plot."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from app.ui.execute import start_for
from app.ui.execute.state import Busy
from execute_helpers import short_primitive
from tests.ui_helpers import chromium, make_dashboard, open_page, wait_for


def _with_primitive(ds) -> int:
    prim = short_primitive(ds.robot, seconds=0.4, amp=0.2)
    run_id = ds.store.create_run("lsdp", 1e-3, 1e-6, [], {"source": "upload"})
    ds.store.save_primitive(run_id, prim)
    return run_id


def test_run_on_the_simulated_robot_is_stored_and_owned(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        run_id = _with_primitive(ds)
        handle = start_for(ds.app, argparse.Namespace(sim_robot=True, allow_motion=None))
        try:
            panel = ds.dash.panels["execute"]
            panel.refresh_primitives()
            assert panel.primitive.value == f"#{run_id} lsdp"
            assert panel.preview() > 10  # the approach from the simulated arm's pose, drawn
            panel.speed.value = 0.8
            panel.run()
            with pytest.raises(Busy, match="running"):
                panel.run()
            with pytest.raises(Busy, match="another tab"):
                handle.controller.stop(object())
            assert handle.controller.wait(30)
            out = handle.controller.last
            assert out["status"] == "done", out
            info = ds.store.execution_for_recording(out["recording_id"])
            assert info.primitive_id is not None and info.speed == 0.8 and info.target == "sim"
            rec = ds.store.get_recording(out["recording_id"])
            assert rec.q.shape == info.q_cmd.shape and np.allclose(np.diff(rec.t), 0.002)
            assert info.metrics["max"] < 0.02  # the simulated WAM tracked it
            assert "done" in panel.status.content and "Stored as recording" in panel.status.content
        finally:
            handle.close()


def test_no_option_no_tab_and_both_refused(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        assert start_for(ds.app, argparse.Namespace(sim_robot=False, allow_motion=None)) is None
        with pytest.raises(ValueError, match="choose one"):
            start_for(ds.app, argparse.Namespace(sim_robot=True, allow_motion="udp://127.0.0.1:9"))
        assert "execute" not in ds.dash.panels


def test_browser_runs_a_primitive_and_sees_the_tracking_plot(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", per_client=True, load_builtin=False) as ds, chromium() as ctx:
        _with_primitive(ds)
        handle = start_for(ds.app, argparse.Namespace(sim_robot=True, allow_motion=None))
        try:
            page = open_page(ctx, ds.url)
            page.get_by_role("tab", name="Execute").click()
            page.get_by_role("button", name="Run", exact=True).click()
            page.get_by_text("Stored as recording").wait_for(timeout=60_000)
            panel = ds.dash.panels["execute"]
            assert wait_for(lambda: panel.plots.points > 50, timeout_s=10)
            page.get_by_text("commanded vs measured").first.wait_for(timeout=10_000)
        finally:
            handle.close()
