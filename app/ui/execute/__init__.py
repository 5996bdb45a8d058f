"""The Execute tab: run a primitive on the simulated robot (``--sim-robot``) or a real one
(``--allow-motion udp://HOST:PORT``), watch commanded vs measured, store what the arm did.

:func:`add_options` adds the two options to ``lsdp serve``; :func:`start_for`
makes the target and registers the tab (returns a handle to close).
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_options", "start_for", "ExecuteHandle"]


def add_options(p: argparse.ArgumentParser) -> None:
    """``--sim-robot`` and ``--allow-motion`` for ``lsdp serve``."""
    p.add_argument("--sim-robot", action="store_true",
                   help="run a simulated robot in-process (MuJoCo) as the Execute tab's target")
    p.add_argument("--allow-motion", metavar="udp://HOST:PORT", default=None,
                   help="let the Execute tab move the real robot behind this bridge (nothing moves a real "
                        "robot without it)")


class ExecuteHandle:
    """The Execute tab's target and controller; :meth:`close` stops any motion and the simulated robot."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller

    def close(self) -> None:
        self.controller.close()


def start_for(dashboard: Any, args: argparse.Namespace, *, plant: str = "pd") -> ExecuteHandle | None:
    """Make the target named by ``args`` and register the Execute tab (None when neither option is given).

    Raises
    ------
    ValueError
        A bad ``--allow-motion`` address, both options at once, or a robot the simulation cannot build.
    """
    sim, real = bool(getattr(args, "sim_robot", False)), getattr(args, "allow_motion", None)
    if not sim and real is None:
        return None
    if sim and real is not None:
        raise ValueError("--sim-robot and --allow-motion: choose one target")
    from app.ui.execute.panel import ExecutePanel
    from app.ui.execute.state import ExecuteTarget, ExecutionController

    ctx = dashboard.ctx
    if sim:
        from app.execute.server import SimRobotServer
        from app.execute.sim import SimRobot

        server = SimRobotServer(SimRobot(ctx.robot, plant=plant), port=0).start()  # type: ignore[arg-type]
        target = ExecuteTarget("sim", *server.address, server=server)
    else:
        from app.execute.service import parse_target

        host, port = parse_target(str(real), "--allow-motion")
        target = ExecuteTarget("robot", host, port)
    controller = ExecutionController(ctx.store, ctx.robot, target)
    ctx.register_panel("execute", "Execute", lambda view: ExecutePanel(view, controller), icon="ROBOT",
                       order=46)
    return ExecuteHandle(controller)
