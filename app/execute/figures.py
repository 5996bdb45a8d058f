"""On-robot figures of a primitive for comparisons: executed offline on the simulated robot.

:func:`on_robot_figures` runs the whole execution (approach from home,
the primitive at the given speed, the settle) on a :class:`SimRobot` with its
PD plant, without sockets, and returns the tracking error and the peak
effort over the primitive phase. Results are cached per primitive text,
speed, demonstration and robot (the Compare tab asks again on every redraw).
"""

from __future__ import annotations

import threading
from typing import Any

__all__ = ["on_robot_figures"]

_LOCK = threading.Lock()
_SIMS: dict[int, Any] = {}
_CACHE: dict[tuple[int, str, float, int], dict[str, Any]] = {}
_MAX_CACHE = 256


def _sim_for(robot: Any) -> Any:
    from app.execute.sim import SimRobot

    with _LOCK:
        sim = _SIMS.get(id(robot))
        if sim is None or sim.robot is not robot:
            sim = SimRobot(robot)
            _SIMS[id(robot)] = sim
        return sim


def on_robot_figures(primitive: Any, robot: Any, *, speed: float = 1.0, demo: int = 0) -> dict[str, Any]:
    """Tracking RMS / max (rad), peak |τ| / limit and whether a limit was reached, on the simulated robot.

    Returns
    -------
    dict
        ``rms``, ``max`` (rad), ``effort_ratio`` (peak |τ| over its limit,
        worst joint), ``saturated`` (fraction of samples at a limit), or
        ``error`` (why it could not run: another robot's joints, no masses, …).
    """
    key = (id(robot), primitive.to_json(), float(speed), int(demo))
    with _LOCK:
        hit = _CACHE.get(key)
    if hit is not None:
        return dict(hit)
    from app.execute.metrics import tracking_metrics
    from app.execute.plan import execute_offline

    try:
        sim = _sim_for(robot)
        with _LOCK:  # one SimRobot per robot: its MuJoCo data is not shared between threads
            plan, tr = execute_offline(primitive, sim, speed=speed, demo=demo)
        rows = plan.part("primitive")
        m = tracking_metrics(tr.q_cmd[rows], tr.q[rows], tr.effort[rows], tr.effort_limits)
        out: dict[str, Any] = {"rms": m.rms_all, "max": m.max_all, "effort_ratio": m.effort_ratio,
                               "saturated": m.saturated}
    except ValueError as exc:
        out = {"error": str(exc)}
    with _LOCK:
        if len(_CACHE) >= _MAX_CACHE:
            _CACHE.clear()
        _CACHE[key] = dict(out)
    return out
