"""The Compare tab's "on the robot" rows: tracking and effort of each ghost's primitive on the simulated WAM."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from app.execute.figures import on_robot_figures
from execute_helpers import short_primitive
from tests.ui_helpers import make_dashboard


def test_side_by_side_has_on_robot_rows(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        gentle = short_primitive(ds.robot, seconds=0.6, amp=0.1)
        brisk = short_primitive(ds.robot, seconds=0.25, amp=0.4)
        ids = []
        for prim in (gentle, brisk):
            rid = ds.store.create_run("lsdp", 1e-3, 1e-6, [], {"source": "upload"})
            ds.store.save_primitive(rid, prim)
            ids.append(rid)
        html = ds.dash.panels["compare"].side_by_side_html(ids, None)
        assert "on the robot" in html and "track RMS mrad" in html and "peak effort / limit" in html
        row = re.search(r"peak effort / limit</td><td>([0-9.]+)</td><td>([0-9.]+)</td>", html)
        assert row is not None, html
        assert float(row.group(2)) > float(row.group(1)) > 0  # the brisk stroke needs more torque
        other = dataclasses.replace(gentle, joint_names=tuple(f"x{i}" for i in range(7)))
        assert "error" in on_robot_figures(other, ds.robot)
