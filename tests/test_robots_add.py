"""Any arm first class: ``lsdp robot add`` on generated 6- and 7-joint arms (continuous and mimic
joints, STL meshes behind package://), the registry with LSDP_ROBOTS_DIR, the allowed-collision
matrix and its reasons, the collision check that never skips silently, per-robot scenes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from app.core import RidgeRBF
from app.export.acm import CollisionMatrix, collision_matrix, matrix_of
from app.export.check import check_export
from app.export.collision import check_trajectory
from app.export.obstacles import default_scene
from app.robots import available_robots, get_robot, load_robot
from app.robots.add import AddOptions, add_robot
from tests.robot_urdfs import fold, write_arm
from tests.test_cli import run_here


def _acm(robot, samples, home_given):  # the hook lsdp robot add passes
    return collision_matrix(robot, samples=samples, home_given=home_given).to_json(), []


@pytest.fixture(scope="module")
def arms(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    root = tmp_path_factory.mktemp("src")
    return {6: write_arm(root, 6, continuous=(5,)), 7: write_arm(root, 7, continuous=(6,), primitives=True)}


@pytest.fixture(scope="module")
def registry(tmp_path_factory: pytest.TempPathFactory, arms: dict[int, Path]) -> Path:
    reg = tmp_path_factory.mktemp("registry")
    for n, urdf in arms.items():
        add_robot(AddOptions(urdf=urdf, name=f"gen{n}", joints=[f"joint{i + 1}" for i in range(n)],
                             to=reg, samples=100), collision_matrix=_acm)
    return reg


@pytest.fixture()
def env(monkeypatch: pytest.MonkeyPatch, registry: Path) -> Path:
    monkeypatch.setenv("LSDP_ROBOTS_DIR", str(registry))
    return registry


@pytest.mark.parametrize("n", [6, 7])
def test_add_copies_meshes_and_writes_robot_json(registry: Path, n: int) -> None:
    folder = registry / f"gen{n}"
    meta = json.loads((folder / "robot.json").read_text())
    names = [f"joint{i + 1}" for i in range(n)]
    assert meta["joint_names"] == names and meta["default_mount"] == "base" and meta["urdf"] == {"base": f"gen{n}.urdf"}
    # limits from the URDF; the continuous joint has none; acceleration marked missing
    assert meta["lower"][:2] == [-3.1, -2.9] and meta["lower"][-1] is None and meta["upper"][-1] is None
    assert meta["velocity_limits"][1] == pytest.approx(2.1) and meta["effort_limits"][0] == 10.0
    assert meta["acceleration_limits"] == [None] * n and "missing" in meta["acceleration_limits_source"]
    assert meta["home"] == [0.0] * n and meta["home_source"] == "zeros clipped into the limits"
    assert meta["trace_frame"] == "hand" and meta["joint_types"][f"joint{n}"] == "continuous"
    # every mesh reference is rewritten to a copied file inside the folder
    tree = etree.parse(str(folder / f"gen{n}.urdf"))
    refs = [m.get("filename") for m in tree.getroot().iter("mesh")]
    assert refs and all(r.startswith("meshes/") and (folder / r).is_file() for r in refs)
    assert not any("package://" in r for r in refs)
    reasons = {(p["a"], p["b"]): p["reason"] for p in meta["collision_matrix"]}
    assert reasons[("finger_left", "finger_right")] == "always"  # their boxes overlap at every opening
    assert reasons[("link1", "link2")] == "adjacent" and "default" not in reasons.values()  # a guessed home


def test_added_robot_is_a_registry_robot_anywhere(env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert {"gen6", "gen7", "wam7"} <= set(available_robots())  # added to the built-in robots, not instead
    robot = get_robot("gen7")  # default mount honoured, visual meshes load from the copy
    assert robot.mount == "base" and robot.n_joints == 7 and robot.urdf.scene is not None
    assert np.isinf(robot.acceleration_limits).all() and robot.info["acceleration_missing"][0] == "joint1"
    assert np.isinf(robot.lower[6]) and robot.lower[0] == -3.1
    # the folder works wherever it is moved
    elsewhere = tmp_path / "moved"
    shutil.copytree(env / "gen6", elsewhere / "gen6")
    monkeypatch.setenv("LSDP_ROBOTS_DIR", str(elsewhere))
    assert get_robot("gen6").urdf_path.is_relative_to(elsewhere)
    assert "wam7" in available_robots() and "gen7" not in available_robots()
    with pytest.raises(ValueError, match=r"unknown robot 'gen7'.*available robots: gen6, wam7.*--robot none"):
        get_robot("gen7")
    import os

    monkeypatch.setenv("LSDP_ROBOTS_DIR", os.pathsep.join([str(elsewhere), str(env)]))  # several directories
    assert {"gen6", "gen7", "wam7"} <= set(available_robots())
    assert get_robot("gen6", load_meshes=False).urdf_path.is_relative_to(elsewhere)  # the first one listed wins


def test_joint_count_hints(arms: dict[int, Path]) -> None:
    adhoc = load_robot(arms[7], load_meshes=False)  # --urdf: 7 arm joints + the finger
    assert adhoc.n_joints == 8
    with pytest.raises(ValueError, match=r"m\.json has 7 joint column\(s\) but robot 'arm7' has 8 joints "
                                         r"\(joint1, .*finger_joint\); pick the URDF joints .* --joint-map"):
        adhoc.check_joint_count(7, "m.json")
    with pytest.raises(ValueError, match=r"robot 'wam7' has 7 joints .*--robot NAME \(available: .*wam7"):
        get_robot("wam7", load_meshes=False).check_joint_count(6, "m.json")


def test_add_refuses_without_losing_anything(arms: dict[int, Path], tmp_path: Path) -> None:
    reg = tmp_path / "reg"
    add_robot(AddOptions(urdf=arms[6], name="a6", to=reg, samples=20))
    before = (reg / "a6" / "robot.json").read_text()
    with pytest.raises(ValueError, match="exists; choose another --name or pass --force"):
        add_robot(AddOptions(urdf=arms[6], name="a6", to=reg))
    with pytest.raises(ValueError, match="joint-name mismatch.*'nope' \\(no such joint\\)"):
        add_robot(AddOptions(urdf=arms[6], name="a6", to=reg, joints=["joint1", "nope"], overwrite=True))
    with pytest.raises(ValueError, match="home must have 7 values"):
        add_robot(AddOptions(urdf=arms[6], name="a6", to=reg, home=[0.0] * 6, overwrite=True))
    broken = tmp_path / "src"
    urdf = write_arm(broken, 6, name="b6")
    (broken / "b6_description" / "meshes" / "collision" / "link3.stl").unlink()
    with pytest.raises(ValueError, match=r"1 mesh file\(s\) not found: 'package://b6_description/meshes/"
                                         r"collision/link3.stl' of link3 \(collision\)"):
        add_robot(AddOptions(urdf=urdf, name="a6", to=reg, overwrite=True))
    with pytest.raises(ValueError, match="robot name '../x'"):
        add_robot(AddOptions(urdf=arms[6], name="../x", to=reg))
    assert (reg / "a6" / "robot.json").read_text() == before  # untouched by every failed attempt
    assert sorted(p.name for p in reg.iterdir()) == ["a6"]  # no temporary folder left behind
    add_robot(AddOptions(urdf=arms[6], name="a6", to=reg, home=[0.1] * 7, acceleration_limits=9.0,
                         overwrite=True))
    meta = json.loads((reg / "a6" / "robot.json").read_text())
    assert meta["home"] == [0.1] * 7 and meta["acceleration_limits"] == [9.0] * 7 and "collision_matrix" not in meta


def test_default_pairs_need_a_given_home(tmp_path: Path) -> None:
    # joint2 can only be folded: zeros clipped into its limits put link3 against the base
    urdf = write_arm(tmp_path, 6, limits={1: (2.85, 2.9)}, gripper=False)
    guessed = load_robot(urdf, load_meshes=False)
    assert guessed.info["home_source"] != "given"
    assert matrix_of(guessed).reason("base_link", "link3") is None  # checked: the guess says nothing
    assert matrix_of(guessed).home_contacts == (("base_link", "link3"),)
    res = run_here("robot", "add", str(urdf), "--name", "folded", "--to", str(tmp_path / "reg"), "--samples", "20",
                   cwd=tmp_path)
    assert res.returncode == 0 and "guessed home (zeros clipped into the limits) base_link - link3 touch" in res.stderr
    report = check_trajectory(lambda tt: np.tile(guessed.home, (len(tt), 1)), 0.0, 1.0, guessed)
    assert {"link3", "base_link"} in [set(c.bodies) for c in report.contacts]  # reported, not skipped
    given = load_robot(urdf, load_meshes=False, home=guessed.home)
    matrix = matrix_of(given)
    assert matrix.reason("link3", "base_link") == "default"
    report = check_trajectory(lambda tt: np.tile(given.home, (len(tt), 1)), 0.0, 1.0, given)
    assert {"link3", "base_link"} not in [set(c.bodies) for c in report.contacts]  # (link3 hits the floor)
    assert any(p.bodies == ("base_link", "link3") and p.reason == "default" for p in report.skipped_pairs)
    assert any("(default: in contact in the home posture): base_link - link3" in s for s in report.skipped_lines())
    back = CollisionMatrix.from_json(matrix.to_json())
    assert back.skipped == matrix.skipped
    with pytest.raises(ValueError, match=r"collision_matrix\[0\]: reason 'sometimes' unknown"):
        CollisionMatrix.from_json([{"a": "x", "b": "y", "reason": "sometimes"}])


def _fold_primitive(n: int) -> object:
    t, q = fold(n)
    return RidgeRBF(n_features=12, lambda2=1e-8).fit(t, q, joint_names=[f"joint{i + 1}" for i in range(n)]).primitive_


@pytest.mark.parametrize("n", [6, 7])
def test_folded_movement_self_contacts_are_reported(env: Path, n: int) -> None:
    robot = get_robot(f"gen{n}", load_meshes=False)
    result = check_export(_fold_primitive(n), robot)
    bodies = {c.bodies for c in result.collisions[0].contacts}
    assert {("link3", "link1"), ("link6", "link4")} <= bodies and not result.ok
    text = "\n".join(result.lines())
    assert "pair(s) not checked (adjacent: kinematic neighbours): base_link - link1" in text
    assert "finger_left - finger_right" in text and "always" in text
    assert f"position (joint{n}), acceleration limit(s) NOT CHECKED: the robot has none" in text  # continuous
    assert "limits PASS" in text
    # the scene: a floor at the base and the mount plate, no table
    scene = default_scene(robot)
    assert scene.table is None and scene.workspace.lower[2] == pytest.approx(-0.03)


def test_scene_file_and_wam_scenes(env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert default_scene(get_robot("wam7", "lab", load_meshes=False)).table is not None
    assert default_scene(get_robot("wam7", "upright", load_meshes=False)).table is None  # lab scene: lab mount only
    reg = tmp_path / "reg"
    shutil.copytree(env / "gen6", reg / "gen6")
    meta = json.loads((reg / "gen6" / "robot.json").read_text())
    meta["scenes"] = {"base": "scene.json"}
    (reg / "gen6" / "robot.json").write_text(json.dumps(meta))
    (reg / "gen6" / "scene.json").write_text(json.dumps({"obstacles": [
        {"name": "fixture", "shape": "box", "size": [0.2, 0.2, 0.2], "xyz": [0.6, 0, 0.1]}]}))
    monkeypatch.setenv("LSDP_ROBOTS_DIR", str(reg))
    scene = default_scene(get_robot("gen6", load_meshes=False))
    assert [o.name for o in scene.obstacles] == ["fixture"] and scene.table is None


def test_cli_robot_add_list_show_and_export(arms: dict[int, Path], tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    reg = tmp_path / "reg"
    monkeypatch.setenv("LSDP_ROBOTS_DIR", str(reg))
    res = run_here("robot", "add", str(arms[6]), "--name", "six", "--to", str(reg), "--samples", "50",
                   "--joints", ",".join(f"joint{i + 1}" for i in range(6)), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "added robot six" in res.stdout and "always: finger_left - finger_right" in res.stdout
    assert "acceleration limits missing" in res.stderr and "zeros clipped" in res.stderr
    res = run_here("robot", "list", cwd=tmp_path)
    assert res.returncode == 0 and "six: 6 joints, mounts base (default base)" in res.stdout and "wam7" in res.stdout
    res = run_here("robot", "show", "six", cwd=tmp_path)
    assert res.returncode == 0 and "joint6" in res.stdout and "adjacent:" in res.stdout
    res = run_here("robot", "show", "seven", cwd=tmp_path)
    assert res.returncode == 1 and "available robots: six, wam7" in res.stderr
    res = run_here("robot", "add", str(tmp_path / "none.urdf"), "--name", "x", "--to", str(reg), cwd=tmp_path)
    assert res.returncode == 1 and "URDF file not found" in res.stderr
    model = tmp_path / "fold.json"
    model.write_text(_fold_primitive(6).to_json())  # type: ignore[attr-defined]
    res = run_here("export", str(model), "--robot", "six", cwd=tmp_path)
    assert res.returncode == 1 and "link3 hits link1" in res.stdout and "robot six (base)" in res.stdout
    assert "not checked (adjacent" in res.stdout


def test_export_fails_when_the_check_cannot_run(arms: dict[int, Path], tmp_path: Path) -> None:
    urdf = write_arm(tmp_path, 6, name="bare", collision=False)
    model = tmp_path / "m.json"
    model.write_text(_fold_primitive(6).to_json())  # type: ignore[attr-defined]
    out = tmp_path / "out.json"
    joints = ",".join(f"joint{i + 1}" for i in range(6))
    res = run_here("export", str(model), "--urdf", str(urdf), "--joint-map", joints, "-o", str(out), "--force",
                   cwd=tmp_path)
    assert res.returncode == 1 and "collision check cannot run" in res.stderr and "--no-collision" in res.stderr
    assert not out.exists()
    res = run_here("export", str(model), "--urdf", str(urdf), "--joint-map", joints, "-o", str(out),
                   "--no-collision", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    notes = json.loads(out.read_text())["notes"]
    assert any("collisions not checked (--no-collision)" in x for x in notes)
    assert any("no acceleration limit" in x for x in notes)


def test_export_tab_lists_left_out_pairs_and_fails_a_check_that_cannot_run(env: Path, tmp_path: Path) -> None:
    from app.ui.export.check import ExportNeedsConfirmation, check_primitive, collision_html, export_model

    prim = _fold_primitive(6)
    report = check_primitive(prim, get_robot("gen6", load_meshes=False), default_scene(get_robot("gen6")))
    text = collision_html(report)
    assert "COLLISION" in text and "body pair(s) not checked" in text and "finger_left" in text
    assert "always (in contact in 100% of 100 sampled postures)" in text and "adjacent" in text
    bare = load_robot(write_arm(tmp_path, 6, name="bare", collision=False), [f"joint{i + 1}" for i in range(6)],
                      load_meshes=False)
    slow = check_primitive(prim, get_robot("gen6", load_meshes=False), collisions=False)
    assert "within position and velocity limits" in slow.summary()
    assert "(position (joint6), acceleration: no limit, not checked)" in slow.summary()
    report = check_primitive(prim, bare)
    assert report.limits_ok and not report.ok and "no <collision> geometry" in report.collision_error
    assert "CANNOT BE CHECKED" in collision_html(report) and "cannot run" in report.summary()
    with pytest.raises(ExportNeedsConfirmation):
        export_model(prim, bare, report=report)


def test_serve_takes_robot(env: Path) -> None:
    from app.ui.server import build_parser, make_robot

    args = build_parser().parse_args(["--robot", "gen7"])
    robot = make_robot(args.urdf, args.joint_map, args.mount, args.robot)
    assert robot.name == "gen7" and robot.mount == "base" and robot.end_effector == "end effector"
    assert "gen7" in build_parser().format_help()  # --robot's help lists the robots found
    with pytest.raises(ValueError, match="unknown robot 'nope'.*available robots: gen6, gen7, wam7"):
        make_robot(None, None, None, "nope")


def test_train_hint_names_the_robot_and_the_ways_out(tmp_path: Path) -> None:
    t = np.arange(200) / 100.0
    np.savetxt(tmp_path / "six.csv", np.column_stack([t, np.sin(np.outer(t, np.arange(1, 7)))]), delimiter=",",
               header="t,a,b,c,d,e,f", comments="")
    res = run_here("train", "six.csv", "--method", "ridge", "-o", "m.json", cwd=tmp_path)
    assert res.returncode == 1
    assert "expected 7 for robot wam7 (j1_base_yaw, " in res.stderr and "--robot none" in res.stderr
    assert "--robot NAME (available: " in res.stderr and "lsdp robot add" in res.stderr
    res = run_here("train", "six.csv", "--method", "ridge", "-o", "m.json", "--robot", "none", cwd=tmp_path)
    assert res.returncode == 0, res.stderr


def test_demo_data_for_another_robot_stays_inside_its_limits(env: Path, tmp_path: Path) -> None:
    from app.data.formats import read_recording

    res = run_here("demo-data", "s.csv", "--robot", "gen7", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    robot = get_robot("gen7", load_meshes=False)
    rec = read_recording(tmp_path / "s.csv", joint_names=robot.joint_names)
    assert rec.joint_names == robot.joint_names and rec.duration > 10
    assert robot.within_limits(rec.q).all()
    qd = np.abs(np.gradient(rec.q, rec.t, axis=0))
    assert (qd <= robot.velocity_limits).all() and (qd.max(axis=0) > 0.01).sum() >= 6  # moves, within limits
    res = run_here("segment", "s.csv", "-d", "6", "-o", "demos", "--robot", "gen7", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert len(list((tmp_path / "demos").iterdir())) == 6
