"""Uploads on any robot: the dashboard's joint map (remembered per robot), joints the robot lacks
dropped with a note, continuous joints unwrapped, hints that name the robot; no WAM session on
another arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.robots import load_robot
from app.ui.common.uploads import JointMapMemory, UploadError, parse_upload, upload_joint_map
from tests.bag_helpers import write_joint_bag
from tests.robot_urdfs import write_arm
from tests.test_ui_server import csv_bytes
from tests.ui_helpers import make_dashboard

LIMIT = 10_000_000


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory):
    urdf = write_arm(tmp_path_factory.mktemp("arm"), 6, continuous=(5,))
    return load_robot(urdf, [f"joint{i + 1}" for i in range(6)], load_meshes=False)


def _move(n: int = 400, joints: int = 6) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / 200.0
    return t, np.column_stack([0.3 * np.sin(t * (j + 1)) for j in range(joints)])


def test_csv_upload_with_a_joint_map_and_a_gripper_column(arm) -> None:
    t, q = _move()
    names = ("A", "B", "C", "D", "E", "F")
    data = csv_bytes(t, np.column_stack([q[:, ::-1], np.zeros(len(t))]), (*names[::-1], "gripper"))
    mapping = upload_joint_map(", ".join(f"{a}=joint{i + 1}" for i, a in enumerate(names)))
    rec = parse_upload("teach.csv", data, arm, limit_bytes=LIMIT, joint_map=mapping)
    assert rec.joint_names == arm.joint_names
    np.testing.assert_allclose(rec.q, q, atol=1e-7)  # reordered by name into the robot's order
    assert any("dropped joint(s) gripper: not joints of robot arm6" in n for n in rec.notes)
    with pytest.raises(UploadError, match=r"7 joint columns \(F, E, D, C, B, A, gripper\), expected 6\. Robot "
                                             r"'arm6' has the joints joint1, .*Joint map field"):
        parse_upload("teach.csv", data, arm, limit_bytes=LIMIT)  # without the map: a hint, not a dead end
    with pytest.raises(UploadError, match="the joint map names 'Z', not columns of the file"):
        parse_upload("teach.csv", data, arm, limit_bytes=LIMIT, joint_map={"Z": "joint1"})
    with pytest.raises(UploadError, match="expected 'file_name=robot_joint, ...' pairs"):
        upload_joint_map("joint1,joint2")


def test_bag_upload_maps_names_and_unwraps_the_continuous_joint(arm, tmp_path: Path) -> None:
    t, q = _move()
    winding = np.linspace(0.0, 5 * 2 * np.pi, len(t))
    q[:, 5] = np.angle(np.exp(1j * winding))
    bag_names = [f"arm/j{i + 1}" for i in range(6)] + ["finger"]
    path = write_joint_bag(tmp_path / "b", 1_766_000_000.0 + t, np.column_stack([q, np.zeros(len(t))]),
                           bag_names, kind="bare-mcap")
    mapping = {f"arm/j{i + 1}": f"joint{i + 1}" for i in range(6)}
    rec = parse_upload("session.mcap", path.read_bytes(), arm, limit_bytes=LIMIT, joint_map=mapping)
    assert rec.t[0] == 0.0 and rec.time_origin_ns // 10**9 == 1_766_000_000
    np.testing.assert_allclose(rec.q[:, 5], winding, atol=1e-9)  # five turns, kept
    assert any("dropped joint(s) finger" in n for n in rec.notes)
    assert any("unwrapped continuous joint(s) joint6" in n for n in rec.notes)


def test_dashboard_remembers_the_joint_map_per_robot(arm, tmp_path: Path) -> None:
    t, q = _move()
    data = csv_bytes(t, np.column_stack([q, np.zeros(len(t))]), (*(f"m{i}" for i in range(6)), "gripper"))
    text = ", ".join(f"m{i}=joint{i + 1}" for i in range(6))
    memory = JointMapMemory(tmp_path / "upload_joint_maps.json")
    memory.set("arm6", "m0=joint1")  # what an earlier session used for this robot
    memory.set("wam7", "x=j1_base_yaw")
    with make_dashboard(tmp_path / "s.sqlite", robot=arm) as ds:
        panel = ds.dash.recordings
        assert panel.joint_map.value == "m0=joint1"  # remembered for this robot, not the WAM's
        assert ds.store.list_recordings() == []  # no WAM session on another arm, but how to bring data
        assert "No recording yet for **arm6** (6 joints: `joint1`" in panel.info.content
        assert "Upload recording" in panel.info.content and "lsdp serve --listen" in panel.info.content
        panel.joint_map.value = ""
        assert panel.handle_upload("a.csv", data) is None  # 7 columns of unknown names: refused ...
        assert "Joint map" in ds.dash.messages[-1][1]  # ... with the way out
        panel.joint_map.value = text
        assert panel.handle_upload("a.csv", data) is not None
    assert memory.get("arm6") == text and memory.get("wam7") == "x=j1_base_yaw"
    (tmp_path / "upload_joint_maps.json").write_text("{broken")
    assert memory.get("arm6") == ""  # a damaged file remembers nothing, and does not break uploads
