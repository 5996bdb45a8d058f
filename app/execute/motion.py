"""Jerk-limited moves with ruckig: the approach to a primitive's start and the stop to rest.

Both are planned once (ruckig's offline ``calculate``) and sampled on the
control ticks; ruckig brings a state that exceeds the limits back within
them first (its brake profile), so a stop from any commanded state works.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import ruckig
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from app.robots import Robot

__all__ = ["MotionLimits", "Segment", "motion_limits", "plan_approach", "plan_stop", "JERK_RAMP_S"]

FloatArray = NDArray[np.float64]

#: default jerk limit = acceleration limit / JERK_RAMP_S (full acceleration reached in 50 ms)
JERK_RAMP_S = 0.05
#: used where a robot gives no velocity / acceleration limit (rad/s, rad/s²)
FALLBACK_VELOCITY, FALLBACK_ACCELERATION = 2.0, 20.0


@dataclass(frozen=True)
class MotionLimits:
    """Bounds for planned moves, per joint (n,): |q̇| rad/s, |q̈| rad/s², |q⃛| rad/s³, position rad."""

    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    lower: FloatArray
    upper: FloatArray

    def scaled(self, velocity: float, acceleration: float, jerk: float) -> MotionLimits:
        """These limits with each bound multiplied by a factor (positions unchanged)."""
        return MotionLimits(self.velocity * velocity, self.acceleration * acceleration, self.jerk * jerk,
                            self.lower, self.upper)

    def take(self, order: NDArray[np.intp]) -> MotionLimits:
        """The limits of the joints ``order`` (e.g. robot order → a primitive's column order)."""
        return MotionLimits(self.velocity[order], self.acceleration[order], self.jerk[order],
                            self.lower[order], self.upper[order])


@dataclass(frozen=True)
class Segment:
    """A planned move sampled on ticks from its start: t (K,) s from 0, q, qd, qdd (K, n)."""

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray

    @property
    def duration(self) -> float:
        """Length, s."""
        return float(self.t[-1])


def motion_limits(robot: Robot, *, jerk_ramp_s: float = JERK_RAMP_S) -> MotionLimits:
    """The robot's limits for the approach and the stop (robot joint order).

    Jerk: robot.json's ``jerk_limits`` when given, else acceleration / ``jerk_ramp_s``.
    Unknown (inf) velocity / acceleration limits fall back to 2 rad/s and
    20 rad/s² (a cautious move, not the arm's capability).
    """
    vel = np.asarray(robot.velocity_limits, dtype=np.float64).copy()
    acc = np.asarray(robot.acceleration_limits, dtype=np.float64).copy()
    vel[~np.isfinite(vel)] = FALLBACK_VELOCITY
    acc[~np.isfinite(acc)] = FALLBACK_ACCELERATION
    given = robot.info.get("jerk_limits")
    jerk = np.asarray(given, dtype=np.float64) if given is not None else acc / jerk_ramp_s
    return MotionLimits(np.abs(vel), np.abs(acc), np.abs(jerk), np.asarray(robot.lower, dtype=np.float64),
                        np.asarray(robot.upper, dtype=np.float64))


def _sample(traj: ruckig.Trajectory, rate_hz: float) -> Segment:
    duration = float(traj.duration)
    k = int(np.ceil(duration * rate_hz - 1e-9)) + 1
    t = np.minimum(np.arange(k) / rate_hz, duration)
    rows = [traj.at_time(float(x)) for x in t]  # ruckig samples one time per call
    q = np.array([r[0] for r in rows], dtype=np.float64)
    qd = np.array([r[1] for r in rows], dtype=np.float64)
    qdd = np.array([r[2] for r in rows], dtype=np.float64)
    return Segment(t, q, qd, qdd)


def _input(n: int, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, lim: MotionLimits) -> ruckig.InputParameter:
    inp = ruckig.InputParameter(n)
    inp.current_position = [float(x) for x in np.asarray(q, dtype=np.float64)]
    inp.current_velocity = [float(x) for x in np.asarray(qd, dtype=np.float64)]
    inp.current_acceleration = [float(x) for x in np.asarray(qdd, dtype=np.float64)]
    inp.max_velocity = [float(x) for x in lim.velocity]
    inp.max_acceleration = [float(x) for x in lim.acceleration]
    inp.max_jerk = [float(x) for x in lim.jerk]
    return inp


def plan_approach(q0: ArrayLike, target_q: ArrayLike, limits: MotionLimits, *, qd0: ArrayLike | None = None,
                  qdd0: ArrayLike | None = None, target_qd: ArrayLike | None = None,
                  target_qdd: ArrayLike | None = None, rate_hz: float = 500.0) -> Segment:
    """A time-optimal jerk-limited move from the measured state to a target state.

    Parameters
    ----------
    q0 : array (n,)
        Start (the measured pose), rad; at rest unless ``qd0`` / ``qdd0``.
    target_q, target_qd, target_qdd : array (n,)
        The state to arrive in (the primitive's start, its velocity and
        acceleration at the chosen speed), rad, rad/s, rad/s².
    limits : MotionLimits
    rate_hz : float
        Sampling rate of the result, Hz.

    Returns
    -------
    Segment
        Starts at q0, ends exactly in the target state.

    Raises
    ------
    ValueError
        When ruckig finds no move (e.g. a target velocity beyond the limits),
        with ruckig's reason.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    n = q0.size
    zero = np.zeros(n)
    inp = _input(n, q0, zero if qd0 is None else qd0, zero if qdd0 is None else qdd0, limits)
    inp.target_position = [float(x) for x in np.asarray(target_q, dtype=np.float64)]
    inp.target_velocity = [float(x) for x in (zero if target_qd is None else np.asarray(target_qd, dtype=float))]
    inp.target_acceleration = [float(x) for x in (zero if target_qdd is None else np.asarray(target_qdd, dtype=float))]
    return _plan(inp, n, rate_hz, "approach")


def plan_stop(q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, limits: MotionLimits, *,
              rate_hz: float = 500.0) -> Segment:
    """A time-optimal jerk-limited stop to rest (velocity and acceleration 0) from a moving state.

    Parameters
    ----------
    q, qd, qdd : array (n,)
        The state at the stop request (the last command), rad, rad/s, rad/s².
    limits : MotionLimits
    rate_hz : float

    Returns
    -------
    Segment
        Ends at rest; its acceleration stays within ``limits`` (after
        ruckig's brake phase when the state was beyond them).
    """
    q = np.asarray(q, dtype=np.float64)
    n = q.size
    inp = _input(n, q, qd, qdd, limits)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    return _plan(inp, n, rate_hz, "stop")


def _plan(inp: ruckig.InputParameter, n: int, rate_hz: float, what: str) -> Segment:
    traj = ruckig.Trajectory(n)
    try:
        result = ruckig.Ruckig(n).calculate(inp, traj)
    except (RuntimeError, ruckig.RuckigError) as err:
        raise ValueError(f"no jerk-limited {what} within the limits{': ' + str(err).strip() if str(err).strip() else ''}"
                         f" (from q {np.round(inp.current_position, 3).tolist()}, v "
                         f"{np.round(inp.current_velocity, 3).tolist()} to q {np.round(inp.target_position, 3).tolist()}, v "
                         f"{np.round(inp.target_velocity, 3).tolist()}, a {np.round(inp.target_acceleration, 3).tolist()})") from None
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ValueError(f"no jerk-limited {what} within the limits (ruckig: {result.name})")
    return _sample(traj, rate_hz)
