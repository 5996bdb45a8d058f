"""The simulated robot (app.execute.sim): MuJoCo PD + feed-forward, the ideal plant, other arms."""

from __future__ import annotations

import re
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from app.execute import SimRobot
from app.execute.plant import build_plant
from app.execute.sim import resample_command
from app.robots import get_robot, load_robot

#: example-robot-data's URDFs (a dependency for benchmarks and tests on third-party arms)
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"


@pytest.fixture(scope="module")
def wam():
    return get_robot("wam7", load_meshes=False)


def _sine(home: np.ndarray, seconds: float = 1.0, amp: float = 0.3, hz: float = 1.0, rate: float = 500.0):
    t = np.arange(int(seconds * rate) + 1) / rate
    w = 2 * np.pi * hz
    s = np.sin(w * t)[:, None]
    q = home + amp * s
    qd = amp * w * np.cos(w * t)[:, None] * np.ones_like(home)
    qdd = -amp * w * w * s * np.ones_like(home)
    return t, q, qd, qdd


def test_wam_model_carries_the_published_masses(wam) -> None:
    """MuJoCo's model of the URDF has libbarrett's link masses and the effort limits as force ranges."""
    plant = build_plant(wam)
    masses = plant.model.body_mass[plant.model.jnt_bodyid[np.arange(7)]]
    np.testing.assert_allclose(masses, [10.7677, 3.8749, 1.8023, 2.17266212, 0.35655692, 0.40915886, 0.0754827])
    np.testing.assert_allclose(plant.model.actuator_forcerange[:, 1], [75, 125, 39, 30, 3, 4, 1])
    np.testing.assert_allclose(plant.kp, [900, 2500, 600, 500, 50, 50, 8])


def test_pd_tracks_a_movement_with_feed_forward_and_holds_home(wam) -> None:
    sim = SimRobot(wam)
    t, q, qd, qdd = _sine(wam.home)
    tr = sim.track(t, q, qd, qdd)
    assert tr.q.shape == tr.q_cmd.shape == tr.effort.shape == (t.size, 7)
    assert np.abs(tr.error).max() < 2e-3
    assert (np.abs(tr.effort) <= tr.effort_limits + 1e-9).all()
    # at rest at home the arm holds against gravity: the torque is the gravity torque, J2/J4 not zero
    hold = sim.track(t, np.repeat(wam.home[None], t.size, 0))
    assert np.abs(hold.error).max() < 1e-4
    assert abs(hold.effort[-1, 3]) > 1.0
    # without feed-forward the same movement is tracked worse (the PD alone lags)
    lag = sim.track(t, q, np.zeros_like(qd), np.zeros_like(qdd))
    assert np.abs(lag.error).max() > 3 * np.abs(tr.error).max()


def test_effort_saturates_at_the_limits_and_tracking_suffers(wam) -> None:
    """A violent command (a 1 rad jump) is cut at the effort limits; the arm lags instead."""
    sim = SimRobot(wam)
    t = np.arange(200) / 500.0
    q = np.repeat(wam.home[None], t.size, 0)
    q[5:] += 1.0
    tr = sim.track(t, q, np.zeros_like(q), np.zeros_like(q))
    limits = tr.effort_limits
    assert np.isclose(np.abs(tr.effort).max(axis=0), limits).any()
    assert (np.abs(tr.effort) <= limits + 1e-9).all()


def test_ideal_plant_is_the_command_and_reports_the_needed_torque(wam) -> None:
    sim = SimRobot(wam, plant="ideal")
    t, q, qd, qdd = _sine(wam.home, seconds=0.4)
    tr = sim.track(t, q, qd, qdd)
    np.testing.assert_array_equal(tr.q, tr.q_cmd)
    pd = SimRobot(wam).track(t, q, qd, qdd)
    np.testing.assert_allclose(tr.effort, pd.effort, atol=0.1 * np.abs(pd.effort).max())


def test_latency_delays_the_command_by_whole_ticks(wam) -> None:
    t, q, qd, qdd = _sine(wam.home, seconds=0.2)
    tr = SimRobot(wam, plant="ideal", latency_s=0.006).track(t, q, qd, qdd)
    np.testing.assert_array_equal(tr.q[3:], q[:-3])
    np.testing.assert_array_equal(tr.q[:3], np.repeat(q[:1], 3, 0))


def test_time_shift_and_resampling_invariance(wam) -> None:
    """The same movement starting at another clock time is tracked the same; an off-grid
    command is resampled onto the ticks."""
    sim = SimRobot(wam)
    t, q, qd, qdd = _sine(wam.home, seconds=0.4)
    a = sim.track(t, q, qd, qdd)
    b = sim.track(t + 12.5, q, qd, qdd)
    np.testing.assert_allclose(a.error, b.error, atol=1e-12)
    np.testing.assert_allclose(b.t, t + 12.5)
    coarse = t[::3] * 1.0001
    ticks, qr, _, _ = resample_command(coarse, q[::3], None, None, 500.0)
    assert np.allclose(np.diff(ticks), 0.002) and ticks[-1] >= coarse[-1]
    np.testing.assert_allclose(qr[:, 0], np.interp(ticks, coarse, q[::3, 0]), atol=1e-12)
    # an off-grid command is tracked on the plant's ticks and reported on the caller's times
    off = sim.track(coarse, q[::3])
    assert off.q.shape == (coarse.size, 7)
    np.testing.assert_array_equal(off.t, coarse)
    assert np.abs(off.error).max() < 5e-3


def test_online_step_equals_offline_track(wam) -> None:
    """sim-robot's tick-by-tick stepping and the offline rollout are the same plant."""
    t, q, qd, qdd = _sine(wam.home, seconds=0.2)
    offline = SimRobot(wam).track(t, q, qd, qdd)
    online = SimRobot(wam)
    online.reset(q[0], qd[0])
    got = np.array([online.step(q[k], qd[k], qdd[k])[0] for k in range(t.size - 1)])
    np.testing.assert_allclose(got, offline.q[1:], atol=1e-9)


def test_bad_input_is_refused_clearly(wam) -> None:
    with pytest.raises(ValueError, match="plant"):
        SimRobot(wam, plant="stiff")  # type: ignore[arg-type]
    assert SimRobot(wam, plant=None).plant_kind == "pd"
    with pytest.raises(ValueError, match="home"):
        SimRobot(wam, home=[0.0, 1.0])
    with pytest.raises(ValueError, match="joints"):
        SimRobot(wam, plant="ideal").track(np.arange(5) / 500, np.zeros((5, 6)))
    with pytest.raises(ValueError, match="increasing"):
        SimRobot(wam, plant="ideal").track(np.zeros(5), np.zeros((5, 7)))


@pytest.mark.skipif(not ERD.is_dir(), reason="example-robot-data not installed")
def test_other_arms_other_joint_counts() -> None:
    """A UR5 (6 joints, URDF effort limits, derived gains) and a 2-joint pendulum track too."""
    for rel, n in (("ur_description/urdf/ur5_robot.urdf", 6),
                   ("double_pendulum_description/urdf/double_pendulum.urdf", 2)):
        robot = load_robot(ERD / rel, load_meshes=False)
        sim = SimRobot(robot)
        assert sim.plant is not None and sim.plant.n == n
        home = np.clip(robot.home, robot.lower + 0.4, robot.upper - 0.4)
        t, q, qd, qdd = _sine(home, seconds=0.5, amp=0.2)
        tr = sim.track(t, q, qd, qdd)
        assert np.abs(tr.error).max() < 5e-3, rel


def test_a_urdf_without_masses_is_refused_for_pd_but_runs_ideal(tmp_path, wam) -> None:
    text = wam.urdf_path.read_text()
    bare = re.sub(r"<inertial>.*?</inertial>", "", text, flags=re.S)
    path = tmp_path / "massless.urdf"
    path.write_text(bare)
    robot = load_robot(path, load_meshes=False)
    with pytest.raises(ValueError, match="inertial"):
        SimRobot(robot)
    tr = SimRobot(robot, plant="ideal").track(np.arange(5) / 500, np.zeros((5, 7)))
    assert np.isnan(tr.effort).all()


def test_mujoco_warnings_are_logged_not_written_to_the_working_directory(tmp_path, monkeypatch, caplog) -> None:
    """MuJoCo's default handler appends warnings to MUJOCO_LOG.TXT in the cwd; the plant routes them to logging."""
    import logging

    import mujoco

    from app.execute.plant import route_mujoco_warnings

    monkeypatch.chdir(tmp_path)
    route_mujoco_warnings()
    urdf = ('<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>'
            '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
            '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
            '<limit lower="0" upper="0" effort="1" velocity="1"/></joint></robot>')
    with caplog.at_level(logging.WARNING, logger="app.execute.plant"):
        mujoco.MjModel.from_xml_string(urdf)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert any("equal lower and upper limits" in r.getMessage() for r in caplog.records)
