"""What the CLI says (issue 24, item 13): help texts that read as meant, a joint-count
message naming the joint without a column, one limit-check grid for the dashboard and
``lsdp export``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.core import RidgeRBF
from app.data.formats import WAM_JOINT_NAMES
from test_cli import assert_user_error, run_here


@pytest.mark.parametrize("command", [("demo-data",)])
def test_demo_data_help_prints_the_format_as_written(command: tuple[str, ...], tmp_path: Path) -> None:
    res = run_here(*command, "--help", cwd=tmp_path)
    assert res.returncode == 0
    text = " ".join(res.stdout.split())
    assert "%.4e" in text and "%%" not in text


@pytest.mark.parametrize("command", [("train",), ("compare",), ("sweep",), ("policy", "fit")])
def test_file_help_names_every_format_the_readers_take(command: tuple[str, ...], tmp_path: Path) -> None:
    res = run_here(*command, "--help", cwd=tmp_path)
    text = " ".join(res.stdout.split())
    for fmt in (".txt", ".csv", ".npz", "ROS bags", ".bag", ".mcap", ".db3"):
        assert fmt in text, (command, fmt)


def _write_csv(path: Path, names: list[str], n: int = 120) -> Path:
    t = 0.002 * np.arange(n)
    rows = "".join(f"{x:.4f}," + ",".join(f"{np.sin(x + k):.5f}" for k in range(len(names))) + "\n" for x in t)
    path.write_text("t," + ",".join(names) + "\n" + rows)
    return path


def test_a_missing_joint_column_is_named(tmp_path: Path) -> None:
    names = [n for n in WAM_JOINT_NAMES if n != "j4_elbow"]
    f = _write_csv(tmp_path / "six.csv", names)
    assert_user_error(run_here("compare", str(f), cwd=tmp_path), "6 joint columns", "no column for joint j4_elbow")
    renamed = _write_csv(tmp_path / "odd.csv", names[:3] + ["extra"] + names[3:5])
    assert_user_error(run_here("compare", str(renamed), cwd=tmp_path),
                      "no column for joints j4_elbow, j7_wrist_twist", "column extra not a joint")


def test_positional_columns_name_the_joints_past_the_last_column(tmp_path: Path) -> None:
    for n, expect in ((5, "no column for joints j6_wrist_pitch, j7_wrist_twist"), (9, "2 column(s) more")):
        f = tmp_path / f"sl{n}.txt"
        np.savetxt(f, np.column_stack([0.002 * np.arange(100), np.random.default_rng(n).uniform(-1, 1, (100, n))]))
        assert_user_error(run_here("compare", str(f), cwd=tmp_path), expect, "columns are taken in order")
    g = tmp_path / "generic.csv"                        # generic names: by position too
    _write_csv(g, [f"q{i + 1}" for i in range(6)])
    assert_user_error(run_here("compare", str(g), cwd=tmp_path), "no column for joint j7_wrist_twist")


@pytest.mark.parametrize("duration", [0.998, 0.1, 3.3337])
def test_the_dashboard_and_lsdp_export_check_limits_on_the_same_grid(duration: float, tmp_path: Path) -> None:
    from app.core.evaluate.joint_limits import CHECK_RATE_HZ, check_times
    from app.export.check import check_export
    from app.robots import get_robot
    from app.ui.export.check import check_primitive

    t = np.linspace(0.0, duration, 60)
    q = 0.1 * np.column_stack([np.sin(t + k) for k in range(7)])
    prim = RidgeRBF(n_features=5, joint_names=WAM_JOINT_NAMES).fit(t, q).primitive_
    robot = get_robot("wam7", load_meshes=False)
    ui = check_primitive(prim, robot, collisions=False).n_samples
    cli = check_export(prim, robot, collisions=False).limits[0].n_samples
    grid = check_times(prim.t_start, prim.t_end)
    assert ui == cli == grid.size
    assert grid.size == int(np.ceil(round((prim.t_end - prim.t_start) * CHECK_RATE_HZ, 9))) + 1
    assert np.diff(grid).max() <= 1.0 / CHECK_RATE_HZ + 1e-12   # at least every millisecond
    model = tmp_path / "m.json"
    model.write_text(prim.to_json())
    res = run_here("export", str(model), "--robot", "wam7", "--no-collision", "-o", str(tmp_path / "o.json"),
                   "--force", cwd=tmp_path)
    assert f"at {ui} samples" in res.stdout, (res.stdout, res.stderr)


def test_a_movement_with_non_finite_values_is_not_collision_checked(tmp_path: Path) -> None:
    """(The limit check fails it; the collision check's speed-based grid would take 400 000 poses.)"""
    import json

    from app.core import Primitive
    from app.export.check import check_export
    from app.robots import get_robot

    doc = json.loads(RidgeRBF(n_features=3).fit(np.linspace(0, 1, 50), np.zeros((50, 7)) + 0.1).primitive_.to_json())
    doc["widths"] = [[1e-300] * 3] * 7
    doc["theta"] = [[0.01] * 7] * 3
    result = check_export(Primitive.from_json(json.dumps(doc)), get_robot("wam7", load_meshes=False))
    assert not result.ok and "non-finite" in result.collision_skipped and result.collisions == []
    assert any(v.side == "non-finite" for v in result.limits[0].violations)
