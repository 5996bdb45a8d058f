"""The Execute tab's shared side: the target (in-process simulated robot or a real one), one
motion at a time, owned by the browser tab that pressed Run, stored as a recording when it ends.

No numerics here: planning, streaming and stopping are :mod:`app.execute`'s
(:func:`~app.execute.stream.prepare_run`, :meth:`~app.execute.stream.Run.execute`);
this module runs them on a thread and stores what the robot did
(:meth:`app.store.Store.add_execution`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ExecuteTarget", "ExecutionController", "Busy"]


class Busy(ValueError):
    """Another tab controls the robot (or a motion is running)."""


@dataclass
class ExecuteTarget:
    """Where Run sends setpoints: ``kind`` "sim" (in-process) or "robot" (``--allow-motion``)."""

    kind: str
    host: str
    port: int
    server: Any = None  # the in-process SimRobotServer

    @property
    def label(self) -> str:
        if self.kind == "sim":
            return f"simulated {getattr(self.server.sim.robot, 'name', 'robot')} (in-process, udp://{self.host}:{self.port})"
        return f"robot at udp://{self.host}:{self.port} (--allow-motion)"

    @property
    def where(self) -> str:
        return "sim" if self.kind == "sim" else f"udp://{self.host}:{self.port}"

    def pose(self, robot: Any) -> np.ndarray:
        """The last known pose, rad (robot order): the simulated arm's, else the robot's home."""
        if self.server is not None:
            return np.asarray(self.server.sim.q, dtype=np.float64).copy()
        return np.asarray(robot.home, dtype=np.float64).copy()

    def close(self) -> None:
        if self.server is not None:
            self.server.close()


class ExecutionController:
    """One motion at a time for the whole dashboard.

    Parameters
    ----------
    store : Store
    robot : Robot
    target : ExecuteTarget
    """

    def __init__(self, store: Any, robot: Any, target: ExecuteTarget) -> None:
        self.store = store
        self.robot = robot
        self.target = target
        self._lock = threading.Lock()
        self.owner: Any = None  # the view that pressed Run
        self._stop: threading.Event | None = None
        self._thread: threading.Thread | None = None
        self.partial: Any = None  # the running motion's rows so far (RunResult)
        self.last: dict[str, Any] | None = None  # the last motion's outcome

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def run(self, owner: Any, primitive: Any, *, primitive_id: int | None, speed: float, demo: int = 0,
            on_done: Callable[[dict[str, Any]], None] | None = None) -> None:
        """Prepare (every refusal raises ValueError before motion) and stream on a thread."""
        from app.execute.stream import RunOptions, RunRefused, prepare_run

        with self._lock:
            if self.running:
                raise Busy("a motion is running (from "
                           + ("this tab" if self.owner is owner else "another tab") + "); Stop it first")
            try:
                prepared = prepare_run(primitive, self.robot, self.target.host, self.target.port,
                                       RunOptions(speed=speed, demo=demo))
            except RunRefused as exc:
                raise ValueError(str(exc)) from None
            self.owner, self._stop, self.partial = owner, threading.Event(), None
            stop = self._stop

            def body() -> None:
                outcome: dict[str, Any]
                try:
                    res = prepared.execute(stop=stop, on_tick=self._tick)
                    outcome = self._store(res, primitive, primitive_id, speed, demo)
                except Exception as exc:  # noqa: BLE001 - reported to the tab, never into viser
                    outcome = {"status": "failed", "message": f"{type(exc).__name__}: {exc}"}
                self.last = outcome
                if on_done is not None:
                    on_done(outcome)

            self._thread = threading.Thread(target=body, name="lsdp-execute", daemon=True)
            self._thread.start()

    def _tick(self, rows: int, partial: Any) -> None:
        self.partial = partial  # read by the tab's plot thread; nothing else on the 500 Hz thread

    def stop(self, requester: Any, *, force: bool = False) -> bool:
        """Stop the running motion; only its owner (or ``force``: shutdown) may. True when stopping."""
        if not self.running or self._stop is None:
            return False
        if requester is not self.owner and not force:
            raise Busy("this motion was started in another tab: only that tab can stop it")
        self._stop.set()
        return True

    def owner_gone(self, view: Any) -> None:
        """A tab closed: if it owned the motion, stop as with Stop."""
        if self.owner is view:
            self.stop(view)

    def wait(self, timeout: float = 30.0) -> bool:
        """Block until no motion runs (tests); True when idle."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout)
        return not self.running

    def _store(self, res: Any, primitive: Any, primitive_id: int | None, speed: float, demo: int) -> dict[str, Any]:
        from app.execute.plant import effort_limits_of
        from app.execute.record import execution_record

        out: dict[str, Any] = {"status": res.status, "message": res.message, "rows": int(res.t.size)}
        done = execution_record(res, self.robot.joint_names, effort_limits_of(self.robot),
                                name=f"execution {primitive.method} ×{speed:g} {time.strftime('%H:%M:%S')}",
                                source=f"execution on {self.target.where}")
        if done is None:
            out["message"] += "; nothing measured, not stored"
            return out
        eid, rid = self.store.add_execution(done.recording, primitive_id=primitive_id, q_cmd=done.q_cmd,
                                            phase=done.phase, speed=speed, target=self.target.where,
                                            status=res.status, message=res.message, method=primitive.method,
                                            demo=demo, effort=done.effort, metrics=done.metrics)
        out.update(execution_id=eid, recording_id=rid, metrics=done.metrics)
        return out

    def close(self) -> None:
        """Stop any motion (jerk-limited), wait for it, release the target."""
        self.stop(None, force=True)
        self.wait(5.0)
        self.target.close()
