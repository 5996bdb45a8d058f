"""One browser tab's view of the dashboard: :class:`ClientView`.

A view holds what is personal to a tab: the selection (recording,
demonstration), the player (playback time, speed, loop), the shown
primitive, its own GUI (``client.gui``) and 3D scene (``client.scene``) and
the panels built for it. The data (recordings, runs) is shared through the
:class:`~app.ui.context.AppContext`; a change made in any tab, process or
worker reaches every view by the context's store poller.

Panels receive the view. What a panel may use is listed in
:class:`ClientView`'s docstring (the "panel API"); everything else is
private to the view.
"""

from __future__ import annotations

import dataclasses
import threading
import time
import traceback
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app.ui.clips import (
    balls_in_window,
    demo_column,
    display_acceleration,
    evaluate_on,
    to_robot_order,
)
from app.ui.playback import Player
from app.ui.state import Clip, empty_clip

if TYPE_CHECKING:  # pragma: no cover
    from app.ui.context import AppContext, PanelSpec


@dataclass(frozen=True)
class Selection:
    """What a view has selected.

    Attributes
    ----------
    recording_id : int or None
        The selected recording (None: the store is empty).
    demo_id : int or None
        The playing demonstration (None: the whole recording plays).
    demo_ids : tuple of int
        The demonstrations a multi-demonstration method (cLSDP) or a
        comparison uses: the playing one first, then the others chosen.
    run_id : int or None
        The run whose primitive is shown as the ghost (None: none).
    """

    recording_id: int | None
    demo_id: int | None
    demo_ids: tuple[int, ...]
    run_id: int | None


class ClientView:
    """The dashboard as one browser tab sees it.

    Parameters
    ----------
    ctx : AppContext
        The shared state.
    target : viser.ClientHandle or viser.ViserServer
        The tab (``client.gui``/``client.scene``); a ``ViserServer`` gives a
        headless, server-wide view (tests, scripts).
    rate_hz : float
        Playback frame rate (30–60 Hz).
    start_player : bool
        Start the player thread.

    Panel API
    ---------
    ``ctx``, ``store``, ``robot``, ``jobs``, ``server``
        Shared state (``server`` only for ``get_clients``).
    ``gui``, ``target``, ``client``
        This tab's GUI API, its ClientHandle (``client`` None when headless).
    :meth:`add_tab`, :attr:`panels`
        Tabs and the panels built for this view.
    :meth:`selection`, :meth:`selected_recording_id`, :meth:`current_demo_id`,
    :meth:`selected_demo_ids`, :meth:`on_selection`
        The selection, and a callback after it changes.
    :meth:`show_primitive`, :meth:`show_basis`, :meth:`shade`
        Ghost/plots.
    :meth:`notify`, :meth:`notify_all`, :meth:`guard`, :meth:`run_guarded`
        Messages and safe callbacks.
    :meth:`playback_time`, :attr:`player`
        Playback.
    """

    def __init__(
        self,
        ctx: AppContext,
        target: Any,
        *,
        rate_hz: float = 30.0,
        start_player: bool = True,
    ) -> None:
        from app.ui.plots import JointPlots
        from app.ui.recordings import RecordingsPanel
        from app.ui.scene import RobotScene

        self.ctx = ctx
        self.target = target
        self.client = None if isinstance(target, viser.ViserServer) else target
        self.server = ctx.server
        self.store = ctx.store
        self.robot = ctx.robot
        self.jobs = ctx.jobs
        self.upload_limit_bytes = ctx.upload_limit_bytes
        self.gui = target.gui
        self.lock = threading.RLock()
        self.panels: dict[str, Any] = {}
        self._listeners: list[Callable[[], None]] = []
        self._rec_id: int | None = None
        self._demo_id: int | None = None
        self._pinned: tuple[Any, int | None] | None = None  # (primitive, run_id) from show_primitive
        self._shown_run: int | None = None
        self._clip: Clip = empty_clip(ctx.robot.n_joints, ctx.robot.home)
        self._all_paths: list[np.ndarray] | None = None
        self._seen_version = -1
        self._poll_lock = threading.Lock()  # one refresh at a time (poller thread vs callers)
        self._balls_shown: bool | None = None  # has_balls of the recording the clip was built from
        self._last_plot = 0.0
        self._closed = False

        robot = ctx.robot
        self.scene = RobotScene(target, robot)
        gui = self.gui
        self.title = gui.add_markdown("**lsdp-studio** · teach-in dashboard")
        with gui.add_folder("Playback", expand_by_default=True):
            self.play_button = gui.add_button(
                "Play", icon=viser.Icon.PLAYER_PLAY, hint="Play / pause the demonstration and its primitive"
            )
            self.time_slider = gui.add_slider(
                "Time", min=0.0, max=1.0, step=0.01, initial_value=0.0,
                hint="Playback time in seconds; drag to scrub",
            )
            self.speed = gui.add_slider(
                "Speed ×", min=0.25, max=2.0, step=0.25, initial_value=1.0, hint="Playback speed, 0.25× to 2×"
            )
            self.loop = gui.add_checkbox("Loop", True, hint="Start again at the end")
            self.step_buttons = gui.add_button_group("Step one frame", ("◀ back", "forward ▶"))
            self.show_all = gui.add_checkbox(
                "Show all demonstrations", False, hint="Faint racket paths of every demonstration"
            )
            self.status = gui.add_markdown("")
        self.tabs = gui.add_tab_group()
        with self.tabs.add_tab("Recordings", viser.Icon.DATABASE):
            self.recordings = RecordingsPanel(self)
        with self.tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = JointPlots(gui, tuple(robot.joint_names))
        self.panels["recordings"] = self.recordings
        self.panels["plots"] = self.plots

        self.player = Player(
            self._render, on_tick=self._on_tick, on_state=self._on_play_state, rate_hz=rate_hz,
        )
        guard = self.guard
        self.play_button.on_click(guard(lambda _e: self.player.toggle()))
        self.time_slider.on_update(guard(self._on_time_slider))
        self.speed.on_update(guard(self._set_speed, title="Speed"))
        self.loop.on_update(guard(lambda _e: setattr(self.player, "loop", bool(self.loop.value))))
        self.step_buttons.on_click(
            guard(lambda _e: self.player.step(-1 if self.step_buttons.value.startswith("◀") else 1))
        )
        self.show_all.on_update(guard(lambda _e: self._update_all_traces()))

        self._seen_version = ctx.data_version()
        self.refresh(reselect=True)
        for spec in sorted(ctx.panels, key=lambda p: p.order):
            self.build_panel(spec)
        if start_player:
            self.player.start()

    # ------------------------------------------------------------ panels
    def build_panel(self, spec: PanelSpec) -> Any:
        """Build a registered panel for this view (in its own tab when it has a label)."""
        if spec.name in self.panels or self._closed:
            return self.panels.get(spec.name)
        if spec.label:
            icon = getattr(viser.Icon, spec.icon, None) if spec.icon else None
            with self.tabs.add_tab(spec.label, icon):
                panel = spec.factory(self)
        else:
            panel = spec.factory(self)
        self.panels[spec.name] = panel
        return panel

    def add_tab(self, label: str, icon: Any = None) -> Any:
        """Add a tab to this view; use the returned handle as a context (``with tab:``)."""
        if isinstance(icon, str):
            icon = getattr(viser.Icon, icon, None)
        return self.tabs.add_tab(label, icon)

    def atomic(self) -> Any:
        """Group GUI/scene updates of this view into one message batch."""
        fn = getattr(self.target, "atomic", None)
        return fn() if fn is not None else nullcontext()

    # ------------------------------------------------------------ shared state
    @property
    def messages(self) -> Any:
        """The notification log (shared by all views)."""
        return self.ctx.messages

    def notify(self, title: str, body: str, *, color: str = "blue", client: Any = None) -> None:
        """A notification to ``client`` (None: this view's tab; everybody for a headless view)."""
        self.ctx.notify(title, body, color=color, client=client if client is not None else self.client)

    def notify_all(self, title: str, body: str, *, color: str = "blue") -> None:
        """A notification to every connected tab (shared data changed)."""
        self.ctx.notify(title, body, color=color, client=None)

    def run_guarded(self, fn: Callable[[], Any], client: Any = None, *, title: str = "Not done") -> Any:
        """:meth:`AppContext.run_guarded` with errors going to ``client`` or this tab."""
        return self.ctx.run_guarded(fn, client if client is not None else self.client, title=title)

    def guard(self, callback: Callable[[Any], Any], *, title: str = "Not done") -> Callable[[Any], Any]:
        """``callback(event)`` wrapped by :meth:`run_guarded`: register GUI callbacks through it."""

        def guarded(event: Any) -> Any:
            return self.run_guarded(lambda: callback(event), getattr(event, "client", None), title=title)

        return guarded

    def get_recording(self, rec_id: int) -> Any:
        """A stored recording (shared cache)."""
        return self.ctx.get_recording(rec_id)

    def reload_recording(self, rec_id: int) -> None:
        """Recording ``rec_id``'s balls changed: every view showing it redraws."""
        self.ctx.reload_recording(rec_id)

    def recording_changed(self, rec_id: int) -> None:
        """Redraw when recording ``rec_id`` is the one shown (called by the context)."""
        with self.lock:
            if self._rec_id == rec_id:
                self._rebuild_clip(rewind=False)
        self.recordings.refresh()

    def latest_run(self, demo_id: int | None = None) -> int | None:
        """Newest finished run with a primitive trained on ``demo_id`` (default:
        the playing demonstration); None when there is none."""
        if demo_id is None:
            with self.lock:
                demo_id = self._demo_id
        return self.ctx.latest_run(demo_id)

    # ------------------------------------------------------------ selection
    def selected_recording_id(self) -> int | None:
        """Store id of the selected recording (None when the store is empty)."""
        with self.lock:
            return self._rec_id

    def current_demo_id(self) -> int | None:
        """The demonstration playing (None: the whole recording plays)."""
        with self.lock:
            return self._demo_id

    def selected_demo_ids(self, whole_recording: bool | None = None) -> list[int]:
        """Demonstrations to train on: the playing one first, then the rest.

        With "Train on: all demonstrations of this recording" (or
        ``whole_recording=True``) these are the playing demonstration
        followed by the recording's other demonstrations (ascending ids);
        otherwise only the playing one. Empty when no recording is selected.
        """
        with self.lock:
            rec_id, demo_id = self._rec_id, self._demo_id
        if rec_id is None:
            return []
        first = [] if demo_id is None else [demo_id]
        if whole_recording is None:
            whole_recording = self.recordings.train_on_recording()
        if whole_recording:
            rest = sorted(d.id for d in self.store.list_demonstrations(rec_id) if d.id != demo_id)
            return first + rest
        return first

    def selection(self) -> Selection:
        """The view's selection (recording, playing demonstration, the set, the shown run)."""
        with self.lock:
            rec_id, demo_id, run_id = self._rec_id, self._demo_id, self._shown_run
        return Selection(rec_id, demo_id, tuple(self.selected_demo_ids()), run_id)

    def on_selection(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback()`` after every selection change of this view; returns it."""
        self._listeners.append(callback)
        return callback

    def fire_selection(self) -> None:
        """Tell the selection listeners (a panel changed what the selection means)."""
        for cb in list(self._listeners):
            try:
                cb()
            except Exception:
                traceback.print_exc()

    _fire_selection = fire_selection

    def select(self, rec_id: int | None, demo_id: int | None = None, *, first_demo: bool = False) -> None:
        """Select a recording and demonstration (None: the whole recording;
        ``first_demo`` picks the recording's first demonstration)."""
        with self.lock:
            if rec_id is not None and first_demo and demo_id is None:
                demos = self.store.list_demonstrations(rec_id)
                demo_id = demos[0].id if demos else None
            changed = (rec_id, demo_id) != (self._rec_id, self._demo_id)
            self._rec_id, self._demo_id = rec_id, demo_id
            if changed:
                self._pinned = None
                self._all_paths = None
            self._rebuild_clip(rewind=changed)
        self.recordings.refresh()
        self._update_all_traces()
        if changed:
            self.fire_selection()

    def refresh(self, *, reselect: bool = False) -> None:
        """Re-read the store: lists, a vanished selection, new primitives."""
        recs = self.store.list_recordings()
        ids = [r.id for r in recs]
        self.ctx.drop_stale_recordings(recs)
        with self.lock:
            rec_id, demo_id = self._rec_id, self._demo_id
            if rec_id not in ids:
                rec_id = ids[0] if ids else None
                demo_id = None
                reselect = True
            elif demo_id is not None and demo_id not in {
                d.id for d in self.store.list_demonstrations(rec_id)
            }:
                demo_id = None
                reselect = True
        if reselect:
            self.select(rec_id, demo_id, first_demo=demo_id is None)
            return
        with self.lock:
            info = next((r for r in recs if r.id == self._rec_id), None)
            stale = info is not None and self._balls_shown is not None and info.has_balls != self._balls_shown
            if stale or (self._pinned is None and self.latest_run() != self._shown_run):
                self._rebuild_clip(rewind=False)
        self.recordings.refresh(recs)

    def poll_store(self) -> None:
        """Refresh when the store changed since this view last looked."""
        with self._poll_lock:
            v = self.ctx.data_version()
            if v != self._seen_version:
                self._seen_version = v
                self.refresh()

    # ------------------------------------------------------------ showing
    def show_primitive(self, primitive: Any | None, run_id: int | None = None) -> None:
        """Show ``primitive`` as the ghost and on the plots for the playing
        demonstration (None: back to the stored primitive for it, if any).

        Parameters
        ----------
        primitive : app.core.Primitive or None
        run_id : int, optional
            The run it came from (picks the demonstration column of a cLSDP
            primitive and labels the status line).
        """
        with self.lock:
            self._pinned = None if primitive is None else (primitive, run_id)
            if primitive is not None:
                self._shown_run = run_id
            self._rebuild_clip(rewind=False)

    def show_basis(self, curves: list[tuple[np.ndarray, np.ndarray]] | None) -> None:
        """Draw basis function(s) on the per-joint plots.

        Parameters
        ----------
        curves : list of (t (K,), y (K,)) or None
            One curve drawn on every joint plot, or one per joint; ``t`` in
            the playing clip's seconds, ``y`` in rad. None clears.
        """
        self.plots.set_basis(curves)

    def shade(self, key: str, spans: list[tuple[float, float]] | None, *, color: str = "rgba(250,80,80,0.18)") -> None:
        """Shade time stretches of the per-joint plots (e.g. limit violations).

        Parameters
        ----------
        key : str
            Who shades (each key keeps its own stretches; the same key replaces them).
        spans : list of (t0, t1) or None
            Seconds on the playing clip's clock; None or [] removes ``key``'s shading.
        color : str
            CSS colour of the band.
        """
        self.plots.set_shading(key, spans, color=color)

    def playback_time(self) -> float:
        """Current playback time in seconds."""
        return self.player.time

    # ------------------------------------------------------------ clip building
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
                demo = self.store.get_demonstration(demo_id)
                t = np.asarray(demo.t, dtype=np.float64)
                q = to_robot_order(demo.q, demo.joint_names, robot, f"demonstration {demo_id}")
                start, stop = demo.start, demo.stop
                label = f"demonstration {demo_id} of {rec.name or 'recording'}"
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
                    prim = self.store.primitive_for_run(run_id)
                except Exception:
                    prim = None
        q_ghost = acc_prim = ghost_path = None
        prim_label = ""
        if prim is not None:
            try:
                j = self._column(prim, run_id, demo) if demo is not None else 0
                q_ghost, acc_prim = evaluate_on(prim, t, j, robot)
                ghost_path = ctx.fk_path(("prim", id(prim), rec_id, demo_id, start, stop), q_ghost)
                prim_label = f" · ghost: {prim.method}" + (f" (run {run_id})" if run_id is not None else "")
            except Exception as err:
                self.notify("Cannot show the primitive", str(err), color="red")
                q_ghost = acc_prim = ghost_path = None
        if self._pinned is None:
            self._shown_run = run_id
        clip = Clip(
            t=t, q=q, q_ghost=q_ghost, path=path, ghost_path=ghost_path, balls=balls,
            label=label + prim_label, recording_id=rec_id, demo_id=demo_id,
            extras={"tracks": self.scene.tracks(q, q_ghost)},
        )
        acc_demo = display_acceleration(t, q)
        self._install(clip, (acc_demo, acc_prim), rewind=rewind)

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
        self.scene.set_traces(clip.path, clip.ghost_path)
        self.scene.set_balls(clip.balls)
        self.scene.show_ghost(clip.q_ghost is not None)
        acc_demo, acc_prim = acc if acc is not None else (None, None)
        self.plots.set_curves(clip.t, clip.q, clip.q_ghost, acc_demo, acc_prim)
        duration = clip.duration
        self.time_slider.max = max(round(duration, 2), 0.01)
        self.player.set_duration(duration, rewind=rewind)
        self.status.content = f"{_md(clip.label)} · {duration:.2f} s"
        self._clip = clip
        self.player.request_render()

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

    # ------------------------------------------------------------ player
    def _render(self, time_s: float) -> None:
        """Draw the frame at ``time_s`` (player thread)."""
        clip = self._clip
        i = clip.index_at(time_s)
        tracks = clip.extras.get("tracks")
        marker = None if clip.path is None else clip.path[i]
        ghost_marker = None if clip.ghost_path is None else clip.ghost_path[i]
        if tracks is None:
            self.scene.set_pose(
                clip.q[i], None if clip.q_ghost is None else clip.q_ghost[i],
                marker=marker, ghost_marker=ghost_marker, ball=clip.ball_at(time_s),
            )
            return
        self.scene.set_frame(
            tracks, i,  # type: ignore[arg-type]
            marker=marker, ghost_marker=ghost_marker, ball=clip.ball_at(time_s),
        )

    def _on_tick(self, time_s: float, playing: bool) -> None:
        value = round(time_s, 2)
        if self.time_slider.value != value:
            self.time_slider.value = min(value, self.time_slider.max)
        now = time.monotonic()
        if not playing or now - self._last_plot >= self.plots.cursor_period:
            self._last_plot = now
            self.plots.set_cursor(time_s)

    def _on_play_state(self, playing: bool) -> None:
        self.play_button.label = "Pause" if playing else "Play"
        self.play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def _on_time_slider(self, event: Any) -> None:
        if event.client is None:  # our own update from the player
            return
        self.player.seek(float(self.time_slider.value))

    def _set_speed(self, event: Any) -> None:
        self.player.speed = float(self.speed.value)  # ValueError: a notification (guard)

    # ------------------------------------------------------------ close
    def close(self) -> None:
        """Stop the player thread and close the panels (the tab is gone)."""
        if self._closed:
            return
        self._closed = True
        self.player.stop()
        for name, panel in list(self.panels.items()):
            if name in ("recordings", "plots"):
                continue
            closer = getattr(panel, "close", None)
            if closer is not None:
                try:
                    closer()
                except Exception:
                    traceback.print_exc()


def _md(text: str) -> str:
    from app.ui.recordings import escape_md

    return escape_md(text)
