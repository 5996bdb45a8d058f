"""Collision and workspace check (app/export): real serves pass, a primitive scaled x8 drives through
the mount, a synthetic arm made here hits the floor and itself where geometry says, nothing thin and
fast slips between two samples, obstacles are configurable, and ``lsdp export`` refuses a colliding model."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from app.core import RidgeRBF
from app.core.model.primitive import Primitive
from app.data.synthetic import SESSION_MOVES, teach_in_session
from app.export.check import check_export
from app.export.collision import check_collisions, check_trajectory
from app.export.obstacles import CollisionScene, Obstacle, SceneError, Workspace, default_scene
from app.robots import Table, get_robot, load_robot



@pytest.fixture(scope="module")
def wam():
    return get_robot("wam7", mount="lab", load_meshes=False)


@pytest.fixture(scope="module")
def session_primitive() -> Primitive:
    """A ridge primitive of the built-in session's third serve (fast to fit, always available)."""
    rec = teach_in_session()
    i = SESSION_MOVES[2].start_index
    t, q = rec.t[i:i + 500] - rec.t[i], rec.q[i:i + 500]
    prim = RidgeRBF().fit(t, q).primitive_
    return dataclasses.replace(prim, joint_names=rec.joint_names)


def _scaled(prim: Primitive, factor: float) -> Primitive:
    return dataclasses.replace(prim, theta=prim.theta * factor)


# ----------------------------------------------------------------------------- the WAM


def test_real_serves_are_collision_free(serves: list, wam) -> None:
    """The five recorded serves, played as recorded (interpolated), touch nothing."""
    for i, (t, q) in enumerate(serves):
        report = check_trajectory(lambda tt, t=t, q=q: np.stack([np.interp(tt, t, c) for c in q.T], axis=1),
                                  t[0], t[-1], wam)
        assert report.ok, (i, report.summary())
        assert 0.0 < report.min_clearance < 0.5
        assert report.excluded_at_home == ()  # our collision shapes do not overlap at rest


def test_session_primitive_passes_and_x8_drives_through_the_mount(session_primitive: Primitive, wam) -> None:
    ok = check_collisions(session_primitive, wam)
    assert ok.ok, ok.summary()
    bad = check_collisions(_scaled(session_primitive, 8.0), wam)
    assert not bad.ok
    first = bad.first_contact
    assert first is not None and first.bodies == ("link3", "mount"), str(first)
    assert first.depth > 0.05  # the upper arm goes deep into the plate, not a graze
    assert session_primitive.t_start < first.time < first.end <= session_primitive.t_end
    assert bad.min_clearance == pytest.approx(-max(c.depth for c in bad.contacts))
    # the grid followed the arm's speed: eight times faster -> several times more samples
    assert bad.n_samples > 3 * ok.n_samples
    assert bad.colliding_bodies(first.time + 1e-9) >= {"link3", "mount"}
    assert "link3 hits mount" in bad.summary()


def test_export_check_combines_limits_and_collisions(session_primitive: Primitive, wam) -> None:
    good = check_export(session_primitive, wam)
    assert good.ok and good.limits_ok and good.collisions_ok and not good.collision_skipped
    bad = check_export(_scaled(session_primitive, 8.0), wam)
    assert not bad.collisions_ok and not bad.ok
    assert any("COLLISION link3 hits mount" in line for line in bad.lines())
    off = check_export(_scaled(session_primitive, 8.0), wam, collisions=False)
    assert off.collisions == [] and off.collision_skipped == "switched off"


def test_obstacles_are_configurable(session_primitive: Primitive, wam) -> None:
    """A box where the racket passes, and the table raised into the racket's path, are hit."""
    racket = wam.fk_path(session_primitive.evaluate(np.linspace(0, 1, 101)))
    lowest = racket[np.argmin(racket[:, 2])]
    box = Obstacle("lamp", "box", (0.3, 0.3, 0.05), tuple(lowest))
    report = check_collisions(session_primitive, wam, default_scene(wam).with_obstacle(box))
    assert not report.ok and "lamp" in report.first_contact.bodies
    raised = dataclasses.replace(default_scene(wam), table=Table.for_mount("lab", top_z=float(lowest[2]) + 0.05,
                                                                            near_edge=0.0))
    report = check_collisions(session_primitive, wam, raised)
    assert not report.ok and any(b.startswith("table") for c in report.contacts for b in c.bodies)
    # allowed pairs switch a contact off
    allowed = dataclasses.replace(default_scene(wam).with_obstacle(box),
                                  allowed_pairs=(("link7", "lamp"),))
    assert all("lamp" not in c.bodies for c in check_collisions(session_primitive, wam, allowed).contacts)


def test_scene_json_round_trip_and_errors(wam) -> None:
    scene = default_scene(wam).with_obstacle(Obstacle("post", "cylinder", (0.05, 1.0), (1, 0, -1), (0, 0.1, 0)))
    data = json.loads(json.dumps(scene.to_dict()))
    assert CollisionScene.from_dict(data) == scene
    assert CollisionScene.from_dict({"margin": 0.01}, base=scene).obstacles == scene.obstacles
    for bad, frag in [
        ({"obstacles": [{"name": "a", "shape": "cone"}]}, "shape 'cone' unknown"),
        ({"obstacles": [{"name": "a", "size": [1, -1, 1]}]}, "obstacle 'a': size"),
        ({"obstacles": [{"name": "floor"}]}, "reserved"),
        ({"table": {"height": "high"}}, "table: height must be a number"),
        ({"table": {"legs": 4}}, "unknown field"),
        ({"workspace": {"lower": [0, 0, 1], "upper": [1, 1, 0]}}, "lower z"),
        ({"margin": -1}, "margin"),
        ({"tables": None}, "unknown key"),
    ]:
        with pytest.raises(SceneError, match=frag):
            CollisionScene.from_dict(bad)


# ----------------------------------------------------------------------------- a synthetic arm

PILLAR_H, ARM_L, FORE_L, THICK = 0.5, 0.4, 0.5, 0.05

ARM_URDF = f"""<robot name="test_arm">
  <link name="base"><collision><origin xyz="0 0 {PILLAR_H / 2}"/><geometry><box size="0.1 0.1 {PILLAR_H}"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="{ARM_L / 2} 0 0"/><geometry><box size="{ARM_L} {THICK} {THICK}"/></geometry></collision></link>
  <link name="fore"><collision><origin xyz="{FORE_L / 2} 0 0"/><geometry><box size="{FORE_L} {THICK} {THICK}"/></geometry></collision></link>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 {PILLAR_H + 0.1}"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="5"/></joint>
  <joint name="bend" type="revolute"><parent link="arm"/><child link="fore"/><origin xyz="{ARM_L} 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3.1" upper="3.1" effort="1" velocity="5"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("arm") / "arm.urdf"
    path.write_text(ARM_URDF)
    return load_robot(path, load_meshes=False)


def _ramp(rate: float, yaw: float = 0.0):
    return lambda t: np.stack([np.full_like(t, yaw), rate * t], axis=1)


def test_synthetic_arm_hits_the_floor_when_geometry_says(arm) -> None:
    """The forearm bends down (about +y: the tip goes to -z) until its lower corner reaches the floor
    at z = 0.3: 0.6 - L sin(phi) - (h/2) cos(phi) = 0.3."""
    z_floor, rate = 0.3, 0.9
    floor = CollisionScene(workspace=Workspace(lower=(-math.inf, -math.inf, z_floor)))
    report = check_trajectory(_ramp(rate), 0.0, 1.0, arm, floor)
    assert not report.ok
    first = report.first_contact
    assert first.bodies == ("fore", "floor")
    z0 = PILLAR_H + 0.1

    def lowest(p: float) -> float:
        return z0 - FORE_L * np.sin(p) - THICK / 2 * np.cos(p)

    phi = next(p for p in np.linspace(0, 1.5, 150001) if lowest(p) <= z_floor)
    assert first.time == pytest.approx(phi / rate, abs=2 * report.step)
    assert first.end == pytest.approx(1.0)
    assert first.depth == pytest.approx(z_floor - lowest(rate), abs=3e-3)
    assert report.min_clearance == pytest.approx(-first.depth)


def test_synthetic_arm_folds_onto_its_own_pillar(arm) -> None:
    """Bending far down folds the forearm back under the arm onto the base pillar: a self-collision
    of two non-adjacent links; the adjacent base-arm and arm-fore pairs are never reported."""
    report = check_trajectory(_ramp(2.8), 0.0, 1.0, arm, CollisionScene())
    assert not report.ok
    assert report.first_contact.bodies == ("fore", "base")
    assert all(set(c.bodies) not in ({"base", "arm"}, {"arm", "fore"}) for c in report.contacts)
    assert check_trajectory(_ramp(1.0), 0.0, 1.0, arm, CollisionScene()).ok


def test_nothing_thin_and_fast_slips_between_samples(arm) -> None:
    """A 2 mm sheet in the forearm's path, crossed in about half a millisecond: a uniform 1001-sample
    check misses it (no sample has the forearm in the sheet), the speed-derived grid does not."""
    r0 = ARM_L + 0.4
    sheet = Obstacle("sheet", "box", (0.3, 0.002, 0.2), (r0 + 0.15, 0.0, PILLAR_H + 0.1))
    centre, width = 0.5005, 0.02

    def sweep(t: np.ndarray) -> np.ndarray:
        return np.stack([2.0 * np.tanh((t - centre) / width), np.zeros_like(t)], axis=1)

    # the forearm (radius ARM_L .. ARM_L + FORE_L) overlaps the sheet (radius >= r0) only
    # while |yaw| < asin((THICK / 2 + 0.001) / r0); no uniform sample falls there
    yaw = sweep(np.linspace(0.0, 1.0, 1001))[:, 0]
    reach = math.asin((THICK / 2 + 0.001) / r0)
    assert np.all(np.abs(yaw) > reach)
    report = check_trajectory(sweep, 0.0, 1.0, arm, CollisionScene(obstacles=(sheet,)))
    assert not report.ok and report.first_contact.bodies == ("fore", "sheet")
    t_enter = centre + width * math.atanh(-reach / 2.0)
    assert report.first_contact.time == pytest.approx(t_enter, abs=1e-3)
    assert report.first_contact.end - report.first_contact.time < 1e-3
    assert report.n_samples > 1001


def test_urdf_without_collision_geometry_fails_the_check(tmp_path: Path, session_primitive: Primitive) -> None:
    from app.robots.registry import ROBOTS_DIR

    bare = (ROBOTS_DIR / "wam7" / "wam7_upright.urdf").read_text()
    import re

    bare = re.sub(r"<collision>.*?</collision>", "", bare, flags=re.S)
    path = tmp_path / "bare.urdf"
    path.write_text(bare)
    robot = load_robot(path, load_meshes=False)
    result = check_export(session_primitive, robot)
    assert result.collisions == [] and "no <collision> geometry" in result.collision_error
    assert result.limits_ok and not result.ok  # a check that cannot run is not a pass
    assert any("CANNOT BE CHECKED" in line for line in result.lines())
    assert "cannot run" in result.summary()
    off = check_export(session_primitive, robot, collisions=False)
    assert off.ok and off.collision_skipped == "switched off" and not off.collision_error
