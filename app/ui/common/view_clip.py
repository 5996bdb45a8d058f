"""Building what a tab plays (a mixin of :class:`~app.ui.common.view.ClientView`).

For the view's selection (a recording, or one demonstration's window) this
builds the :class:`~app.ui.common.state.Clip`: the robot's joint trajectory, the
racket paths, the ball observations in the window, and up to four ghosts
(the pinned or latest primitive, then the extra compared runs), each
evaluated on the clip's times; then installs it (scene traces, plots, time
slider, player). It reads the view's private state (``_rec_id``,
``_demo_id``, ``_pinned``, ``_extra_ghosts``) and is only ever called with
the view's lock held.
"""

from __future__ import annotations

import collections
import dataclasses
import traceback
from typing import Any

import numpy as np

from app.ui.common.clips import (
    balls_in_window,
    demo_column,
    display_acceleration,
    evaluate_on,
    to_robot_order,
)
from app.ui.common.state import Clip, empty_clip

__all__ = ["ClipBuilding"]


class ClipBuilding:
    """The clip building of a :class:`~app.ui.common.view.ClientView` (see the module docstring)."""

    def _rebuild_clip(self, *, rewind: bool) -> None:
        """Build the clip for the current selection (caller holds the lock)."""
        ctx, robot = self.ctx, self.robot
        rec_id, demo_id = self._rec_id, self._demo_id
        if rec_id is None:
            self._balls_shown = None
            self._install(empty_clip(robot.n_joints, robot.home), None, rewind=rewind)
            return
        rec = ctx.get_recording(rec_id)
        self._balls_shown = rec.balls is not None and len(rec.balls) > 0
        try:
            if demo_id is None:
                t = rec.t - rec.t[0]
                q = to_robot_order(rec.q, rec.joint_names, robot, f"recording {rec_id}")
                start, stop = 0, rec.n_samples
                label = f"{rec.name or 'recording'} (whole recording)"
                demo = None
            else:
                demo = _window_of(rec, rec_id, demo_id, self.store)
                self._window = (demo.start, demo.stop)
                t = np.asarray(demo.t, dtype=np.float64)
                q = to_robot_order(demo.q, demo.joint_names, robot, f"demonstration {demo_id}")
                start, stop = demo.start, demo.stop
                label = f"demo {demo_id} of {rec.name or 'recording'}"
        except ValueError as err:
            # a recording of another robot (e.g. a WAM session opened with --urdf):
            # it stays in the store; the robot waits at home and the status says why
            clip = dataclasses.replace(
                empty_clip(robot.n_joints, robot.home),
                label=f"cannot play {rec.name or 'this recording'} on this robot: {err}",
            )
            self._install(clip, None, rewind=rewind)
            return
        balls = balls_in_window(rec, start, stop)
        path = ctx.fk_path(("demo", rec_id, demo_id, start, stop), q)

        # The primitive: pinned by show_primitive, else the latest stored one.
        prim, run_id = (None, None)
        if self._pinned is not None:
            prim, run_id = self._pinned
        elif demo is not None:
            run_id = self.latest_run()
            if run_id is not None:
                try:
                    prim = ctx.primitive(run_id)  # (shared cache: a run's primitive never changes)
                except Exception:
                    prim = None
        candidates: list[tuple[Any, int | None]] = [] if prim is None else [(prim, run_id)]
        if demo is not None:
            for rid in self._extra_ghosts:
                if rid != run_id:
                    p = self.ctx.primitive(rid)
                    if p is not None:
                        candidates.append((p, rid))
        window = (rec_id, demo_id, start, stop)
        ghosts: list[dict[str, Any]] = []
        for k, (p, rid) in enumerate(candidates[:4]):
            try:
                j = self._column(p, rid, demo) if demo is not None else 0
                gq, gacc = self._part(("ghost", id(p), window, j), lambda p=p, j=j: evaluate_on(p, t, j, robot), p)
            except Exception as err:
                if k == 0:
                    self.notify("Cannot show the primitive", str(err), color="red")
                continue
            ghosts.append({
                "run_id": rid, "q": gq, "acc": gacc, "primitive": p,
                "label": (f"run #{rid} " if rid is not None else "") + str(p.method),
                "path": ctx.fk_path(("prim", id(p), rec_id, demo_id, start, stop), gq),
            })
        if not ghosts:  # an execution on a robot: the ghost is what was commanded
            commanded = self._commanded_ghost(rec, rec_id, demo_id, start, stop, t)
            if commanded is not None:
                ghosts.append(commanded)
        prim_label = ""
        if ghosts and ghosts[0]["run_id"] is None and ghosts[0]["label"] == "commanded":
            prim_label = " · ghost: the commanded positions"
        elif ghosts:
            prim_label = f" · ghost: {prim.method}" + (f" (run {run_id})" if run_id is not None else "")
            if len(ghosts) > 1:
                prim_label += f" + {len(ghosts) - 1} more"
        if self._pinned is None:
            self._shown_run = run_id
        q_ghost = ghosts[0]["q"] if ghosts else None
        # (a run's ghost on this window, the demonstration's own track and accelerations:
        # made once while the window stays, e.g. for every Add / Remove of a ghost)
        body_track, acc_demo = self._part(("demo", window), lambda: (self.scene.body.track(q),
                                                                    display_acceleration(t, q)))
        self.scene.ensure_ghosts(len(ghosts))
        tracks = (body_track, [self._part(("track", k, id(g["primitive"]), window),
                                          lambda k=k, g=g: self.scene.ghosts[k].track(g["q"]), g["primitive"])
                               for k, g in enumerate(ghosts)])
        clip = Clip(
            t=t, q=q, q_ghost=q_ghost, path=path,
            ghost_path=ghosts[0]["path"] if ghosts else None, balls=balls,
            label=label + prim_label, recording_id=rec_id, demo_id=demo_id,
            extras={"tracks": tracks, "ghosts": ghosts},
        )
        self._install(clip, (acc_demo, ghosts), rewind=rewind)

    def _commanded_ghost(self, rec: Any, rec_id: int, demo_id: int | None, start: int, stop: int,
                         t: np.ndarray) -> dict[str, Any] | None:
        """The ghost of a recording that is an execution (app.store executions): the
        positions commanded to the robot on the clip's samples; None for any other recording."""
        find = getattr(self.store, "execution_for_recording", None)
        if find is None:
            return None
        try:
            info = find(rec_id)
            if info is None or info.q_cmd is None or info.q_cmd.shape[0] != rec.n_samples:
                return None
            gq = to_robot_order(info.q_cmd[start:stop], rec.joint_names, self.robot, f"execution {info.id}")
        except (KeyError, ValueError):
            return None
        owner = ("execution", int(info.id))
        return {"run_id": None, "q": gq, "acc": display_acceleration(t, gq), "primitive": owner,
                "label": "commanded", "path": self.ctx.fk_path(("commanded", int(info.id), start, stop), gq)}

    def _part(self, key: tuple[Any, ...], make: Any, owner: Any = None) -> Any:
        """``make()`` kept for ``key`` among this view's last few clip parts (a
        demonstration window's samples never change; a primitive object neither).
        ``owner``: the object whose ``id`` is in ``key``, kept with the value (its id
        cannot be reused by another object while the part is kept)."""
        parts = self.__dict__.setdefault("_clip_parts", collections.OrderedDict())
        hit = parts.get(key)
        if hit is not None and hit[0] is owner:
            parts.move_to_end(key)
            return hit[1]
        value = make()
        parts[key] = (owner, value)
        while len(parts) > 24:
            parts.popitem(last=False)
        return value

    def _column(self, primitive: Any, run_id: int | None, demo: Any) -> int:
        ids = None
        if run_id is not None:
            try:
                ids = list(self.store.get_run(run_id).demo_ids)
            except Exception:
                ids = None
        return demo_column(primitive, ids, self._demo_id, demo)

    def _install(self, clip: Clip, acc: tuple[Any, Any] | None, *, rewind: bool) -> None:
        """Show a new clip: static scene content and plots first, then swap
        it in for the player (so an installed clip is fully shown)."""
        if self.closed:
            return
        ghosts = clip.extras.get("ghosts") or []
        self.scene.set_traces(clip.path, [g["path"] for g in ghosts])
        self.scene.set_balls(clip.balls)
        self.scene.show_ghosts(len(ghosts))
        acc_demo = acc[0] if acc is not None else None
        self.plots.set_curves(clip.t, clip.q, acc_demo=acc_demo,
                              ghosts=[(g["label"], g["q"], g["acc"]) for g in ghosts])
        duration = clip.duration
        self.time_slider.max = max(round(duration, 2), 0.01)
        self.player.set_duration(duration, rewind=rewind)
        self.status.content = f"{_md(clip.label)} · {duration:.2f} s"
        self._clip = clip
        self.player.request_render()
        if ghosts and self.client is not None:  # a tab that shows a ghost may compare next
            self.scene.prewarm_ghosts()
        for cb in list(self._clip_listeners):
            try:
                cb()
            except Exception:
                traceback.print_exc()

    def _update_all_traces(self) -> None:
        """Faint traces of every demonstration of the selected recording."""
        if not self.show_all.value:
            self.scene.set_all_traces(None)
            return
        with self.lock:
            if self._all_paths is None and self._rec_id is not None:
                paths = []
                for d in self.store.list_demonstrations(self._rec_id):
                    demo = self.store.get_demonstration(d.id)
                    try:
                        q = to_robot_order(demo.q, demo.joint_names, self.robot, f"demonstration {d.id}")
                    except ValueError:  # another robot's recording: no trace
                        continue
                    p = self.ctx.fk_path(("demo", self._rec_id, d.id, demo.start, demo.stop), q)
                    if p is not None:
                        paths.append(p)
                self._all_paths = paths
            paths = self._all_paths
        self.scene.set_all_traces(paths)


def _window_of(rec: Any, rec_id: int, demo_id: int, store: Any) -> Any:
    """Demonstration ``demo_id`` as ``store.get_demonstration`` gives it, cut from
    the cached recording ``rec`` (its window from the store's cached listing: no
    blob read while a callback waits)."""
    from app.data.segment import cut

    info = next((d for d in store.list_demonstrations(rec_id) if d.id == demo_id), None)
    if info is None or info.stop > rec.n_samples:
        return store.get_demonstration(demo_id)  # (not of this recording, or gone: the store says so)
    return cut(rec, info.start, info.stop, recording_id=int(rec_id))


def _md(text: str) -> str:
    from app.ui.common.text import escape_md

    return escape_md(text)
