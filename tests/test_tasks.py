"""Tasks: batched kinematics, the via-point and serve costs, the ball's physics, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.robots import get_robot
from app.tasks import KinematicSolver, TaskError, bind_task, load_task
from app.tasks.ball import BallParams, simulate_serve
from improve_helpers import wam_primitive


@pytest.fixture(scope="module")
def robot():
    return get_robot("wam7", load_meshes=False)


@pytest.fixture(scope="module")
def prim():
    return wam_primitive()


def _racket_at(prim, robot, time):
    return robot.fk_path(prim.evaluate(np.array([time])), "racket")[0]


def test_batched_rollout_equals_each_rollout_alone(robot, prim):
    t = np.linspace(0, 1, 200)
    rng = np.random.default_rng(1)
    q = prim.evaluate(t)[None] + 0.05 * rng.standard_normal((3, 1, 7))
    r = KinematicSolver(robot).run(t, q, q, q, ("racket",), ("holder",), 4)
    np.testing.assert_allclose(r.pos("holder")[1], robot.fk_path(q[1, ::4], "holder"), atol=1e-12)
    for b in range(3):
        np.testing.assert_allclose(r.pos("racket")[b], robot.fk_path(q[b], "racket"), atol=1e-12)
        np.testing.assert_allclose(r.rot("racket")[b], robot.fk_transforms(q[b], "racket")[:, :3, :3], atol=1e-12)


def test_viapoint_distance_is_the_offset(robot, prim):
    t = np.linspace(0, 1, 501)
    p = _racket_at(prim, robot, t[200])
    for offset in ([0.0, 0.0, 0.0], [0.03, 0.0, 0.04]):
        spec = load_task({"kind": "viapoint", "time": float(t[200]), "point": (p + offset).tolist(),
                          "tolerance": 0.01, "samples": 501})
        c = bind_task(spec, prim, robot, check_reach=False).parent_costs
        assert c.terms["distance"][0] == pytest.approx(np.linalg.norm(offset), abs=1e-9)
        assert bool(c.info["reached"][0]) == (np.linalg.norm(offset) <= 0.01)
        assert c.total[0] >= c.terms["distance"][0]


def test_window_takes_the_closest_approach(robot, prim):
    t = np.linspace(0, 1, 500)
    path = robot.fk_path(prim.evaluate(t), "racket")
    point = path[300] + [0.0, 0.0, 0.02]
    spec = load_task({"kind": "viapoint", "window": [0.4, 0.8], "point": point.tolist(), "tolerance": 0.05})
    c = bind_task(spec, prim, robot).parent_costs
    inside = (t >= 0.4) & (t <= 0.8)
    assert c.terms["distance"][0] == pytest.approx(np.linalg.norm(path[inside] - point, axis=1).min())
    assert c.info["reached"][0]


def test_shared_terms_acceleration_limits_and_nan(robot, prim):
    t = np.linspace(0, 1, 500)
    p = _racket_at(prim, robot, 0.5)
    problem = bind_task(load_task({"kind": "viapoint", "time": 0.5, "point": p.tolist(), "tolerance": 0.01}),
                        prim, robot)
    q, qd, qdd = (prim.evaluate(problem.t, derivative=d)[None] for d in (0, 1, 2))
    c = problem.run(np.concatenate([q, q, q]), np.concatenate([qd, qd, qd]),
                    np.concatenate([qdd, 2 * qdd, qdd]))
    assert c.terms["acceleration"][0] == pytest.approx(1.0)
    assert c.terms["acceleration"][1] == pytest.approx(2.0)
    lower = np.asarray(robot.lower)
    assert c.terms["joint_limit_margin"][0] == pytest.approx(np.minimum(q[0] - lower, robot.upper - q[0]).min())
    bad = q.copy()
    bad[0, 10, 2] = np.nan
    nan = problem.run(bad, qd, qdd)
    assert np.isnan(nan.total[0])
    beyond = q.copy()
    beyond[0, :, 3] = robot.upper[3] + 0.1       # elbow past its limit
    pen = problem.run(beyond, qd, qdd)
    assert pen.terms["joint_limit_margin"][0] < 0 and pen.terms["joint_limit_penalty"][0] > 0


@pytest.mark.parametrize("task, match", [
    ({"kind": "viapoint", "frame": "nose", "time": 0.5, "point": [0, 0, 0], "tolerance": 0.01}, "no frame 'nose'"),
    ({"kind": "viapoint", "time": 0.5, "point": [3.0, 0, 0], "tolerance": 0.01}, "closest reachable point"),
    ({"kind": "viapoint", "time": 5.0, "point": [0, 0, 0], "tolerance": 0.01}, "outside the primitive's domain"),
    ({"kind": "viapoint", "time": 0.5, "point": [0, 0], "tolerance": 0.01}, "list of 3 finite numbers"),
    ({"kind": "viapoint", "time": 0.5, "point": [0, 0, 0], "tolerance": 0.01, "tol": 1}, "unknown field"),
    ({"kind": "viapoint", "point": [0, 0, 0], "tolerance": 0.01}, "'time'"),
    ({"kind": "juggle"}, "field 'kind'"),
    ({"kind": "serve", "target": [0.0, 5.0]}, "far half"),
    ({"kind": "serve", "racket_restitution": 1.5}, r"\[0, 1\]"),
])
def test_bad_tasks_are_refused_with_the_reason(robot, prim, task, match):
    with pytest.raises(TaskError, match=match):
        bind_task(load_task(task), prim, robot)


def test_model_for_another_robot_is_refused(robot):
    from dataclasses import replace

    p = wam_primitive()
    six = replace(p, joint_names=p.joint_names[:6], centers=p.centers[:6], widths=p.widths[:6],
                  theta=p.theta[:, :6], intercepts=p.intercepts[:6], ranking=None)
    with pytest.raises(TaskError, match="another robot"):
        bind_task(load_task({"kind": "serve"}), six, robot)


def test_out_of_reach_names_a_reachable_point(robot, prim):
    with pytest.raises(TaskError) as info:
        bind_task(load_task({"kind": "viapoint", "time": 0.5, "point": [0.0, 0.0, -3.0], "tolerance": 0.01}),
                  prim, robot)
    msg = str(info.value)
    closest = json.loads(msg.split("closest reachable point is ")[1].split("]")[0] + "]")
    # the hanging arm reaches about 1.15 m below its shoulder (z = -0.346): straight down to about -1.5 m
    assert -1.7 < closest[2] < -1.2 and np.hypot(closest[0], closest[1]) < 0.05
    assert f"{3.0 + closest[2]:.3f} m away" in msg


# --------------------------------------------------------------------------- the ball


def _params(**kw):
    base = dict(gravity=9.81, drag=0.0, ball_radius=0.02, racket_radius=0.076, racket_restitution=0.8,
                table_restitution=0.9, table_friction_along=0.7, table_friction_across=0.7, table_length=2.76,
                table_width=1.525, net_height=0.1525, net_overhang=0.1525, flight_time=1.0)
    base.update(kw)
    return BallParams(**base)


def _scene(N=300, dt=0.002, release_at=0.1, holder0=(-1.0, 0.0, 0.5), racket_far=True):
    """A holder at rest that drops away at 3 g from ``release_at``; the racket far away."""
    t = dt * np.arange(N)
    hp = np.tile(np.array(holder0, float), (1, N, 1))
    drop = np.clip(t - release_at, 0, None)
    hp[0, :, 2] -= 0.5 * 3 * 9.81 * drop ** 2
    up = np.tile(np.array([0.0, 0.0, 1.0]), (1, N, 1))
    rp = np.tile(np.array([5.0, 5.0, 5.0]), (1, N, 1)) if racket_far else hp.copy()
    return t, hp, up, rp, up


def test_release_when_the_holder_falls_faster_than_gravity_then_free_fall():
    t, hp, hr, rp, rr = _scene(release_at=0.1)
    out = simulate_serve(t, hp, hr, rp, rr, _params(), record=True)
    assert out.release_time[0] == pytest.approx(0.1, abs=0.005)
    assert out.outcome[0] == 3 and not out.hit[0]                  # missed ball: nothing hit it
    k = np.flatnonzero(np.isfinite(out.path[0, :, 2]))
    tt = out.path_t[k] - out.path_t[k[0]]
    z = out.path[0, k, 2]
    curvature = np.polyfit(tt, z, 2)[0]                              # free fall: z = z0 + v0 t - g t²/2
    assert 2 * curvature == pytest.approx(-9.81, rel=0.01)
    assert np.ptp(out.path[0, k, 0]) < 1e-12                         # nothing pushes it sideways


def test_drag_slows_the_ball():
    t, hp, hr, rp, rr = _scene(release_at=0.05)
    free = simulate_serve(t, hp, hr, rp, rr, _params(), record=True).path[0]
    drag = simulate_serve(t, hp, hr, rp, rr, _params(drag=0.5), record=True).path[0]
    i = np.flatnonzero(np.isfinite(free[:, 2]))[-1]
    assert drag[i, 2] > free[i, 2]                                  # falls less far


def test_racket_hit_reverses_the_normal_velocity_with_restitution():
    dt, N = 0.002, 400
    t = dt * np.arange(N)
    hp = np.tile(np.array([-1.0, 0.0, 0.6]), (1, N, 1))
    hp[0, :, 2] -= 0.5 * 3 * 9.81 * np.clip(t - 0.02, 0, None) ** 2   # release early, ball falls freely
    rot = np.tile(np.array([0.0, 0.0, 1.0]), (1, N, 1))               # holder and racket normals: +z
    rp = np.tile(np.array([-1.0, 0.0, 0.3]), (1, N, 1))                # a racket at rest below
    out = simulate_serve(t, hp, rot, rp, rot, _params(racket_restitution=0.5, flight_time=0.2), record=True)
    assert out.hit[0]
    k = int(round((out.hit_time[0] - t[0]) / dt))
    v_before = (out.path[0, k - 1, 2] - out.path[0, k - 2, 2]) / dt
    v_after = (out.path[0, k + 2, 2] - out.path[0, k + 1, 2]) / dt
    assert v_after == pytest.approx(-0.5 * v_before, rel=0.05)


def test_serve_task_reports_cost_hit_and_landing(robot, prim):
    spec = load_task({"kind": "serve"})
    c = bind_task(spec, prim, robot).parent_costs
    row = c.row(0)
    for key in ("cost", "hit", "landing", "outcome", "landing_distance"):
        assert key in row
    assert (row["landing"] is None) == (row["outcome"] != "landed")
    assert np.isfinite(row["cost"])


def _dropped_on_tilted_racket(**kw):
    dt, N = 0.002, 300
    t = dt * np.arange(N)
    hp = np.tile(np.array([-1.0, 0.0, 0.5]), (1, N, 1))
    down = np.tile(np.array([0.0, 0.0, -1.0]), (1, N, 1))                # cannot push: released at once
    rp = np.tile(np.array([-1.0, 0.0, 0.2]), (1, N, 1))
    n = np.tile(np.array([1.0, 0.0, 1.0]) / np.sqrt(2), (1, N, 1))        # 45°: sends the ball along +x
    return simulate_serve(t, hp, down, rp, n, _params(racket_restitution=1.0, flight_time=2.0, **kw))


def test_bounce_on_the_own_half_then_landing_or_net():
    clean = _dropped_on_tilted_racket(table_restitution=1.0, table_friction_along=1.0)
    assert clean.hit[0] and clean.own_bounces[0] == 1
    assert clean.outcome[0] == 0 and clean.landing[0, 0] > 0               # landed on the far half
    lossy = _dropped_on_tilted_racket(table_restitution=0.9, table_friction_along=0.7)
    assert lossy.outcome[0] == 1 and np.isnan(lossy.landing[0, 0])          # into the net


def test_viapoint_normal_error(robot, prim):
    t = np.linspace(0, 1, 501)
    T = robot.fk_transforms(prim.evaluate(t[200:201]), "racket")[0]
    base = {"kind": "viapoint", "time": float(t[200]), "point": T[:3, 3].tolist(), "tolerance": 0.01,
            "samples": 501}
    same = bind_task(load_task({**base, "normal": T[:3, 2].tolist()}), prim, robot).parent_costs
    side = bind_task(load_task({**base, "normal": T[:3, 0].tolist()}), prim, robot).parent_costs
    assert same.terms["normal_error"][0] == pytest.approx(0.0, abs=1e-6)
    assert side.terms["normal_error"][0] == pytest.approx(np.pi / 2, abs=1e-6)
    assert side.total[0] - same.total[0] == pytest.approx(0.05 * np.pi / 2, abs=1e-6)


def test_frame_motion_from_q_qd_qdd_matches_differences_of_the_positions(robot, prim):
    """The holder's velocity/acceleration (FK along q + s q̇ + ½ s² q̈) against finite differences."""
    t = np.linspace(0.0, 1.0, 4001)                                    # Δt = 0.25 ms: FD error ~1e-4
    q, qd, qdd = (prim.evaluate(t, derivative=d)[None] for d in (0, 1, 2))
    r = KinematicSolver(robot).run(t, q, qd, qdd, ("holder",), moving=("holder",))
    vel, acc = r.motion["holder"]
    dt = t[1] - t[0]
    fd_v = np.gradient(r.pos("holder"), dt, axis=1)
    fd_a = np.gradient(fd_v, dt, axis=1)
    inner = slice(10, -10)
    scale_v, scale_a = np.abs(vel).max(), np.abs(acc).max()
    assert scale_a > 5.0                                               # a real motion, not a still arm
    np.testing.assert_allclose(vel[:, inner], fd_v[:, inner], atol=1e-5 * scale_v)
    np.testing.assert_allclose(acc[:, inner], fd_a[:, inner], atol=1e-4 * scale_a)


def _wam_serve(i):
    from pathlib import Path

    path = Path("/work/shared/data/wam-serves") / f"robot_{i}.txt"
    if not path.is_file():
        pytest.skip(f"real WAM serves not found at {path.parent}")
    q = np.loadtxt(path)[:500, 1:8]
    return 0.002 * np.arange(q.shape[0]), q


@pytest.mark.parametrize("serve", [16, 19])
def test_a_recorded_serve_releases_the_ball_at_the_top_of_the_toss(robot, serve):
    """Release on a real serve: after the holder's fastest rise, before its top, for the primitive and the raw recording.

    Grid differences of the raw recording's holder positions amplify its sample noise by 1/Δt² and
    fire far too early (serve 16: at 0.08 s instead of ~0.9 s, while the holder still speeds up); the
    release is computed from q, q̇, q̈ (the primitive's, the recording's smoothed ones).
    """
    from dataclasses import replace

    from app.core import LSDP
    from app.tasks.solver import Rollout, smooth_derivatives

    t, q = _wam_serve(serve)
    prim = replace(LSDP().fit(t, q).primitive_, joint_names=robot.joint_names)
    problem = bind_task(load_task({"kind": "serve"}), prim, robot)
    task, kin = problem.task, problem.solver.kin
    fitted = float(problem.parent_costs.info["release_time"][0])
    qd, qdd = smooth_derivatives(t, q)                                  # the raw recording, as measured
    frames = kin.poses(q[None], task.frames)
    raw = Rollout(t=t, q=q[None], qd=qd[None], qdd=qdd[None], commanded=q[None], frames=frames,
                  failed=np.zeros(1, bool), motion=kin.motion(q[None], qd[None], qdd[None], task.moving))
    task_t = task.t
    task.t = t                                                          # the recording's own grid
    try:
        recorded = float(task.ball(raw).release_time[0])
    finally:
        task.t = task_t
    rot, pos = frames["holder"]
    normal = rot[0, :, :, :] @ rot[0, 0, 2, :]                          # the holder's up at the start
    height = np.einsum("ni,ni->n", pos[0] - pos[0, 0], normal)
    vel = raw.motion["holder"][0][0]
    rise = np.einsum("ni,ni->n", vel, normal)                           # the holder's speed along its up [m/s]
    apex = np.argmax(height)
    fastest = np.argmax(rise[:apex])
    for when in (fitted, recorded):
        k = int(round(when / 0.002))
        # the contact pushes while the holder speeds up: the ball leaves after its fastest rise, before its top
        assert fastest <= k < apex and rise[k] > 0, (serve, when, t[fastest], t[apex])
    assert abs(fitted - recorded) <= 0.04
