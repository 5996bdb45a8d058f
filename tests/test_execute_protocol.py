"""Setpoint/state packets, the jerk-limited approach and stop (hypothesis), the execution plan."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.execute.motion import motion_limits, plan_approach, plan_stop
from app.execute.plan import PHASES, check_speed, plan_execution, primitive_segment
from app.execute.protocol import Reject, SetpointParser, StateParser, encode_setpoint, encode_state
from app.live.packets import PacketValidator
from app.robots import get_robot
from execute_helpers import short_primitive

NAMES = ("a", "b", "c")


@pytest.fixture(scope="module")
def wam():
    return get_robot("wam7", load_meshes=False)


@pytest.fixture(scope="module")
def prim(wam):
    return short_primitive(wam)


def test_setpoint_round_trip_any_name_order() -> None:
    q, qd, qdd = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, 3.0]), np.array([-4.0, 5.0, 6.5])
    parser = SetpointParser(NAMES)
    sp = parser.parse(encode_setpoint(1.25, q, qd, qdd, names=NAMES, seq=7))
    assert (sp.t, sp.seq) == (1.25, 7)
    np.testing.assert_array_equal(sp.q, q)
    np.testing.assert_array_equal(sp.qd, qd)
    np.testing.assert_array_equal(sp.qdd, qdd)
    perm = [2, 0, 1]
    sp2 = parser.parse(encode_setpoint(1.5, q[perm], qd[perm], qdd[perm], names=[NAMES[i] for i in perm]))
    np.testing.assert_array_equal(sp2.q, q)
    np.testing.assert_array_equal(sp2.qdd, qdd)
    bare = parser.parse(encode_setpoint(2.0, q))  # no feed-forward: zeros
    assert not bare.qd.any() and not bare.qdd.any()


@pytest.mark.parametrize("packet, reason", [
    (b"{not json", "malformed"),
    (b"[1, 2]", "malformed"),
    (b'{"t": 1, "q": [1, 2]}', "wrong_joints"),
    (b'{"t": 1, "q": [1, 2, NaN]}', "malformed"),
    (b'{"t": "x", "q": [1, 2, 3]}', "malformed"),
    (b'{"t": 1, "q": [1, 2, 3], "qd": [1]}', "wrong_joints"),
    (b'{"t": 1, "q": [1, 2, 3], "names": ["a", "b", "z"]}', "wrong_joints"),
    (b'{"t": 1, "q": [1, 2, 3], "seq": 1.5}', "malformed"),
])
def test_bad_setpoints_are_refused_with_a_reason(packet: bytes, reason: str) -> None:
    with pytest.raises(Reject) as info:
        SetpointParser(NAMES).parse(packet)
    assert info.value.reason == reason


def test_state_round_trip_is_a_live_packet() -> None:
    q, qd, eff = np.array([0.5, 0.25, -1.0]), np.array([0.1, 0.2, 0.3]), np.array([3.0, -2.0, 1.0])
    data = encode_state(8.002, q, names=NAMES, seq=41, qd=qd, effort=eff)
    samples, counts = PacketValidator(NAMES).parse(data)  # what lsdp serve --listen records
    np.testing.assert_array_equal(samples.q[0], q)
    parser = StateParser(NAMES)
    state = parser.parse(data)
    assert state is not None and state.t == 8.002
    np.testing.assert_array_equal(state.effort, eff)
    perm = [1, 2, 0]
    other = parser.parse(encode_state(8.004, q[perm], names=[NAMES[i] for i in perm], seq=42, qd=qd[perm]))
    np.testing.assert_array_equal(other.q, q)
    np.testing.assert_array_equal(other.qd, qd)
    assert parser.parse(b"garbage") is None and parser.parse(encode_state(8.006, q[:2], names=NAMES[:2], seq=43)) is None
    assert parser.counts == {"malformed": 1, "wrong_joints": 1}
    assert parser.parse(encode_state(8.010, q, names=NAMES, seq=46)) is not None
    assert parser.counts["dropped"] == 3  # 43 (refused), 44, 45


def _state(draw, n, lim, scale):
    return np.array(draw(st.lists(st.floats(-scale, scale), min_size=n, max_size=n))) * lim


@settings(max_examples=30, deadline=None)
@given(st.data())
def test_approach_from_random_poses_stays_within_the_limits(wam, data) -> None:
    lim = motion_limits(wam)
    lo, hi = wam.lower, wam.upper
    u0 = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7)))
    u1 = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7)))
    q0, q1 = lo + u0 * (hi - lo), lo + u1 * (hi - lo)
    seg = plan_approach(q0, q1, lim)
    np.testing.assert_allclose(seg.q[0], q0, atol=1e-9)
    np.testing.assert_allclose(seg.q[-1], q1, atol=1e-9)
    np.testing.assert_allclose(seg.qd[-1], 0.0, atol=1e-9)
    assert (np.abs(seg.qd) <= lim.velocity * (1 + 1e-6)).all()
    assert (np.abs(seg.qdd) <= lim.acceleration * (1 + 1e-6)).all()
    assert (seg.q >= np.minimum(q0, q1) - 1e-9).all() and (seg.q <= np.maximum(q0, q1) + 1e-9).all()
    # jerk: finite differences of the sampled acceleration
    assert (np.abs(np.diff(seg.qdd, axis=0)) * 500.0 <= lim.jerk * (1 + 1e-6) + 1e-6).all()


@settings(max_examples=30, deadline=None)
@given(st.data())
def test_stop_from_random_moving_states_reaches_rest_within_the_limits(wam, data) -> None:
    lim = motion_limits(wam)
    qd = _state(data.draw, 7, lim.velocity, 1.0)
    qdd = _state(data.draw, 7, lim.acceleration, 1.0)
    seg = plan_stop(wam.home, qd, qdd, lim)
    np.testing.assert_allclose(seg.qd[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(seg.qdd[-1], 0.0, atol=1e-9)
    assert (np.abs(seg.qdd) <= lim.acceleration * (1 + 1e-6)).all()
    assert seg.duration <= 0.5 + 1e-9  # stop from full speed: at rest within 0.5 s


def test_speed_scales_time_velocity_and_acceleration(prim) -> None:
    full, half = primitive_segment(prim, 1.0), primitive_segment(prim, 0.5)
    assert half.duration == pytest.approx(2 * full.duration)
    np.testing.assert_allclose(half.q[::2], full.q, atol=1e-12)
    np.testing.assert_allclose(half.qd[::2], 0.5 * full.qd, atol=1e-9)
    np.testing.assert_allclose(half.qdd[::2], 0.25 * full.qdd, atol=1e-9)
    for bad in (0.0, -1.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"\(0, 1\]"):
            check_speed(bad)


def test_plan_is_continuous_through_its_phases(wam, prim) -> None:
    lim = motion_limits(wam)
    plan = plan_execution(prim, wam.home - 0.2, lim, speed=0.7)
    assert [PHASES[p] for p in np.unique(plan.phase)] == ["approach", "primitive", "hold"]
    assert (np.diff(plan.phase) >= 0).all()
    # no jumps: every step is within what the velocity limit allows in 2 ms (plus rounding)
    assert (np.abs(np.diff(plan.q, axis=0)) <= lim.velocity * 0.002 + 1e-9).all()
    assert (np.abs(plan.qdd) <= np.maximum(lim.acceleration, np.abs(plan.qdd[plan.part("primitive")]).max(0)) + 1e-6).all()
    np.testing.assert_allclose(plan.qd[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(plan.q[-1], prim.evaluate(np.array([prim.t_end]))[0], atol=1e-7)
    assert json.loads(encode_setpoint(0.0, plan.q[0], plan.qd[0], plan.qdd[0]))["q"] == list(plan.q[0])


def test_sim_robot_options_home_and_addresses(wam) -> None:
    from app.execute.service import parse_home, parse_target

    np.testing.assert_array_equal(parse_home("rest_left", wam), wam.postures["rest_left"])
    np.testing.assert_allclose(parse_home("0,0,0,1.5,-1.5,0,0", wam), [0, 0, 0, 1.5, -1.5, 0, 0])
    assert parse_home(None, wam) is None
    with pytest.raises(ValueError, match="posture"):
        parse_home("somewhere", wam)
    with pytest.raises(ValueError, match="7 joint angles"):
        parse_home("0,0", wam)
    with pytest.raises(ValueError, match="outside its limits"):
        parse_home("0,0,0,9,0,0,0", wam)
    assert parse_target("udp://10.0.0.2:9880") == ("10.0.0.2", 9880)
    from app.execute.service import SimRobotOptions, start_sim_robot

    with pytest.raises(ValueError, match="0-65535"):
        start_sim_robot(SimRobotOptions(port=99999))
    with pytest.raises(ValueError, match="udp://"):
        parse_target("tcp://10.0.0.2:9880")


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7), st.sampled_from([1.0, 0.5, 0.2]))
def test_execution_plan_from_random_poses_stays_within_the_limits(wam, prim, u, speed) -> None:
    """The whole plan (gentle approach, the primitive at speed S, the settle) from any pose within the limits."""
    lim = motion_limits(wam)
    start = wam.lower + np.array(u) * (wam.upper - wam.lower)
    plan = plan_execution(prim, start, lim, speed=speed)
    np.testing.assert_allclose(plan.q[0], start, atol=1e-9)
    assert (np.abs(plan.qd) <= lim.velocity * (1 + 1e-6)).all()
    assert (np.abs(plan.qdd) <= lim.acceleration * (1 + 1e-6)).all()
    assert (plan.q >= wam.lower - 1e-9).all() and (plan.q <= wam.upper + 1e-9).all()
