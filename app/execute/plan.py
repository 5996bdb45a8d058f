"""What an execution commands: approach, the time-scaled primitive, the settle to its end pose.

:func:`plan_execution` gives the whole commanded movement from a measured
start pose, on the control ticks, with a phase label per tick. ``lsdp run``
and the dashboard stream it; the dashboard draws its approach as a ghost;
:func:`execute_offline` feeds it to a :class:`~app.execute.sim.SimRobot`
without sockets (the Compare tab's "on the robot" columns, benchmarks).

Time scaling by the speed S ∈ (0, 1]: the primitive's time t_p = t_start + S τ
for execution time τ, so q̇ = S q̇_p and q̈ = S² q̈_p (S = 0.5: twice as long,
accelerations ÷ 4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.execute.motion import MotionLimits, Segment, plan_approach

if TYPE_CHECKING:
    from app.execute.sim import SimRobot, Tracking

__all__ = ["ExecutionPlan", "PHASES", "check_speed", "plan_execution", "primitive_segment", "execute_offline"]

FloatArray = NDArray[np.float64]

#: phase labels, in the order they can occur (``stop`` only on Stop / Ctrl-C / a lost robot)
PHASES = ("approach", "primitive", "hold", "stop")

#: fractions of the velocity, acceleration and jerk limits the approach and the settle use: a
#: time-optimal move at the planner's full bounds (WAM: 200 rad/s²) asks for torques far
#: beyond the motors' (measured on the simulated WAM: the arm lagged ~0.4 rad behind such an
#: approach); raised per joint where the primitive's own start state needs more.
APPROACH_SCALE = (0.25, 0.05, 0.05)


def check_speed(speed: float) -> float:
    """The speed factor S, or ValueError unless 0 < S ≤ 1."""
    s = float(speed)
    if not (np.isfinite(s) and 0.0 < s <= 1.0):
        raise ValueError(f"--speed {speed}: expected a factor in (0, 1] (1 = the primitive's own timing)")
    return s


@dataclass(frozen=True)
class ExecutionPlan:
    """The commanded movement, one row per control tick.

    Attributes
    ----------
    t : ndarray (K,)
        Execution time from the first command, s.
    q, qd, qdd : ndarray (K, n)
        Commanded position rad, velocity rad/s, acceleration rad/s², in the
        primitive's joint order.
    phase : ndarray (K,) of int
        Index into :data:`PHASES` (0 approach, 1 primitive, 2 hold).
    speed : float
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    phase: NDArray[np.int8]
    speed: float

    def part(self, name: str) -> slice:
        """The rows of one phase (an empty slice when it has none)."""
        idx = np.flatnonzero(self.phase == PHASES.index(name))
        return slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)


def primitive_segment(primitive: Any, speed: float, rate_hz: float = 500.0, demo: int = 0) -> Segment:
    """The primitive at speed S on ticks from 0 to (t_end − t_start) / S (the last tick at the end exactly)."""
    s = check_speed(speed)
    duration = (float(primitive.t_end) - float(primitive.t_start)) / s
    k = int(np.ceil(duration * rate_hz - 1e-9)) + 1
    tau = np.minimum(np.arange(k) / rate_hz, duration)
    tp = float(primitive.t_start) + s * tau
    q = primitive.evaluate(tp, 0, demo=demo)
    qd = s * primitive.evaluate(tp, 1, demo=demo)
    qdd = s * s * primitive.evaluate(tp, 2, demo=demo)
    return Segment(tau, q, qd, qdd)


def plan_execution(primitive: Any, start: ArrayLike, limits: MotionLimits, *, speed: float = 1.0,
                   rate_hz: float = 500.0, demo: int = 0, order: NDArray[np.intp] | None = None) -> ExecutionPlan:
    """Approach from ``start`` to the primitive's start state, the primitive, the settle at its end.

    Parameters
    ----------
    primitive : Primitive
    start : array (n,)
        The measured pose, rad (primitive joint order), at rest.
    limits : MotionLimits
        In the primitive's joint order (see ``order``).
    speed : float
        S in (0, 1].
    rate_hz : float
    demo : int
        The demonstration of a cLSDP primitive.
    order : ndarray of int (n,), optional
        Robot joint index of each primitive column, to reorder ``limits``
        (given in the robot's order) to the primitive's.

    Returns
    -------
    ExecutionPlan

    Raises
    ------
    ValueError
        A bad speed, or no jerk-limited approach within the limits.
    """
    if order is not None:
        limits = limits.take(order)
    prim = primitive_segment(primitive, speed, rate_hz, demo)
    gentle = limits.scaled(*APPROACH_SCALE)
    vel, acc = np.abs(prim.qd[[0, -1]]), np.abs(prim.qdd[[0, -1]])  # the states to meet (start, end)
    jerk = np.maximum(gentle.jerk, 20.0 * acc.max(0))
    # ruckig needs a target it can reach and leave: |v| + a²/(2 j) within the velocity bound
    gentle = MotionLimits(np.maximum(gentle.velocity, 1.05 * (vel + acc * acc / (2.0 * jerk)).max(0)),
                          np.maximum(gentle.acceleration, 1.05 * acc.max(0)), jerk, limits.lower, limits.upper)
    approach = plan_approach(np.asarray(start, dtype=np.float64), prim.q[0], gentle, target_qd=prim.qd[0],
                             target_qdd=prim.qdd[0], rate_hz=rate_hz)
    settle = plan_approach(prim.q[-1], prim.q[-1], gentle, qd0=prim.qd[-1], qdd0=prim.qdd[-1], rate_hz=rate_hz)
    # the approach ends in the primitive's first sample and the primitive in the settle's first: drop repeats
    parts = [(approach, 0, slice(0, -1)), (prim, 1, slice(None)), (settle, 2, slice(1, None))]
    q = np.vstack([seg.q[sl] for seg, _, sl in parts])
    qd = np.vstack([seg.qd[sl] for seg, _, sl in parts])
    qdd = np.vstack([seg.qdd[sl] for seg, _, sl in parts])
    phase = np.concatenate([np.full(seg.q[sl].shape[0], code, dtype=np.int8) for seg, code, sl in parts])
    t = np.arange(q.shape[0]) / rate_hz
    return ExecutionPlan(t, q, qd, qdd, phase, check_speed(speed))


def execute_offline(primitive: Any, sim: SimRobot, *, speed: float = 1.0, demo: int = 0,
                    start: ArrayLike | None = None) -> tuple[ExecutionPlan, Tracking]:
    """Run a primitive on a simulated robot without sockets: approach from ``start`` (home), stream, settle.

    The primitive's joints must be the robot's (any order).

    Returns
    -------
    plan : ExecutionPlan
    tracking : Tracking
        In the robot's joint order, on the plan's ticks.
    """
    from app.execute.motion import motion_limits

    robot = sim.robot
    order = np.array([robot.joint_index(n) for n in primitive.joint_names], dtype=np.intp)
    home = np.asarray(sim.home if start is None else start, dtype=np.float64)
    plan = plan_execution(primitive, home[order], motion_limits(robot), speed=speed, rate_hz=sim.rate_hz,
                          demo=demo, order=order)
    inv = np.argsort(order)
    tr = sim.track(plan.t, plan.q[:, inv], plan.qd[:, inv], plan.qdd[:, inv], start=home,
                   start_velocity=np.zeros(home.size))
    return plan, tr


def approach_preview(primitive: Any, robot: Any, start: ArrayLike, *, speed: float = 1.0,
                     demo: int = 0) -> tuple[ExecutionPlan, NDArray[np.float64]]:
    """The plan from ``start`` (robot order, rad) and its approach's positions in robot order (K, n).

    Raises
    ------
    ValueError
        When the primitive's joints are not the robot's, or no approach exists.
    """
    from app.execute.motion import motion_limits

    try:
        order = np.array([robot.joint_index(str(n)) for n in primitive.joint_names], dtype=np.intp)
    except ValueError:
        raise ValueError(f"the model's joints {list(primitive.joint_names)} are not robot {robot.name}'s") from None
    home = np.asarray(start, dtype=np.float64)
    plan = plan_execution(primitive, home[order], motion_limits(robot), speed=speed, demo=demo, order=order)
    return plan, plan.q[plan.part("approach")][:, np.argsort(order)]
