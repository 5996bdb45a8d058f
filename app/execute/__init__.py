"""Executing primitives on a robot: the simulated robot (MuJoCo), the setpoint/state
protocol, streaming with a jerk-limited approach and stop, and the watchdog.

MuJoCo and ruckig load on first use of a name that needs them.

>>> from app.execute import SimRobot          # doctest: +SKIP
>>> SimRobot(get_robot("wam7")).track(t, q, qd, qdd).error   # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.execute.plant import Plant, build_plant
    from app.execute.sim import SimRobot, Tracking

_LAZY = {
    "Plant": "app.execute.plant",
    "build_plant": "app.execute.plant",
    "SimRobot": "app.execute.sim",
    "Tracking": "app.execute.sim",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = sorted(_LAZY)
