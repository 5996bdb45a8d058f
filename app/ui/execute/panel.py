"""The Execute tab of one browser tab: choose a primitive and a speed, see the approach, Run / Stop.

- **Target**: the in-process simulated robot (``lsdp serve --sim-robot``) or
  the robot named with ``--allow-motion udp://HOST:PORT``.
- **Primitive**: the runs with a primitive (default: the one on the ghost).
- **Speed** (0.1–1): time scaling of the primitive.
- **Show approach**: the racket path of the jerk-limited approach from the
  robot's last known pose, drawn in the scene before anything moves.
- **Run** / **Stop** (also **Esc**): only the tab that pressed Run controls the
  motion; closing that tab stops it.
- The live plots: commanded vs measured for one joint, the tracking error.
  When the motion ends it is stored as a recording linked to its primitive
  (Recordings tab: the robot plays what the arm did).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from app.ui.execute.plots import TrackingPlots
from app.ui.execute.state import ExecutionController

__all__ = ["ExecutePanel"]

#: seconds between two plot updates while a motion runs
PLOT_PERIOD_S = 0.2
_NONE = "—"


class ExecutePanel:
    """Widgets of the Execute tab of one view; build inside the tab's context."""

    def __init__(self, view: Any, controller: ExecutionController) -> None:
        self.view = view
        self.controller = controller
        self.store = view.store
        gui = view.gui
        self._labels: dict[str, tuple[int, int]] = {}  # label -> (run id, primitive id)
        self._closed = False
        gui.add_markdown(f"**Target:** {controller.target.label}")
        self.primitive = gui.add_dropdown("Primitive", (_NONE,), initial_value=_NONE,
                                          hint="The run whose primitive Run executes (default: the ghost's)")
        self.speed = gui.add_slider("Speed", min=0.1, max=1.0, step=0.05, initial_value=1.0,
                                    hint="Time scaling: 0.5 takes twice as long with a quarter of the accelerations")
        self.show_approach = gui.add_button("Show approach", hint="Draw the approach from the robot's pose")
        self.buttons = gui.add_button_group("Motion", ("Run", "Stop"))
        self.status = gui.add_markdown("Idle.")
        self.plots = TrackingPlots(gui, tuple(view.robot.joint_names))
        self.show_approach.on_click(view.guard(lambda e: self.preview(), title="No approach"))
        self.buttons.on_click(view.guard(self._on_button, title="Not run"))
        self._esc = None
        try:
            self._esc = gui.add_command("Stop the robot", hotkey="escape")
            self._esc.on_trigger(lambda e: view.run_guarded(lambda: self.stop(), getattr(e, "client", None),
                                                            title="Not stopped"))
        except (AttributeError, TypeError, ValueError):  # a viser without the command palette
            pass
        self._approach = None
        self._thread = threading.Thread(target=self._loop, name="lsdp-execute-plot", daemon=True)
        self.refresh_primitives()
        self._thread.start()

    # ------------------------------------------------------------------ choices
    def refresh_primitives(self) -> None:
        """Fill the Primitive dropdown from the store; select the ghost's run when it has one."""
        labels: dict[str, tuple[int, int]] = {}
        for info in self.store.list_primitives():
            if info.run_id is None:
                continue
            labels.setdefault(f"#{info.run_id} {info.method}", (int(info.run_id), int(info.id)))
        self._labels = labels
        options = tuple(labels) or (_NONE,)
        ghost = next((r for r in self.view.ghost_runs() if r is not None), None)
        pick = next((k for k, (rid, _) in labels.items() if rid == ghost), options[0])
        self.primitive.options = options
        if self.primitive.value not in options or ghost is not None:
            self.primitive.value = pick

    def chosen(self) -> tuple[Any, int, int]:
        """(primitive, run id, primitive id) of the dropdown's choice; ValueError when none."""
        self.refresh_primitives() if self.primitive.value not in self._labels else None
        if self.primitive.value not in self._labels:
            raise ValueError("no primitive to run yet: train one first")
        run_id, prim_id = self._labels[self.primitive.value]
        return self.store.get_primitive(prim_id), run_id, prim_id

    # ------------------------------------------------------------------ actions
    def preview(self) -> int:
        """Draw the approach's racket path; returns its number of samples."""
        from app.execute.plan import approach_preview

        prim, _, _ = self.chosen()
        robot = self.view.robot
        plan, q_app = approach_preview(prim, robot, self.controller.target.pose(robot), speed=float(self.speed.value))
        path = robot.fk_path(q_app if len(q_app) > 1 else np.vstack([q_app, q_app]))
        segs = np.stack([path[:-1], path[1:]], axis=1) if len(path) > 1 else np.zeros((0, 2, 3))
        if self._approach is not None:
            self._approach.remove()
        self._approach = self.view.target.scene.add_line_segments(
            "/execute/approach", points=segs.astype(np.float32), colors=(255, 170, 0), thickness=0.004)
        self.status.content = (f"Approach {len(q_app) / 500.0:.2f} s from the robot's pose, then the primitive "
                               f"{plan.t[plan.part('primitive')].size / 500.0:.2f} s at speed {float(self.speed.value):g}.")
        return len(q_app)

    def _on_button(self, event: Any) -> None:
        which = str(getattr(getattr(event, "target", None), "value", None) or self.buttons.value)
        if which == "Stop":
            self.stop()
        else:
            self.run()

    def run(self) -> None:
        """Start the motion (ValueError: a notification naming the refusal)."""
        prim, run_id, prim_id = self.chosen()
        self.controller.run(self.view, prim, primitive_id=prim_id, speed=float(self.speed.value),
                            on_done=self._done)
        self.status.content = f"**Running** #{run_id} {prim.method} at speed {float(self.speed.value):g} … (Esc stops)"

    def stop(self) -> None:
        if not self.controller.stop(self.view):
            self.status.content = "Nothing is moving."
        else:
            self.status.content = "**Stopping** (jerk-limited) …"

    def _done(self, outcome: dict[str, Any]) -> None:
        m = outcome.get("metrics") or {}
        figures = (f" Tracking RMS {1e3 * m['rms']:.2f} mrad, max {1e3 * m['max']:.2f} mrad, peak effort "
                   f"{m['effort_ratio']:.2f} of the limit." if "rms" in m else "")
        stored = (f" Stored as recording {outcome['recording_id']}." if "recording_id" in outcome else "")
        if not self._closed:
            self.status.content = f"**{outcome['status']}**: {outcome['message']}.{figures}{stored}"
            self._draw(self.controller.partial)
        if "recording_id" in outcome:
            self.view.notify_all("Execution stored", f"recording {outcome['recording_id']}: {outcome['status']}")

    # ------------------------------------------------------------------ plots
    def _draw(self, res: Any) -> None:
        if res is None or self._closed:
            return
        self.plots.update(res.t, res.q_cmd, res.q)

    def _loop(self) -> None:
        while not self._closed:
            if self.controller.running and self.controller.owner is not None:
                self._draw(self.controller.partial)
            time.sleep(PLOT_PERIOD_S)

    def close(self) -> None:
        """The tab is gone: a motion it started stops (as with Stop)."""
        self._closed = True
        self.controller.owner_gone(self.view)
