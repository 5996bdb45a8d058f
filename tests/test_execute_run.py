"""Streaming to a robot over real UDP on 127.0.0.1: done, Stop, watchdog, a lost robot, refusals."""

from __future__ import annotations

import dataclasses
import socket
import threading
import time

import numpy as np
import pytest

from app.execute.motion import motion_limits
from app.execute.plan import PHASES
from app.execute.protocol import StateParser, encode_setpoint
from app.execute.server import SimRobotServer
from app.execute.sim import SimRobot
from app.execute.stream import RunOptions, RunRefused, prepare_run
from app.robots import get_robot
from execute_helpers import FakeRobot, short_primitive

FAST = RunOptions(check=False, hold_s=0.05)


@pytest.fixture(scope="module")
def wam():
    return get_robot("wam7", load_meshes=False)


@pytest.fixture(scope="module")
def prim(wam):
    return short_primitive(wam)


@pytest.fixture
def server(wam):
    srv = SimRobotServer(SimRobot(wam, plant="ideal"), port=0).start()
    yield srv
    srv.close()


def test_run_streams_approach_primitive_hold_and_records(wam, prim, server, tmp_path) -> None:
    out = tmp_path / "run.csv"
    run = prepare_run(prim, wam, *server.address, dataclasses.replace(FAST, record=out, speed=0.8))
    res = run.execute()
    assert res.status == "done" and res.exit_code == 0
    phases = [PHASES[p] for p in res.phase]
    assert phases[0] == "approach" and phases[-1] == "hold" and "primitive" in phases
    assert (np.diff(res.phase) >= 0).all()
    prim_rows = res.phase == 1
    span = res.t[prim_rows]
    assert span[-1] - span[0] == pytest.approx(0.3 / 0.8, abs=0.02)  # time-scaled (skipped ticks cut the ends)
    # the ideal plant follows: measured (received a tick or two later) close to the command
    err = np.abs(res.q[prim_rows] - res.q_cmd[prim_rows])
    assert np.nanmax(err) < 0.02
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:3] == ["t", "phase", "j1_base_yaw_cmd"] and lines[0].endswith("j7_wrist_twist")
    assert len(lines) == res.t.size + 1
    assert server.counts.setpoints >= res.t.size - 5


def test_stop_request_is_a_jerk_limited_stop_to_rest(wam, prim, server, tmp_path) -> None:
    stop = threading.Event()
    run = prepare_run(prim, wam, *server.address, dataclasses.replace(FAST, record=tmp_path / "s.csv"))
    seen_primitive = []

    def on_tick(rows, partial):
        if (partial.phase == 1).sum() > 40:
            seen_primitive.append(rows)
            stop.set()

    res = run.execute(stop=stop, on_tick=on_tick)
    assert res.status == "stopped" and res.exit_code == 130
    stop_rows = res.phase == 3
    assert stop_rows.any() and PHASES[res.phase[-1]] == "stop"
    np.testing.assert_allclose(res.qd_cmd[-1], 0.0, atol=1e-9)
    assert np.ptp(res.t[stop_rows]) <= 0.5
    acc = np.abs(np.diff(res.qd_cmd[stop_rows], axis=0)) / np.diff(res.t[stop_rows])[:, None]  # ticks may be skipped
    assert (acc <= motion_limits(wam).acceleration * 1.01).all()
    assert "stop" in (tmp_path / "s.csv").read_text().splitlines()[-1]


def test_watchdog_decelerates_to_rest_and_keeps_sending(wam) -> None:
    with SimRobotServer(SimRobot(wam, plant="ideal"), port=0).start() as srv:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.01)
        parser = StateParser(wam.joint_names)
        states = []
        v = np.zeros(7)
        v[0] = 2.0  # rad/s on J1
        q = wam.home.copy()
        t_end = time.perf_counter() + 0.2
        while time.perf_counter() < t_end:  # 0.2 s of setpoints moving J1 at 2 rad/s
            q = q + v * 0.002
            sock.sendto(encode_setpoint(0.0, q, v, np.zeros(7), names=wam.joint_names), srv.address)
            time.sleep(0.002)
        silent_from = time.perf_counter()
        while time.perf_counter() < silent_from + 0.6:  # then silence: only listen
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            s = parser.parse(data)
            if s is not None:
                states.append((time.perf_counter() - silent_from, s.t, s.q[0], s.qd[0]))
        sock.close()
        assert srv.counts.watchdog_stops == 1
    arr = np.array(states)
    assert arr[-1, 0] > 0.5  # still sending long after the setpoints stopped
    late = arr[arr[:, 0] > 0.45]
    assert np.abs(late[:, 3]).max() < 1e-9 and np.ptp(late[:, 2]) < 1e-9  # at rest, holding
    qd = arr[:, 3]
    assert qd.max() > 1.5  # it was moving
    dqd = np.abs(np.diff(qd)) / np.maximum(np.diff(arr[:, 1]), 1e-9)
    assert dqd.max() <= motion_limits(wam).acceleration[0] * 1.01


def test_a_robot_that_stops_answering_is_stopped_and_the_record_kept(wam, prim, tmp_path) -> None:
    srv = SimRobotServer(SimRobot(wam, plant="ideal"), port=0).start()
    out = tmp_path / "lost.csv"
    run = prepare_run(prim, wam, *srv.address, dataclasses.replace(FAST, record=out))

    def on_tick(rows, partial):
        if rows == 60:
            srv.close()

    res = run.execute(on_tick=on_tick)
    assert res.status == "lost" and res.exit_code == 1
    assert "stopped answering" in res.message and str(srv.address[1]) in res.message
    assert PHASES[res.phase[-1]] == "stop"
    np.testing.assert_allclose(res.qd_cmd[-1], 0.0, atol=1e-9)
    assert len(out.read_text().splitlines()) == res.t.size + 1


def test_refusals_come_before_any_motion(wam, prim, tmp_path) -> None:
    other = dataclasses.replace(prim, joint_names=tuple(f"arm_{i}" for i in range(7)))
    fake = FakeRobot(wam.home, wam.joint_names)
    try:
        with pytest.raises(RunRefused, match="another robot"):
            prepare_run(other, wam, *fake.address, FAST)
        assert fake.received == []  # not even asked for a state
        keep = tmp_path / "old.csv"
        keep.write_text("precious\n")
        with pytest.raises(RunRefused, match="cannot write"):
            prepare_run(prim, wam, *fake.address, dataclasses.replace(FAST, record=tmp_path / "no" / "x.csv"))
        with pytest.raises(RunRefused, match=r"speed"):
            prepare_run(prim, wam, *fake.address, dataclasses.replace(FAST, speed=0.0, record=keep))
        assert keep.read_text() == "precious\n"
        fast = dataclasses.replace(prim, theta=prim.theta * 400.0)  # far beyond the velocity limit
        with pytest.raises(RunRefused, match="limit check"):
            prepare_run(fast, wam, *fake.address, dataclasses.replace(FAST, check=True, collisions=False))
        assert not any(b'"q"' in d for d in fake.received)  # no setpoint was ever sent
    finally:
        fake.close()
    stranger = FakeRobot(np.zeros(7), [f"other_{i}" for i in range(7)])
    try:
        with pytest.raises(RunRefused, match="another robot"):
            prepare_run(prim, wam, *stranger.address, dataclasses.replace(FAST, first_state_s=0.3))
    finally:
        stranger.close()
    closed = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    closed.bind(("127.0.0.1", 0))
    port = closed.getsockname()[1]
    closed.close()
    with pytest.raises(RunRefused, match=f"no robot at udp://127.0.0.1:{port}"):
        prepare_run(prim, wam, "127.0.0.1", port, dataclasses.replace(FAST, first_state_s=0.3))


def test_malformed_state_packets_are_counted_and_ignored(wam, prim) -> None:
    fake = FakeRobot(wam.home, wam.joint_names, garbage_every=3)
    try:
        res = prepare_run(prim, wam, *fake.address, FAST).execute()
    finally:
        fake.close()
    assert res.status == "done"
    assert res.refused.get("malformed", 0) > 10
    np.testing.assert_allclose(res.q[-1], wam.home)


def test_port_in_use_is_a_clear_error(wam, server) -> None:
    with pytest.raises(OSError, match="in use"):
        SimRobotServer(SimRobot(wam, plant="ideal"), port=server.address[1])


def test_states_also_go_to_every_send_address_as_live_packets(wam) -> None:
    from app.live.packets import PacketValidator

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    try:
        with SimRobotServer(SimRobot(wam, plant="ideal"), port=0, send=[listener.getsockname()]).start():
            live = PacketValidator(wam.joint_names)
            got = [live.parse(listener.recv(65536))[0] for _ in range(20)]  # no setpoint needed: it holds home
    finally:
        listener.close()
    assert all(s is not None for s in got)
    np.testing.assert_allclose(got[-1].q[0], wam.home)
    assert got[-1].t[0] > got[0].t[0]


def test_a_setpoint_far_from_the_measured_pose_is_refused(wam) -> None:
    with SimRobotServer(SimRobot(wam, plant="ideal"), port=0).start() as srv:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            far = wam.home + np.array([1.5, 0, 0, 0, 0, 0, 0])
            for _ in range(5):
                sock.sendto(encode_setpoint(0.0, far, names=wam.joint_names), srv.address)
                time.sleep(0.01)
            time.sleep(0.05)
        finally:
            sock.close()
        assert srv.counts.refused.get("jump") == 5 and srv.counts.setpoints == 0
        np.testing.assert_allclose(srv.sim.q, wam.home)
