"""Executing primitives on a robot: the simulated robot (MuJoCo), the setpoint/state
protocol, streaming with a jerk-limited approach and stop, and the watchdog.

Modules (each one job): ``plant`` (MuJoCo model from a URDF, PD actuators),
``sim`` (:class:`SimRobot`: offline ``track``, online ``step``), ``motion``
(ruckig approach and stop), ``plan`` (approach + time-scaled primitive +
settle; ``execute_offline``), ``protocol`` (setpoint/state packets),
``ticker`` (2 ms ticks), ``server`` (the sim-robot behind UDP, watchdog),
``stream`` (``prepare_run`` / ``Run.execute``: what ``lsdp run`` and the
Execute tab call), ``record`` (the CSV record, a run as a recording),
``metrics`` (tracking figures), ``figures`` (on-robot figures for Compare),
``service`` (options of ``lsdp sim-robot``).

MuJoCo and ruckig load on first use of a name that needs them.

>>> from app.execute import SimRobot          # doctest: +SKIP
>>> SimRobot(get_robot("wam7")).track(t, q, qd, qdd).error   # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.lazy import lazy_getattr

if TYPE_CHECKING:
    from app.execute.metrics import TrackingMetrics, tracking_metrics
    from app.execute.motion import MotionLimits, motion_limits, plan_approach, plan_stop
    from app.execute.plan import PHASES, ExecutionPlan, execute_offline, plan_execution
    from app.execute.plant import Plant, build_plant
    from app.execute.server import SimRobotServer
    from app.execute.service import SimRobotOptions, start_sim_robot
    from app.execute.sim import SimRobot, Tracking
    from app.execute.stream import RunOptions, RunRefused, RunResult, prepare_run

_LAZY = {
    "Plant": "app.execute.plant",
    "build_plant": "app.execute.plant",
    "SimRobot": "app.execute.sim",
    "Tracking": "app.execute.sim",
    "MotionLimits": "app.execute.motion",
    "motion_limits": "app.execute.motion",
    "plan_approach": "app.execute.motion",
    "plan_stop": "app.execute.motion",
    "ExecutionPlan": "app.execute.plan",
    "PHASES": "app.execute.plan",
    "plan_execution": "app.execute.plan",
    "execute_offline": "app.execute.plan",
    "SimRobotServer": "app.execute.server",
    "SimRobotOptions": "app.execute.service",
    "start_sim_robot": "app.execute.service",
    "RunOptions": "app.execute.stream",
    "RunRefused": "app.execute.stream",
    "RunResult": "app.execute.stream",
    "prepare_run": "app.execute.stream",
    "tracking_metrics": "app.execute.metrics",
    "TrackingMetrics": "app.execute.metrics",
}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


__all__ = sorted(_LAZY)
