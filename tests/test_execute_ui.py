"""The Execute tab and the Compare tab's on-robot rows without a browser (one dashboard), and one
browser test that runs a primitive on the in-process simulated WAM and sees the tracking plot."""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from app.execute.figures import on_robot_figures
from app.robots import get_robot
from app.ui.execute import start_for
from app.ui.execute.state import Busy
from execute_helpers import short_primitive
from tests.ui_helpers import chromium, make_dashboard, open_page, wait_for

SIM = argparse.Namespace(sim_robot=True, allow_motion=None)


def _with_primitive(ds, seconds: float = 0.4, amp: float = 0.2) -> int:
    run_id = ds.store.create_run("lsdp", 1e-3, 1e-6, [], {"source": "upload"})
    ds.store.save_primitive(run_id, short_primitive(ds.robot, seconds=seconds, amp=amp))
    return run_id


def test_targets_need_an_option_and_only_one() -> None:
    assert start_for(None, argparse.Namespace(sim_robot=False, allow_motion=None)) is None
    with pytest.raises(ValueError, match="choose one"):
        start_for(None, argparse.Namespace(sim_robot=True, allow_motion="udp://127.0.0.1:9"))


def test_execute_tab_runs_stores_and_owns_and_compare_shows_on_robot_rows(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False, robot=get_robot(load_meshes=False)) as ds:
        gentle = _with_primitive(ds, seconds=0.6, amp=0.1)
        run_id = _with_primitive(ds, seconds=0.25, amp=0.4)
        # Compare: tracking and effort of each ghost's primitive on the simulated WAM
        html = ds.dash.panels["compare"].side_by_side_html([gentle, run_id], None)
        assert "on the robot" in html and "track RMS mrad" in html
        row = re.search(r"peak effort / limit</td><td>([0-9.]+)</td><td>([0-9.]+)</td>", html)
        assert row is not None, html
        assert float(row.group(2)) > float(row.group(1)) > 0  # the brisk stroke needs more torque
        other = dataclasses.replace(ds.store.primitive_for_run(gentle), joint_names=tuple(f"x{i}" for i in range(7)))
        assert "error" in on_robot_figures(other, ds.robot)
        # Execute: run on the in-process simulated WAM
        handle = start_for(ds.app, SIM)
        try:
            panel = ds.dash.panels["execute"]
            panel.primitive.value = f"#{run_id} lsdp"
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
            assert 0 < info.metrics["max"] < 0.5  # followed (the figure includes the state round trip: load-dependent)
            assert "done" in panel.status.content and "Stored as recording" in panel.status.content
            # playable like a demonstration: the robot plays what the arm did, the ghost what was commanded
            view = ds.dash
            view.select(out["recording_id"])
            assert wait_for(lambda: view._clip.recording_id == out["recording_id"], timeout_s=10)
            np.testing.assert_array_equal(view._clip.q, rec.q)
            np.testing.assert_array_equal(view._clip.q_ghost, info.q_cmd)
            assert "commanded" in view._clip.label
            # a closed tab stops the motion it started
            panel.run()
            panel.close()
            assert handle.controller.wait(30) and handle.controller.last["status"] == "stopped"
        finally:
            handle.close()


def test_browser_runs_a_primitive_and_sees_the_tracking_plot(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", per_client=True, load_builtin=False) as ds, chromium() as ctx:
        _with_primitive(ds)
        handle = start_for(ds.app, SIM)
        try:
            page = open_page(ctx, ds.url, timeout_s=120)
            page.get_by_role("tab", name="Execute").click()
            page.get_by_role("button", name="Run", exact=True).click()
            page.get_by_text("Stored as recording").wait_for(timeout=60_000)
            panel = ds.dash.panels["execute"]
            assert wait_for(lambda: panel.plots.points > 50, timeout_s=10)
            page.get_by_text("commanded vs measured").first.wait_for(timeout=10_000)
        finally:
            handle.close()
