"""The Improve tab's widgets and their callbacks (see :mod:`app.ui.improve`)."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from app.ui.improve.state import TaskChoice, curve_arrays, curve_rows, ranked_lines, result_line
from app.ui.common.plots import PLOT_PADDING

__all__ = ["ImprovePanel", "GHOST_INTERVAL_S"]

#: At most one live ghost (the best rollout so far) per this many seconds while a search runs [s].
GHOST_INTERVAL_S = 0.5

_KINDS = {"Via-point (drag it in 3D)": "viapoint", "Serve (ball flight)": "serve"}
_MODES = ("top", "bottom", "random", "all")


class ImprovePanel:
    """Task, parameters, budget, Improve / Cancel, the live curve, Accept."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self._lock = threading.RLock()
        self.choice = TaskChoice()
        self.run_id: int | None = None          # the running / last improve run
        self.parent_run: int | None = None
        self.result: Any = None
        self.points: list[tuple[int, float, float]] = []   # (rollout, cost, best cost), the CSV's rows
        self.live_ghosts: list[tuple[int, Any]] = []       # (rollouts done, primitive) shown while searching
        self._parent_prim: Any = None
        self._pending: tuple[int, Any] | None = None       # the newest best, not yet shown (throttled)
        self._ghost_at = 0.0
        self._ghost_cost = float("inf")
        self._control: Any = None
        self._drawn: list[Any] = []
        gui, guard = view.gui, view.guard
        self.status = gui.add_markdown("*Show a trained primitive (Train tab) to improve it.*")
        with gui.add_folder("Task", expand_by_default=True):
            self.kind = gui.add_dropdown("Task", tuple(_KINDS), initial_value=next(iter(_KINDS)))
            self.time = gui.add_slider("Via-point time [s]", min=0.0, max=1.0, step=0.002, initial_value=0.5)
            self.tolerance = gui.add_number("Tolerance [cm]", 1.0, min=0.1, max=50.0, step=0.1)
            self.place = gui.add_button("Place via-point at the racket",
                                        hint="Put the 3D handle at the racket at that time, 5 cm above; "
                                             "then drag it where the racket should pass.")
            self.point_line = gui.add_markdown("")
        with gui.add_folder("Parameters", expand_by_default=True):
            self.mode = gui.add_dropdown("Parameters", _MODES, initial_value="top")
            self.k = gui.add_slider("K", min=1, max=2, step=1, initial_value=1)
            self.order = gui.add_dropdown("Order", ("entry", "contribution"), initial_value="entry")
            self.with_basis = gui.add_checkbox("Also centres and widths", False)
            self.ranked = gui.add_markdown("")
        with gui.add_folder("Search", expand_by_default=True):
            self.method = gui.add_dropdown("Method", ("cma", "pibb"), initial_value="cma")
            self.rollouts = gui.add_number("Rollouts", 300, min=10, max=100_000, step=10)
            self.seed = gui.add_number("Seed", 0, min=0, max=2**31 - 1, step=1)
            self.start = gui.add_button("Improve", disabled=True)
            self.cancel = gui.add_button("Cancel", disabled=True)
            self.progress = gui.add_progress_bar(0.0, animated=False, visible=False)
            self.curve = gui.add_uplot(
                data=(np.array([0.0, 1.0]), np.array([np.nan, np.nan]), np.array([np.nan, np.nan])),
                series=({"label": "rollout"},
                        {"label": "cost", "stroke": "rgba(130,130,130,0.7)", "width": 0.5,
                         "points": {"show": True, "size": 3}},
                        {"label": "best cost", "stroke": "rgb(40,120,255)", "width": 2}),
                title="learning curve", legend={"show": False}, aspect=1.8, visible=False, padding=PLOT_PADDING,
                scales={"x": {"time": False}}, axes=({"label": "rollout"}, {"label": "cost"}))
            self.result_md = gui.add_markdown("")
            self.accept = gui.add_button("Accept", disabled=True,
                                         hint="Keep the improved primitive as a new version (pinned, "
                                              "named after its parent)")
        self.kind.on_update(guard(lambda _e: self._on_kind()))
        self.place.on_click(guard(lambda _e: self.place_viapoint(), title="Not placed"))
        for h in (self.mode, self.k, self.order):
            h.on_update(guard(lambda _e: self._show_ranked()))
        self.start.on_click(guard(lambda e: self.start_search(client=e.client), title="Not started"))
        self.cancel.on_click(guard(lambda _e: self.cancel_search(), title="Not cancelled"))
        self.accept.on_click(guard(lambda _e: self.accept_result(), title="Not accepted"))
        view.on_selection(lambda: view.run_guarded(self.refresh))
        self._unsubscribe = view.jobs.subscribe(self._on_event) if view.jobs is not None else None
        self.refresh()

    # ------------------------------------------------------------------ the parent
    def parent(self) -> tuple[int | None, Any]:
        """(run id, primitive) of the run the view shows."""
        run_id = self.view.selection().run_id
        if run_id is None:
            return None, None
        try:
            return run_id, self.view.store.primitive_for_run(int(run_id))
        except KeyError:
            return None, None

    def refresh(self) -> None:
        run_id, prim = self.parent()
        ok = prim is not None and prim.method != "dmp" and prim.n_features > 0
        with self.view.atomic():
            if not ok:
                self.status.content = "*Show a trained LSDP / cLSDP / ridge primitive to improve it.*"
                self.start.disabled = True
                return
            self.status.content = f"Improving run **#{run_id}** ({prim.method}, {prim.n_features} features)"
            self.time.min, self.time.max = float(prim.t_start), float(prim.t_end)
            if not prim.t_start <= self.time.value <= prim.t_end:
                self.time.value = 0.5 * (prim.t_start + prim.t_end)
            self.k.max = max(2, prim.n_features)
            self.k.value = min(int(self.k.value), prim.n_features)
            self.start.disabled = self.run_id is not None and self.result is None
        self._show_ranked()

    def _on_kind(self) -> None:
        self.choice.kind = _KINDS[str(self.kind.value)]
        via = self.choice.kind == "viapoint"
        for h in (self.time, self.tolerance, self.place, self.point_line):
            h.visible = via
        if self._control is not None:
            self._control.visible = via

    def features(self, prim: Any) -> list[int]:
        """The searched features as --params chooses them (ranked order from the model file)."""
        from app.jobs.improve import chosen_features

        return chosen_features(prim, self.params(prim), str(self.order.value), int(self.seed.value))

    def params(self, prim: Any) -> str:
        mode = str(self.mode.value)
        return "all" if mode == "all" else f"{mode}:{min(int(self.k.value), prim.n_features)}"

    def _show_ranked(self) -> None:
        _, prim = self.parent()
        if prim is None or prim.method == "dmp" or prim.n_features == 0:
            self.ranked.content = ""
            return
        from app.jobs.improve import ranked_features

        order = ranked_features(prim, str(self.order.value))
        chosen = set(self.features(prim))
        self.ranked.content = ranked_lines(order, chosen, [float(c) for c in prim.centers[0]])

    # ------------------------------------------------------------------ the via-point handle
    def place_viapoint(self, offset: tuple[float, float, float] = (0.0, 0.0, 0.05)) -> list[float]:
        """Put the transform control at the racket at the chosen time (+ offset); returns the point."""
        _, prim = self.parent()
        if prim is None:
            raise ValueError("no primitive shown")
        t = float(self.time.value)
        pos = self.view.robot.fk_path(prim.evaluate(np.array([t])), "racket")[0] + np.asarray(offset)
        self.set_point(pos.tolist())
        scene = self.view.target.scene
        if self._control is None:
            self._control = scene.add_transform_controls("/improve/viapoint", scale=0.25,
                                                         disable_rotations=True, position=tuple(pos))

            @self._control.on_update
            def _moved(_e: Any) -> None:
                self.set_point([float(x) for x in self._control.position])
        else:
            self._control.position = tuple(pos)
        return self.choice.point

    def set_point(self, point: list[float]) -> None:
        with self._lock:
            self.choice.point = [float(x) for x in point]
        self.point_line.content = "via-point: (" + ", ".join(f"{x:.3f}" for x in self.choice.point) + ") m"

    # ------------------------------------------------------------------ the search
    def start_search(self, client: Any = None) -> int:
        """Queue the improve job for the shown run; returns its run id."""
        from app.jobs.improve import submit_improve

        if self.view.jobs is None:
            raise ValueError("no worker: the dashboard runs without a job manager")
        run_id, prim = self.parent()
        if prim is None:
            raise ValueError("no trained run shown")
        with self._lock:
            self.choice.time = float(self.time.value)
            self.choice.tolerance = float(self.tolerance.value) / 100.0
            if self.choice.kind == "viapoint" and self._control is None:
                self.place_viapoint()
            task = self.choice.to_task()
        with self._lock:   # held while queueing: the job's first events wait until they are known as ours
            new = submit_improve(self.view.jobs, int(run_id), task, params=self.params(prim),
                                 order=str(self.order.value), with_basis=bool(self.with_basis.value),
                                 method=str(self.method.value), rollouts=int(self.rollouts.value),
                                 seed=int(self.seed.value), robot=self.view.robot.name)
            self.run_id, self.parent_run, self.result, self.points = new, int(run_id), None, []
            self._parent_prim, self._pending, self._ghost_at, self.live_ghosts = prim, None, 0.0, []
            self._ghost_cost = float("inf")
        with self.view.atomic():
            self.start.disabled, self.cancel.disabled, self.accept.disabled = True, False, True
            self.progress.value, self.progress.visible = 0.0, True
            self.result_md.content = f"*Searching (run #{new}) …*"
            self._draw_curve()
        return new

    def cancel_search(self) -> None:
        with self._lock:
            run_id = self.run_id
        if run_id is not None and self.view.jobs is not None:
            self.view.jobs.cancel(run_id)

    def _draw_curve(self) -> None:
        with self._lock:
            xs, cs, bs = curve_arrays(self.points)
        self.curve.data = (np.array(xs), np.array(cs), np.array(bs))  # type: ignore[assignment]
        self.curve.visible = True

    def _live_ghost(self, event: dict[str, Any]) -> None:
        """Play the best rollout so far as the ghost, at most every GHOST_INTERVAL_S (the newest waits)."""
        from app.jobs.improve import best_so_far

        with self._lock:
            parent = self._parent_prim
            detail, best = event.get("detail"), event.get("cost")
            if (parent is not None and detail and detail.get("best_x") is not None and best is not None
                    and best < self._ghost_cost):        # a better rollout than the ghost shown or waiting
                self._ghost_cost = float(best)
                self._pending = (int(detail["first_rollout"]) + len(detail.get("costs") or []) - 1, detail)
            now = time.monotonic()
            if self._pending is None or now - self._ghost_at < GHOST_INTERVAL_S:
                return
            done, detail = self._pending
            self._pending, self._ghost_at = None, now
        prim = best_so_far(parent, detail)
        self.view.show_primitive(prim, self.parent_run)
        with self._lock:
            self.live_ghosts = [*self.live_ghosts[-4:], (done, prim)]

    def _on_event(self, event: dict[str, Any]) -> None:
        with self._lock:
            mine = self.run_id is not None and event.get("run_id") == self.run_id
        if not mine:
            return
        kind = event.get("kind")
        if kind == "progress":
            with self._lock:
                self.points.extend(curve_rows(event.get("detail")))
            with self.view.atomic():
                if event.get("progress") is not None:
                    self.progress.value = float(np.clip(event["progress"], 0.0, 100.0))
                self._draw_curve()
            self._live_ghost(event)
            return
        if kind not in ("done", "failed", "cancelled"):
            return
        with self.view.atomic():
            self.progress.visible = False
            self.cancel.disabled = True
            self.start.disabled = False
        if kind != "done":
            self.result_md.content = f"*Run #{self.run_id} {kind}: {event.get('message') or ''}*"
            with self._lock:
                self.run_id = None
            return
        # the live events skip some updates (the worker sends a few a second): the whole curve from the run
        history = self.view.store.get_run(int(self.run_id)).history  # type: ignore[arg-type]
        with self._lock:
            self.points = [row for h in history for row in curve_rows(h.get("detail"))]
        with self.view.atomic():
            self._draw_curve()
        self.show_result(int(self.run_id))  # type: ignore[arg-type]

    def show_result(self, run_id: int) -> None:
        """Show the improved primitive as the ghost (the serve: its ball flight and landing)."""
        prim = self.view.store.primitive_for_run(run_id)
        prov = prim.metrics.get("improvement", {}) if prim is not None else {}
        self.result_md.content = result_line(prov)
        self.view.show_primitive(prim, run_id)
        self._draw_ball(prov)
        self.accept.disabled = False
        with self._lock:  # published last: whoever sees it sees the ghost and the line too
            self.result = prim

    def _draw_ball(self, prov: dict[str, Any]) -> None:
        scene = self.view.target.scene
        for h in self._drawn:
            try:
                h.remove()
            except Exception:
                pass
        self._drawn = []
        path = prov.get("ball_path")
        if path:
            pts = np.asarray(path, dtype=np.float32)
            self._drawn.append(scene.add_point_cloud("/improve/ball", points=pts, colors=(250, 140, 20),
                                                     point_size=0.012))
        if prov.get("landing") is not None:
            self._drawn.append(scene.add_icosphere("/improve/landing", radius=0.03, color=(220, 30, 30),
                                                   position=tuple(float(x) for x in prov["landing"])))

    def accept_result(self) -> int:
        """Keep the improved primitive: a new version of its run whose ``lineage`` says it was accepted
        (and names the parent's stored primitive), pinned and named after its parent; returns the run id."""
        from dataclasses import replace

        with self._lock:
            run_id, parent, prim = self.run_id, self.parent_run, self.result
        if run_id is None or prim is None:
            raise ValueError("nothing to accept: run a search first")
        store = self.view.store
        lineage = dict(prim.lineage or {})
        lineage["parent"] = {**lineage.get("parent", {}), "run_id": int(parent)}
        ids = [p.id for p in store.list_primitives() if p.run_id == parent]
        if ids:
            lineage["parent"]["primitive_id"] = int(max(ids))
        lineage["accepted"] = {"run_id": int(run_id), "time": time.time()}
        accepted = replace(prim, lineage=lineage)     # validated by the primitive (app.core.model.lineage)
        store.save_primitive(run_id, accepted)
        store.rename_run(run_id, f"improved from #{parent} (accepted)")
        store.note_run(run_id, f"accepted improvement of run #{parent}: "
                               + result_line(prim.metrics.get("improvement", {})).replace("**", ""))
        store.pin_run(run_id, True)
        with self._lock:
            self.result = accepted
        self.accept.disabled = True
        self.view.notify("Accepted", f"Run #{run_id}: a new version of run #{parent}", color="green")
        return int(run_id)

    def close(self) -> None:
        if self._unsubscribe is not None:
            try:
                self._unsubscribe()
            except Exception:
                pass
            self._unsubscribe = None
