"""Robot models: the WAM URDFs against the FK test vectors, limits, registry, bad URDFs, table."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from app.robots import Robot, Table, available_robots, get_robot, load_robot, parse_joint_map
from app.robots.registry import ROBOTS_DIR

WAM_DIR = ROBOTS_DIR / "wam7"
NAMES = (
    "j1_base_yaw",
    "j2_shoulder_pitch",
    "j3_upper_arm_twist",
    "j4_elbow",
    "j5_wrist_yaw",
    "j6_wrist_pitch",
    "j7_wrist_twist",
)
SL_NAMES = ("SFE", "SAA", "HR", "EB", "WR", "WFE", "WAA")
# Barrett WAM manual D1001 Table 6, restated in barrett-wam.md §2
MANUAL_LOWER = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0]
MANUAL_UPPER = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0]
# test-vector point -> link of our URDF
POINT_LINKS = {
    "shoulder": "link1",
    "elbow": "link4",
    "wrist": "link7",
    "tool_plate": "tool_plate",
    "eff": "eff",
    "ball_holder": "holder",
}


@pytest.fixture(scope="module")
def vectors(facts_dir: Path) -> dict:
    return json.loads((facts_dir / "wam-fk-test-vectors.json").read_text())


@pytest.fixture(scope="module")
def lab() -> Robot:
    return get_robot("wam7", mount="lab")


@pytest.fixture(scope="module")
def upright() -> Robot:
    return get_robot("wam7", mount="upright", load_meshes=False)


def _plain_urdf(path: Path) -> yourdfpy.URDF:
    """Load with plain yourdfpy, as any viewer would."""
    return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True)


# --------------------------------------------------------------- test vectors
def test_vectors_file_structure(vectors: dict) -> None:
    assert len(vectors["configs"]) >= 10
    assert vectors["tolerance"] == {"position_m": 1e-4, "rotation_entry": 1e-4, "note": vectors["tolerance"]["note"]}
    for cfg in vectors["configs"]:
        assert len(cfg["q"]) == 7
        assert set(cfg["sl_world"]) >= set(POINT_LINKS) | {"eff_R_rows", "racket_normal"}
        assert set(cfg["barrett_mount"]) >= set(POINT_LINKS) - {"shoulder"}


def test_lab_urdf_reproduces_sl_world_vectors(vectors: dict) -> None:
    """yourdfpy on wam7_lab.urdf == SL kinematics: every point, R_eff and the racket normal."""
    tol_p = vectors["tolerance"]["position_m"]
    tol_r = vectors["tolerance"]["rotation_entry"]
    urdf = _plain_urdf(WAM_DIR / "wam7_lab.urdf")
    assert urdf.actuated_joint_names == list(NAMES)
    for cfg in vectors["configs"]:
        urdf.update_cfg(np.array(cfg["q"]))
        ref = cfg["sl_world"]
        for point, link in POINT_LINKS.items():
            got = urdf.get_transform(link)[:3, 3]
            np.testing.assert_allclose(got, ref[point], atol=tol_p, rtol=0, err_msg=f"{cfg['name']} {point}")
        np.testing.assert_allclose(urdf.get_transform("eff")[:3, :3], ref["eff_R_rows"], atol=tol_r, rtol=0,
                                   err_msg=f"{cfg['name']} eff rotation")
        np.testing.assert_allclose(urdf.get_transform("racket")[:3, 2], ref["racket_normal"], atol=tol_r, rtol=0,
                                   err_msg=f"{cfg['name']} racket normal")
        # racket frame convention: x = eff x, y = -eff z, z = eff y
        r_eff = np.asarray(ref["eff_R_rows"])
        r_racket = urdf.get_transform("racket")[:3, :3]
        np.testing.assert_allclose(r_racket, r_eff @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]), atol=tol_r)


def test_upright_urdf_reproduces_barrett_mount_vectors(vectors: dict) -> None:
    """wam7_upright.urdf == the vectors in the upright Barrett mount frame (positions and rotations)."""
    tol_p = vectors["tolerance"]["position_m"]
    tol_r = vectors["tolerance"]["rotation_entry"]
    r_mount = np.asarray(vectors["frames"]["mount_to_sl_world"]["R"], dtype=float)
    urdf = _plain_urdf(WAM_DIR / "wam7_upright.urdf")
    for cfg in vectors["configs"]:
        urdf.update_cfg(np.array(cfg["q"]))
        ref = cfg["barrett_mount"]
        for point, link in POINT_LINKS.items():
            if point not in ref:
                continue
            got = urdf.get_transform(link)[:3, 3]
            np.testing.assert_allclose(got, ref[point], atol=tol_p, rtol=0, err_msg=f"{cfg['name']} {point}")
        np.testing.assert_allclose(urdf.get_transform("link1")[:3, 3], [0, 0, 0.346], atol=tol_p)
        # rotations: the SL-world ones brought into the mount frame, R_mount^T R_sl
        r_eff = r_mount.T @ np.asarray(cfg["sl_world"]["eff_R_rows"])
        np.testing.assert_allclose(urdf.get_transform("eff")[:3, :3], r_eff, atol=tol_r, rtol=0,
                                   err_msg=f"{cfg['name']} eff rotation (upright)")
        normal = r_mount.T @ np.asarray(cfg["sl_world"]["racket_normal"])
        np.testing.assert_allclose(urdf.get_transform("racket")[:3, 2], normal, atol=tol_r, rtol=0)


@pytest.mark.parametrize("mount,key", [("lab", "sl_world"), ("upright", "barrett_mount")])
def test_fk_path_reproduces_vectors(vectors: dict, mount: str, key: str) -> None:
    """The vectorised path (all configs in one call) matches the vectors too."""
    robot = get_robot("wam7", mount=mount, load_meshes=False)
    q = np.array([c["q"] for c in vectors["configs"]])
    for point, link in POINT_LINKS.items():
        rows = [i for i, c in enumerate(vectors["configs"]) if point in c[key]]
        if not rows:
            continue
        ref = np.array([vectors["configs"][i][key][point] for i in rows])
        np.testing.assert_allclose(robot.fk_path(q[rows], frame=link), ref, atol=1e-4, rtol=0, err_msg=point)
    if key == "sl_world":
        rot = robot.fk_transforms(q, "eff")[:, :3, :3]
        np.testing.assert_allclose(rot, [c[key]["eff_R_rows"] for c in vectors["configs"]], atol=1e-4, rtol=0)


def test_mounts_differ_by_the_sl_rotation(vectors: dict, lab: Robot, upright: Robot) -> None:
    r_mount = np.asarray(vectors["frames"]["mount_to_sl_world"]["R"], dtype=float)
    q = np.random.default_rng(1).uniform(lab.lower, lab.upper, (50, 7))
    np.testing.assert_allclose(lab.fk_path(q), upright.fk_path(q) @ r_mount.T, atol=1e-12)
    # the arm hangs in the lab: the shoulder is 0.346 below the mount
    np.testing.assert_allclose(lab.fk_path(lab.home, "shoulder"), [0, 0, -0.346], atol=1e-12)


# -------------------------------------------------------------- limits, names
def test_joint_limits_equal_the_manual(lab: Robot, upright: Robot) -> None:
    for robot in (lab, upright):
        np.testing.assert_array_equal(robot.lower, MANUAL_LOWER)
        np.testing.assert_array_equal(robot.upper, MANUAL_UPPER)
        joints = {j.name: j for j in robot.urdf.robot.joints}
        for name, lo, hi in zip(NAMES, MANUAL_LOWER, MANUAL_UPPER, strict=True):
            assert (joints[name].limit.lower, joints[name].limit.upper) == (lo, hi)
    assert "Table 6" in lab.info["limits_source"]
    # the lab's tighter J7 (+-2.2) and wider J5 (-4.8 .. 1.3) are kept as metadata
    assert lab.info["lab_limits"]["upper"][6] == 2.2
    assert lab.info["lab_limits"]["lower"][4] == -4.8


def test_wam_metadata(lab: Robot) -> None:
    assert lab.name == "wam7" and lab.mount == "lab"
    assert lab.joint_names == NAMES and lab.urdf_joint_names == NAMES
    np.testing.assert_array_equal(lab.home, [1.0, -0.2, -0.1, 1.8, -1.57, 0.1, 0.3])  # lab "right" rest
    np.testing.assert_array_equal(lab.velocity_limits, np.full(7, 10.0))
    np.testing.assert_array_equal(lab.acceleration_limits, np.full(7, 200.0))
    assert lab.trace_frame == "racket"
    assert lab.resolve_frame() == "racket"
    assert lab.resolve_frame("holder") == "holder"
    assert lab.urdf_path.name == "wam7_lab.urdf"
    assert isinstance(lab.urdf, yourdfpy.URDF)
    assert lab.urdf.scene is not None and len(lab.urdf.scene.geometry) > 10
    assert "wam7" in available_robots()
    assert lab.within_limits(lab.home).all()
    assert not lab.within_limits(lab.postures["barrett_home"]).all()  # J4 3.14 > 3.1


def test_sl_aliases_and_column_order(lab: Robot) -> None:
    for i, (name, sl) in enumerate(zip(NAMES, SL_NAMES, strict=True)):
        assert lab.joint_index(name) == i
        assert lab.joint_index(sl) == i
        assert lab.joint_index(f"J{i + 1}") == i
    order = lab.column_order(["WAA", "SFE", "SAA", "HR", "EB", "WR", "WFE"])
    q = np.arange(7.0)[None, :]
    shuffled = q[:, [6, 0, 1, 2, 3, 4, 5]]
    np.testing.assert_array_equal(shuffled[:, order], q)
    with pytest.raises(ValueError, match="no joint 'elbow'"):
        lab.column_order(["SFE", "SAA", "HR", "elbow", "WR", "WFE", "WAA"], source="demo.csv")
    with pytest.raises(ValueError, match="same joint twice"):
        lab.column_order(["SFE", "SFE", "HR", "EB", "WR", "WFE", "WAA"])


def test_check_joint_count(lab: Robot) -> None:
    lab.check_joint_count(7)
    with pytest.raises(ValueError, match=r"serve\.csv has 6 joint column\(s\) but robot 'wam7' has 7 joints"):
        lab.check_joint_count(6, "serve.csv")
    with pytest.raises(ValueError, match=r"shape \(N, 7\)"):
        lab.fk_path(np.zeros((5, 6)))
    with pytest.raises(ValueError, match="NaN"):
        lab.fk_path(np.full((2, 7), np.nan))


def test_get_robot_errors() -> None:
    with pytest.raises(ValueError, match="unknown robot 'ur5'.*wam7"):
        get_robot("ur5")
    with pytest.raises(ValueError, match="no mount 'ceiling'"):
        get_robot("wam7", mount="ceiling")
    assert get_robot("wam7", mount="sl", load_meshes=False).mount == "lab"


# ------------------------------------------------------------------- fk_path
def test_fk_path_equals_per_sample_yourdfpy(lab: Robot) -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(lab.lower, lab.upper, (40, 7))
    for frame in ("racket", "holder", "tool_plate", "link4", "base", "world"):
        path = lab.fk_path(q, frame)
        tfs = lab.fk_transforms(q, frame)
        assert path.shape == (40, 3) and tfs.shape == (40, 4, 4)
        for i in range(len(q)):
            lab.urdf.update_cfg(lab.urdf_cfg(q[i]))
            ref = lab.urdf.get_transform(frame)
            np.testing.assert_allclose(tfs[i], ref, atol=1e-12)
    assert lab.fk_path(q[0]).shape == (3,)
    np.testing.assert_allclose(lab.fk_path(q[0]), lab.fk_path(q[:1])[0])
    assert lab.fk_path(np.zeros((0, 7))).shape == (0, 3)
    lab.urdf.update_cfg(lab.urdf_cfg(lab.home))


def test_fk_path_on_a_real_serve(serves: list, lab: Robot) -> None:
    """The racket swings beside the robot, between the mount and below the table top."""
    _, q = serves[0]
    path = lab.fk_path(q)
    assert path.shape == (q.shape[0], 3)
    assert np.all(path[:, 2] < 0) and np.all(np.linalg.norm(path, axis=1) < 1.5)
    assert lab.within_limits(q).all()


# ----------------------------------------------------------- any URDF / map
GENERIC = """<?xml version="1.0"?>
<robot name="toy">
  <link name="root"/>
  <link name="a"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <link name="b"/>
  <link name="c"/>
  <link name="finger"/>
  <link name="tip"/>
  <joint name="shoulder_pan" type="revolute">
    <parent link="root"/><child link="a"/><origin xyz="0 0 0.2" rpy="0.1 0.2 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="2.5"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="a"/><child link="b"/><origin xyz="0.3 0 0" rpy="0 1.0 0"/>
    <axis xyz="1 1 0"/><limit lower="0" upper="0.5" effort="1" velocity="0.4"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="b"/><child link="c"/><origin xyz="0 0.1 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="finger_joint" type="revolute">
    <parent link="c"/><child link="finger"/><origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/><mimic joint="wrist" multiplier="-0.5" offset="0.1"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="finger"/><child link="tip"/><origin xyz="0 0 0.07" rpy="0.3 0 0"/>
  </joint>
</robot>
"""


def test_load_robot_any_urdf_with_joint_map(tmp_path: Path) -> None:
    path = tmp_path / "toy.urdf"
    path.write_text(GENERIC)
    robot = load_robot(path, joint_map={"q_wrist": "wrist", "q_pan": "shoulder_pan", "q_slide": "slide"})
    assert robot.name == "toy"
    assert robot.joint_names == ("q_wrist", "q_pan", "q_slide")
    assert robot.urdf_joint_names == ("wrist", "shoulder_pan", "slide")
    np.testing.assert_array_equal(robot.lower, [-np.inf, -1, 0])
    np.testing.assert_array_equal(robot.upper, [np.inf, 1, 0.5])
    np.testing.assert_array_equal(robot.velocity_limits, [np.inf, 2.5, 0.4])
    assert np.all(np.isinf(robot.acceleration_limits))
    assert robot.trace_frame == "tip"
    np.testing.assert_array_equal(robot.home, [0, 0, 0])
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(-3, 3, 25), rng.uniform(-1, 1, 25), rng.uniform(0, 0.5, 25)])
    tfs = robot.fk_transforms(q)
    for i in range(len(q)):
        robot.urdf.update_cfg(robot.urdf_cfg(q[i]))
        np.testing.assert_allclose(tfs[i], robot.urdf.get_transform("tip"), atol=1e-12)
    # a list map keeps the URDF names; no map = all actuated joints in file order
    assert load_robot(path, ["slide", "wrist"]).joint_names == ("slide", "wrist")
    assert load_robot(path).joint_names == ("shoulder_pan", "slide", "wrist")
    custom = load_robot(path, "a=shoulder_pan,b=slide,c=wrist", velocity_limits=3.0, acceleration_limits=[1, 2, 3],
                        trace_frame="b", home=[0.5, 0.1, 0.0])
    assert custom.joint_names == ("a", "b", "c") and custom.trace_frame == "b"
    np.testing.assert_array_equal(custom.velocity_limits, [3, 3, 3])
    np.testing.assert_array_equal(custom.home, [0.5, 0.1, 0.0])
    with pytest.raises(ValueError, match="home must have 3 values"):
        load_robot(path, home=[0, 0])


def test_parse_joint_map(tmp_path: Path) -> None:
    assert parse_joint_map("SFE=j1, SAA=j2") == {"SFE": "j1", "SAA": "j2"}
    assert parse_joint_map("j1,j2") == ["j1", "j2"]
    assert parse_joint_map(None) is None
    f = tmp_path / "map.json"
    f.write_text(json.dumps({"x": "j1"}))
    assert parse_joint_map(str(f)) == {"x": "j1"}
    with pytest.raises(ValueError, match="mix"):
        parse_joint_map("a=b,c")
    with pytest.raises(ValueError, match="empty"):
        parse_joint_map(" , ")


# ---------------------------------------------------------------- bad URDFs
def test_bad_urdf_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.urdf"
    with pytest.raises(ValueError, match=r"nope\.urdf: URDF file not found"):
        load_robot(missing)


def test_bad_urdf_broken_xml(tmp_path: Path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text(GENERIC.replace("</robot>", "").replace('<link name="b"/>', '<link name="b">'))
    with pytest.raises(ValueError, match=r"broken\.urdf: broken URDF, not well-formed XML \(line \d+"):
        load_robot(path)
    path.write_text("<html><body/></html>")
    with pytest.raises(ValueError, match=r"broken\.urdf: not a URDF, the root element is <html>"):
        load_robot(path)


def test_bad_urdf_missing_mesh(tmp_path: Path) -> None:
    path = tmp_path / "meshy.urdf"
    path.write_text(GENERIC.replace('<box size="0.1 0.1 0.1"/>', '<mesh filename="package://toy/meshes/a.stl"/>'))
    with pytest.raises(ValueError, match=r"meshy\.urdf: bad URDF: link 'a' visual mesh 'package://toy/meshes/a\.stl' not found"):
        load_robot(path)
    # kinematics-only loading does not need the meshes
    assert load_robot(path, load_meshes=False).n_joints == 3
    # with the mesh present (package:// resolved up the tree) it loads
    (tmp_path / "meshes").mkdir()
    import trimesh

    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "meshes" / "a.stl")
    robot = load_robot(path)
    assert any("a" in name for name in robot.urdf.scene.geometry)


def test_bad_urdf_joint_name_mismatch(tmp_path: Path) -> None:
    # the WAM metadata against a URDF whose J4 was renamed
    path = tmp_path / "wam7_renamed.urdf"
    path.write_text((WAM_DIR / "wam7_lab.urdf").read_text().replace('name="j4_elbow"', 'name="elbow_joint"'))
    with pytest.raises(ValueError, match=r"wam7_renamed\.urdf: joint-name mismatch: the joint map names 'j4_elbow' \(no such joint\)"):
        load_robot(path, joint_map=list(NAMES))
    toy = tmp_path / "toy.urdf"
    toy.write_text(GENERIC)
    with pytest.raises(ValueError, match=r"'tip_joint' \(a fixed joint\).*actuated joints are: shoulder_pan, slide, wrist"):
        load_robot(toy, joint_map={"a": "shoulder_pan", "b": "tip_joint"})
    with pytest.raises(ValueError, match="more than once"):
        load_robot(toy, joint_map=["slide", "slide"])


def test_bad_urdf_structure(tmp_path: Path) -> None:
    path = tmp_path / "orphan.urdf"
    path.write_text(GENERIC.replace('<child link="b"/>', '<child link="bee"/>'))
    with pytest.raises(ValueError, match=r"orphan\.urdf: bad URDF: joint 'slide' names child link 'bee', which is not defined"):
        load_robot(path)
    path.write_text(GENERIC)
    with pytest.raises(ValueError, match="trace_frame names link 'racket'"):
        load_robot(path, trace_frame="racket")


def test_copied_wam_urdf_loads_from_elsewhere(tmp_path: Path) -> None:
    shutil.copy(WAM_DIR / "wam7_lab.urdf", tmp_path / "w.urdf")
    robot = load_robot(tmp_path / "w.urdf")
    assert robot.joint_names == NAMES
    np.testing.assert_array_equal(robot.velocity_limits, np.full(7, 10.0))  # URDF velocity attribute


# ------------------------------------------------------------ generated files
def test_generated_files_are_up_to_date() -> None:
    """The committed URDFs and robot.json are exactly what build.py writes."""
    spec = importlib.util.spec_from_file_location("wam7_build", WAM_DIR / "build.py")
    assert spec is not None and spec.loader is not None
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    for mount in ("lab", "upright"):
        assert (WAM_DIR / f"wam7_{mount}.urdf").read_text() == build.build_urdf(mount), mount
    assert json.loads((WAM_DIR / "robot.json").read_text()) == json.loads(json.dumps(build.build_metadata()))
    assert (WAM_DIR / "README.md").is_file()


def test_racket_geometry(lab: Robot) -> None:
    link = {link.name: link for link in lab.urdf.robot.links}["racket"]
    blades = [v.geometry.cylinder for v in link.visuals if v.geometry.cylinder is not None and v.geometry.cylinder.radius == 0.076]
    assert len(blades) == 2 and sum(b.length for b in blades) == pytest.approx(0.012)
    materials = {v.material.name for v in link.visuals}
    assert {"racket_red", "racket_black"} <= materials
    # the holder is 0.14 m + 0.05 m from the racket centre
    q = lab.home[None, :]
    d = lab.fk_path(q, "holder") - lab.fk_path(q, "racket")
    assert np.linalg.norm(d) == pytest.approx(np.hypot(0.14, 0.05))


# --------------------------------------------------------------------- table
def test_table_default_placement_sl_world() -> None:
    table = Table.for_mount("lab")
    corners = table.corners()
    np.testing.assert_allclose(corners[:, 2], -0.91)
    np.testing.assert_allclose(sorted(set(np.round(corners[:, 1], 6))), [-3.91, -1.15])
    np.testing.assert_allclose(sorted(set(np.round(corners[:, 0], 6))), [-0.7625, 0.7625])
    assert table.floor_z == pytest.approx(-1.67)
    meshes = table.meshes()
    assert set(meshes) == {"top", "lines", "net", "posts", "legs"}
    lo, hi = np.min([m.bounds[0] for m in meshes.values()], 0), np.max([m.bounds[1] for m in meshes.values()], 0)
    np.testing.assert_allclose(lo, [-0.7625 - 0.1525 - 0.01, -3.91, -1.67], atol=1e-9)
    np.testing.assert_allclose(hi, [0.7625 + 0.1525 + 0.01, -1.15, -0.91 + 0.1525], atol=1e-3)
    net = meshes["net"].bounds
    np.testing.assert_allclose(net.mean(0)[:2], [0.0, -2.53], atol=1e-9)
    assert meshes["top"].visual.face_colors.shape == (len(meshes["top"].faces), 4)


def test_table_is_configurable() -> None:
    t = Table.for_mount("lab", near_edge=0.87, lateral=0.2, top_z=-0.95)
    c = t.corners()
    np.testing.assert_allclose(c[:, 2], -0.95)
    assert c[:, 1].max() == pytest.approx(-0.87)
    np.testing.assert_allclose(c[:, 0].mean(), 0.2)  # facing -y, the robot's left is +x
    up = Table.for_mount("upright")
    assert up.corners()[:, 0].min() == pytest.approx(1.15)
    with pytest.raises(ValueError, match="Table.length"):
        Table(length=-1)
    with pytest.raises(ValueError, match="unknown mount"):
        Table.for_mount("wall")


# ------------------------------------------------------------ viser (no browser)
def test_robot_and_table_load_into_viser() -> None:
    """What the dashboard does: ViserUrdf on Robot.urdf, update_cfg in URDF order, table meshes."""
    import viser
    from viser.extras import ViserUrdf

    from app.robots import add_table

    robot = get_robot("wam7", mount="lab")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        viz = ViserUrdf(server, robot.urdf, root_node_name="/robot")
        assert viz.get_actuated_joint_names() == robot.urdf_joint_names
        viz.update_cfg(robot.urdf_cfg(robot.home))
        ghost = ViserUrdf(server, robot.fresh_urdf(), root_node_name="/ghost", mesh_color_override=(0.3, 0.6, 1.0, 0.4))
        ghost.update_cfg(robot.urdf_cfg(robot.postures["rest_centre"]))
        # the two models are independent: the first still sits at home
        robot.urdf.update_cfg(robot.urdf_cfg(robot.home))
        np.testing.assert_allclose(robot.urdf.get_transform("racket")[:3, 3], robot.fk_path(robot.home), atol=1e-12)
        handles = add_table(server.scene, Table.for_mount("lab"))
        assert len(handles) == 5
    finally:
        server.stop()
