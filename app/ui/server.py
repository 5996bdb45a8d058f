"""The lsdp-studio dashboard: a viser server showing the session store.

:class:`Dashboard` wires the scene (:mod:`app.ui.scene`), the player
(:mod:`app.ui.playback`), the Recordings panel (:mod:`app.ui.recordings`)
and the per-joint plots (:mod:`app.ui.plots`) to one
:class:`~app.store.Store`. The store is the only place state lives; the
dashboard holds the current selection and widget handles. All GUI is
server-wide, so every browser tab shows the same selection and playback;
changes made elsewhere (another process, a worker) are noticed by polling
``store.data_version``.

Panels of part 2 (training, ranking, safety) attach through
:meth:`Dashboard.add_tab`, :meth:`Dashboard.on_selection`,
:meth:`Dashboard.show_primitive` and :meth:`Dashboard.show_basis`.

``main(argv)`` is the entry point of ``lsdp serve``.
"""

from __future__ import annotations

import argparse
import dataclasses
import collections
import functools
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app.ui.playback import Player
from app.ui.state import Clip, empty_clip

if TYPE_CHECKING:
    from app.jobs import JobManager
    from app.robots import Robot
    from app.store import Store

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
DEFAULT_UPLOAD_MB = 50.0
BUILTIN_NAME = "Built-in teach-in session"


def _to_robot_order(q: np.ndarray, names: Sequence[str], robot: Robot, source: str) -> np.ndarray:
    """Columns of ``q`` reordered to the robot's joint order (names or position)."""
    try:
        order = robot.column_order(tuple(names), source)
    except ValueError:
        robot.check_joint_count(q.shape[1], source)
        return np.asarray(q, dtype=np.float64)
    return np.asarray(q, dtype=np.float64)[:, order]


def display_acceleration(t: np.ndarray, q: np.ndarray, smooth: float = 0.05) -> np.ndarray | None:
    """Joint accelerations of a recorded movement, for the plots only.

    Second derivative by a quadratic Savitzky-Golay filter over ``smooth``
    seconds (raw second differences of 500 Hz encoder data are mostly
    quantisation noise); plain differences for short clips.

    Parameters
    ----------
    t : ndarray, shape (M,)
        Uniform times (s).
    q : ndarray, shape (M, n)
        Joint angles (rad).

    Returns
    -------
    ndarray, shape (M, n), or None for fewer than 3 samples
        rad/s².
    """
    if t.size < 3:
        return None
    dt = float(t[1] - t[0])
    window = int(round(smooth / dt)) | 1
    if window >= 5 and t.size >= window:
        from scipy.signal import savgol_filter

        return savgol_filter(q, window, 2, deriv=2, delta=dt, axis=0, mode="interp")
    return np.gradient(np.gradient(q, t, axis=0), t, axis=0)


def ensure_builtin_session(store: Store, robot: Robot | None = None) -> int | None:
    """Load the built-in teach-in session into an empty store.

    The session is a 7-DoF WAM recording: with a ``robot`` of another joint
    count (``--urdf``) it is not loaded, and the dashboard starts empty.

    Returns
    -------
    int or None
        The new recording id, or None when the store already had recordings
        (or the robot cannot play the session).
    """
    if store.list_recordings():
        return None
    from app.data import segment, synthetic

    rec = synthetic.teach_in_session(seed=0)
    if robot is not None and robot.n_joints != rec.n_joints:
        return None
    rec_id = store.add_recording(rec, name=BUILTIN_NAME)
    demos = segment.segment(rec, len(synthetic.SESSION_MOVES), duration=1.0)
    store.add_demonstrations(rec_id, [(int(x.start), int(x.stop)) for x in demos])
    return rec_id


class Dashboard:
    """The dashboard of one viser server over one session store.

    Parameters
    ----------
    server : viser.ViserServer
    store : app.store.Store
    robot : app.robots.Robot
    jobs : app.jobs.JobManager or None
        Training worker(s), used by the Training panel (part 2).
    load_builtin : bool
        Load the built-in teach-in session when the store is empty.
    upload_limit_mb : float
        Largest accepted upload (MB, 10^6 bytes).
    rate_hz : float
        Playback frame rate (30–60 Hz).
    start_player : bool
        Start the player thread (tests of pure state may not need it).

    Attributes
    ----------
    server, store, robot, jobs
        As given.
    lock : threading.RLock
        Guards the selection and the clip (GUI callbacks run concurrently).
    tabs : viser GuiTabGroupHandle
        The panel tabs; add one with :meth:`add_tab`.
    scene : app.ui.scene.RobotScene
    player : app.ui.playback.Player
    plots : app.ui.plots.JointPlots
    recordings : app.ui.recordings.RecordingsPanel
    messages : deque of (title, body, color)
        The last notifications sent (for tests and logs).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        store: Store,
        robot: Robot,
        jobs: JobManager | None = None,
        *,
        load_builtin: bool = True,
        upload_limit_mb: float = DEFAULT_UPLOAD_MB,
        rate_hz: float = 30.0,
        start_player: bool = True,
    ) -> None:
        from app.ui.plots import JointPlots
        from app.ui.recordings import RecordingsPanel
        from app.ui.scene import RobotScene

        self.server = server
        self.store = store
        self.robot = robot
        self.jobs = jobs
        self.lock = threading.RLock()
        self.upload_limit_bytes = int(upload_limit_mb * 1e6)
        self.messages: collections.deque[tuple[str, str, str]] = collections.deque(maxlen=100)
        self._listeners: list[Callable[[], None]] = []
        self._rec_id: int | None = None
        self._demo_id: int | None = None
        self._pinned: tuple[Any, int | None] | None = None  # (primitive, run_id) from show_primitive
        self._auto_run: int | None = None  # run whose primitive is shown automatically
        self._shown_run: int | None = None
        self._clip: Clip = empty_clip(robot.n_joints, robot.home)
        self._recordings_cache: collections.OrderedDict[int, Any] = collections.OrderedDict()
        self._path_cache: dict[tuple[Any, ...], np.ndarray] = {}
        self._all_paths: list[np.ndarray] | None = None
        self._seen_version = -1
        self._last_plot = 0.0
        self._closed = False
        #: id of the built-in recording when this start loaded it (first start), else None
        self.builtin_recording_id: int | None = None

        if load_builtin:
            try:
                self.builtin_recording_id = ensure_builtin_session(store, robot)
            except Exception as err:  # the dashboard still starts without it
                warnings.warn(f"could not load the built-in session: {err}")

        server.gui.configure_theme(
            control_width="large", show_share_button=False, brand_color=(40, 120, 255)
        )
        self.scene = RobotScene(server, robot)
        gui = server.gui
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

        self.player = Player(
            self._render, on_tick=self._on_tick, on_state=self._on_play_state,
            poll=self.poll_store, rate_hz=rate_hz,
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

        self._seen_version = self._version()
        self.refresh(reselect=True)
        if start_player:
            self.player.start()

    # ------------------------------------------------------------ contract API
    def add_tab(self, label: str, icon: Any = None) -> Any:
        """Add a panel tab; use the returned handle as a context (``with tab:``)."""
        return self.tabs.add_tab(label, icon)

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
        otherwise only the playing one. So, while a demonstration plays,
        ``ids[:1]`` is what the robot plays. Empty when no recording is
        selected; while the whole recording plays there is no playing one
        (empty, or all of the recording's demonstrations).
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

    def on_selection(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback()`` after every selection change; returns it."""
        self._listeners.append(callback)
        return callback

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

    def playback_time(self) -> float:
        """Current playback time in seconds."""
        return self.player.time

    def notify(self, title: str, body: str, *, color: str = "blue", client: Any = None) -> None:
        """Show a notification to ``client`` (None: every connected client)."""
        self.messages.append((title, body, color))
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            try:
                c.add_notification(
                    title, body, color=color, auto_close_seconds=20.0 if color == "red" else 8.0
                )
            except Exception:
                pass

    def run_guarded(self, fn: Callable[[], Any], client: Any = None, *, title: str = "Not done") -> Any:
        """Run ``fn()`` for a GUI callback; never raise into viser's thread.

        A ValueError (bad input) or KeyError (something was deleted
        meanwhile, e.g. from another tab) becomes a red notification
        ``title`` to ``client`` and the lists are re-read; any other
        exception is printed and reported as an internal error.

        Returns
        -------
        object or None
            What ``fn`` returned, None when it raised.
        """
        try:
            return fn()
        except (ValueError, KeyError) as err:
            text = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
            self.notify(title, text, color="red", client=client)
            if isinstance(err, KeyError):
                try:
                    self.refresh()
                except Exception:
                    traceback.print_exc()
        except Exception as err:
            traceback.print_exc()
            self.notify("Internal error", f"{type(err).__name__}: {err}", color="red", client=client)
        return None

    def guard(self, callback: Callable[[Any], Any], *, title: str = "Not done") -> Callable[[Any], Any]:
        """``callback(event)`` wrapped by :meth:`run_guarded` (errors go to ``event.client``).

        Register GUI callbacks through it: ``button.on_click(dash.guard(fn))``.
        """

        @functools.wraps(callback)
        def guarded(event: Any) -> Any:
            return self.run_guarded(lambda: callback(event), getattr(event, "client", None), title=title)

        return guarded

    # ------------------------------------------------------------- selection
    def get_recording(self, rec_id: int) -> Any:
        """A stored recording (cached: its arrays never change once stored; when
        its balls do, :meth:`reload_recording` or :meth:`refresh` drops the copy)."""
        with self.lock:
            rec = self._recordings_cache.get(rec_id)
            if rec is None:
                rec = self.store.get_recording(rec_id)
                self._recordings_cache[rec_id] = rec
                while len(self._recordings_cache) > 8:
                    self._recordings_cache.popitem(last=False)
            return rec

    def reload_recording(self, rec_id: int) -> None:
        """Forget the cached copy of recording ``rec_id`` (its balls changed in
        the store) and redraw the selection when it is the one shown."""
        with self.lock:
            self._recordings_cache.pop(rec_id, None)
            if self._rec_id == rec_id:
                self._rebuild_clip(rewind=False)
        self.recordings.refresh()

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
            self._fire_selection()

    def refresh(self, *, reselect: bool = False) -> None:
        """Re-read the store: lists, a vanished selection, new primitives."""
        recs = self.store.list_recordings()
        ids = [r.id for r in recs]
        stale = False
        with self.lock:
            # balls attached or removed elsewhere (another process): drop stale copies
            for r in recs:
                cached = self._recordings_cache.get(r.id)
                if cached is not None and (cached.balls is not None) != r.has_balls:
                    del self._recordings_cache[r.id]
                    stale = stale or r.id == self._rec_id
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
            if stale or (self._pinned is None and self.latest_run() != self._shown_run):
                self._rebuild_clip(rewind=False)
        self.recordings.refresh(recs)

    def poll_store(self) -> None:
        """Refresh when the store changed (another tab, process or worker)."""
        v = self._version()
        if v != self._seen_version:
            self._seen_version = v
            self.refresh()

    def _version(self) -> int:
        v = self.store.data_version
        return int(v() if callable(v) else v)

    def _fire_selection(self) -> None:
        for cb in list(self._listeners):
            try:
                cb()
            except Exception:
                traceback.print_exc()

    def latest_run(self, demo_id: int | None = None) -> int | None:
        """Newest finished run with a primitive trained on ``demo_id`` (default:
        the playing demonstration); None when there is none."""
        if demo_id is None:
            with self.lock:
                demo_id = self._demo_id
        if demo_id is None:
            return None
        ids = [r.id for r in self.store.list_runs("done") if demo_id in r.demo_ids and r.primitive_id is not None]
        return max(ids) if ids else None

    # ------------------------------------------------------------ clip building
    def _demo_column(self, primitive: Any, run_id: int | None, demo: Any) -> int:
        """Which demonstration column of a (cLSDP) primitive is the one playing."""
        if getattr(primitive, "coupling", "joint") != "demo" or primitive.n_demos <= 1:
            return 0
        if run_id is not None and self._demo_id is not None:
            try:
                ids = list(self.store.get_run(run_id).demo_ids)
                if self._demo_id in ids:
                    return ids.index(self._demo_id)
            except Exception:
                pass
        for j, prov in enumerate(getattr(primitive, "demonstrations", []) or []):
            if (prov.get("recording_id"), prov.get("start"), prov.get("stop")) == (
                demo.recording_id, demo.start, demo.stop
            ):
                return j
        return 0

    def _fk(self, key: tuple[Any, ...], q: np.ndarray) -> np.ndarray | None:
        path = self._path_cache.get(key)
        if path is None:
            try:
                path = np.asarray(self.robot.fk_path(q), dtype=np.float64)
            except Exception:
                return None
            if len(self._path_cache) > 64:
                self._path_cache.clear()
            self._path_cache[key] = path
        return path

    def _rebuild_clip(self, *, rewind: bool) -> None:
        """Build the clip for the current selection (caller holds the lock)."""
        rec_id, demo_id = self._rec_id, self._demo_id
        if rec_id is None:
            clip = empty_clip(self.robot.n_joints, self.robot.home)
            self._install(clip, None, rewind=rewind)
            return
        rec = self.get_recording(rec_id)
        try:
            if demo_id is None:
                t = rec.t - rec.t[0]
                q = _to_robot_order(rec.q, rec.joint_names, self.robot, f"recording {rec_id}")
                start, stop = 0, rec.n_samples
                label = f"{rec.name or 'recording'} (whole recording)"
                demo = None
            else:
                demo = self.store.get_demonstration(demo_id)
                t = np.asarray(demo.t, dtype=np.float64)
                q = _to_robot_order(demo.q, demo.joint_names, self.robot, f"demonstration {demo_id}")
                start, stop = demo.start, demo.stop
                label = f"demonstration {demo_id} of {rec.name or 'recording'}"
        except ValueError as err:
            # a recording of another robot (e.g. a WAM session opened with --urdf):
            # it stays in the store; the robot waits at home and the status says why
            clip = dataclasses.replace(
                empty_clip(self.robot.n_joints, self.robot.home),
                label=f"cannot play {rec.name or 'this recording'} on this robot: {err}",
            )
            self._install(clip, None, rewind=rewind)
            return
        balls = None
        if rec.balls is not None and len(rec.balls):
            t0, t1 = rec.t[start], rec.t[min(stop, rec.n_samples) - 1]
            b = np.asarray(rec.balls, dtype=np.float64)
            b = b[(b[:, 0] >= t0) & (b[:, 0] <= t1)].copy()
            b[:, 0] -= t0
            balls = b if len(b) else None
        path = self._fk(("demo", rec_id, demo_id), q)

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
                j = self._demo_column(prim, run_id, demo) if demo is not None else 0
                span = t[-1] - t[0]
                tp = prim.t_start + (t - t[0]) * ((prim.t_end - prim.t_start) / span if span > 0 else 1.0)
                q_ghost = _to_robot_order(prim.evaluate(tp, 0, demo=j), prim.joint_names, self.robot, "primitive")
                acc_prim = _to_robot_order(prim.evaluate(tp, 2, demo=j), prim.joint_names, self.robot, "primitive")
                ghost_path = self._fk(("prim", id(prim), rec_id, demo_id), q_ghost)
                prim_label = f" · ghost: {prim.method}" + (f" (run {run_id})" if run_id is not None else "")
            except Exception as err:
                self.notify("Cannot show the primitive", str(err), color="red")
                q_ghost = acc_prim = ghost_path = None
        self._shown_run = run_id if self._pinned is None else self._shown_run
        clip = Clip(
            t=t, q=q, q_ghost=q_ghost, path=path, ghost_path=ghost_path, balls=balls,
            label=label + prim_label, recording_id=rec_id, demo_id=demo_id,
            extras={"tracks": self.scene.tracks(q, q_ghost)},
        )
        acc_demo = display_acceleration(t, q)
        self._install(clip, (acc_demo, acc_prim), rewind=rewind)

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
                        q = _to_robot_order(demo.q, demo.joint_names, self.robot, f"demonstration {d.id}")
                    except ValueError:  # another robot's recording: no trace
                        continue
                    p = self._fk(("demo", self._rec_id, d.id), q)
                    if p is not None:
                        paths.append(p)
                self._all_paths = paths
            paths = self._all_paths
        self.scene.set_all_traces(paths)

    # ----------------------------------------------------------------- player
    def _render(self, time_s: float) -> None:
        """Draw the frame at ``time_s`` (player thread)."""
        clip = self._clip
        i = clip.index_at(time_s)
        tracks = clip.extras.get("tracks")
        if tracks is None:
            self.scene.set_pose(
                clip.q[i], None if clip.q_ghost is None else clip.q_ghost[i],
                marker=None if clip.path is None else clip.path[i],
                ghost_marker=None if clip.ghost_path is None else clip.ghost_path[i],
                ball=clip.ball_at(time_s),
            )
            return
        self.scene.set_frame(
            tracks, i,  # type: ignore[arg-type]
            marker=None if clip.path is None else clip.path[i],
            ghost_marker=None if clip.ghost_path is None else clip.ghost_path[i],
            ball=clip.ball_at(time_s),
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

    # ------------------------------------------------------------------ close
    def close(self) -> None:
        """Stop the player thread (the server and jobs are the caller's)."""
        if self._closed:
            return
        self._closed = True
        self.player.stop()
        panel = getattr(self, "training_panel", None)
        if panel is not None:
            panel.close()


def _md(text: str) -> str:
    from app.ui.recordings import escape_md

    return escape_md(text)


# ---------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lsdp serve", description="Open the lsdp-studio teach-in dashboard (viser)."
    )
    p.add_argument("--host", default=DEFAULT_HOST,
                   help="interface to bind (default 127.0.0.1; 0.0.0.0 opens it to the network)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help="port (default 8080; a busy port moves to the next free one; 0 = any)")
    p.add_argument("--store", type=Path, default=None,
                   help="session store file (default: the user data directory's session.sqlite)")
    p.add_argument("--urdf", type=Path, default=None, help="use this robot URDF instead of the WAM")
    p.add_argument("--joint-map", default=None,
                   help="with --urdf: which URDF joint each recording column drives: "
                        "'rec_a=urdf_a,rec_b=urdf_b,...', URDF names in recording order "
                        "'urdf_a,urdf_b,...', or a JSON file with either")
    p.add_argument("--mount", default="lab", choices=("lab", "upright"),
                   help="how the built-in WAM is mounted (default lab)")
    p.add_argument("--max-upload-mb", type=float, default=DEFAULT_UPLOAD_MB,
                   help="largest accepted upload in MB (default 50)")
    p.add_argument("--workers", type=int, default=1, help="training worker processes (default 1)")
    p.add_argument("--open", action="store_true", help="open the dashboard in a web browser")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser (the default)")
    return p


def make_robot(urdf: Path | None, joint_map: str | None, mount: str = "lab") -> Any:
    from app.robots import get_robot, load_robot

    if urdf is not None:
        return load_robot(urdf, joint_map=joint_map)
    if joint_map is not None:
        raise ValueError("--joint-map needs --urdf")
    return get_robot("wam7", mount=mount)


def make_jobs(store_path: Path, n_workers: int = 1) -> JobManager:
    """The JobManager (training worker processes) on the store at ``store_path``."""
    from app.jobs import JobManager

    return JobManager(store_path, n_workers=n_workers)


def attach_part2(dashboard: Dashboard) -> None:
    """Add the training/ranking/safety panels (:func:`app.ui.training.attach`)."""
    from app.ui import training

    training.attach(dashboard)


def train_builtin(dashboard: Dashboard) -> int | None:
    """On the first start (the built-in session was just loaded), queue one run
    with the Train panel's defaults on the playing demonstration, so that a
    newcomer sees a learned primitive on the ghost without touching anything.

    Returns the run id, or None when nothing was queued (not a first start,
    no worker, no training panel).
    """
    panel = getattr(dashboard, "training_panel", None)
    if dashboard.builtin_recording_id is None or dashboard.jobs is None or panel is None:
        return None
    return panel.train()


def main(argv: Sequence[str] | None = None) -> int:
    """``lsdp serve``: run the dashboard until Ctrl-C. Returns the exit code."""
    args = build_parser().parse_args(list(argv) if argv is not None else None)
    from app.store import Store, default_store_path

    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"warning: binding {args.host}: the dashboard (and uploads into your session store) "
            "is reachable from other machines; it has no authentication.",
            file=sys.stderr,
        )
    store_path = Path(args.store) if args.store is not None else default_store_path()
    try:
        robot = make_robot(args.urdf, args.joint_map, args.mount)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def _term(_sig: int, _frame: Any) -> None:
        if stop.is_set():  # a second Ctrl-C: stop waiting for a clean shutdown
            raise KeyboardInterrupt
        stop.set()

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        # Explicit handlers: a shell's background job inherits an ignored
        # SIGINT, and Ctrl-C must still stop the server cleanly.
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _term)
    store = jobs = server = dashboard = None
    try:
        store = Store(store_path)
        jobs = make_jobs(store_path, args.workers)
        server = viser.ViserServer(host=args.host, port=args.port, label="lsdp-studio", verbose=False)
        dashboard = Dashboard(server, store, robot, jobs, upload_limit_mb=args.max_upload_mb)
        attach_part2(dashboard)
        train_builtin(dashboard)
        host = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
        url = f"http://{host}:{server.get_port()}/"
        print(f"lsdp-studio dashboard: {url}   (store: {store_path}; Ctrl-C to stop)", flush=True)
        if args.open and not args.no_browser:
            import webbrowser

            threading.Thread(target=webbrowser.open, args=(url,), daemon=True).start()
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        print("lsdp-studio: shutting down", file=sys.stderr, flush=True)
        if dashboard is not None:
            dashboard.close()
        if jobs is not None:
            try:
                jobs.shutdown()
            except Exception:
                traceback.print_exc()
        if server is not None:
            server.stop()
        if store is not None:
            try:
                store.close()
            except Exception:
                pass
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
