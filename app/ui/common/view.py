"""One browser tab's view of the dashboard: :class:`ClientView`.

A view holds what is personal to a tab: the selection (recording,
demonstration), the player (playback time, speed, loop), the shown
primitive, its own GUI (``client.gui``) and 3D scene (``client.scene``) and
the panels built for it. The data (recordings, runs) is shared through the
:class:`~app.ui.common.context.AppContext`; a change made in any tab, process or
worker reaches every view by the context's store poller.

Panels receive the view. What a panel may use is listed in
:class:`ClientView`'s docstring (the "panel API"); everything else is
private to the view.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app.ui.common.playback import Player
from app.ui.common.state import Clip, empty_clip
from app.ui.common.view_clip import ClipBuilding
from app.ui.common.view_files import Downloads
from app.ui.common.view_player import PlayerControls

if TYPE_CHECKING:  # pragma: no cover
    from app.ui.common.context import AppContext, PanelSpec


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
    set_id, set_name : int or str or None
        The named set "Train on" chooses (None: the recording or one demonstration).
    """

    recording_id: int | None
    demo_id: int | None
    demo_ids: tuple[int, ...]
    run_id: int | None
    set_id: int | None = None
    set_name: str | None = None


#: Longest wait of a new tab's view for the tab to take its playback controls before the
#: meshes are sent (s; a tab that has not answered by then gets the rest anyway).
FIRST_PAINT_S = 5.0


class ClientView(ClipBuilding, PlayerControls, Downloads):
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
    :meth:`download`, :meth:`download_figure`
        Files sent to this tab.
    """

    def __init__(
        self,
        ctx: AppContext,
        target: Any,
        *,
        rate_hz: float = 30.0,
        start_player: bool = True,
    ) -> None:
        from app.ui.common.plots import JointPlots
        from app.ui.common.scene import RobotScene

        if ctx.recordings_tab is None:
            raise ValueError("AppContext(recordings_tab=...) is needed to build a view (app.ui.server gives it)")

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
        self._clip_listeners: list[Callable[[], None]] = []
        self._rec_id: int | None = None
        self._demo_id: int | None = None
        self._pinned: tuple[Any, int | None] | None = None  # (primitive, run_id) from show_primitive
        self._extra_ghosts: list[int] = []  # runs shown as ghosts 2..4 (set_ghosts)
        self._shown_run: int | None = None
        self._clip: Clip = empty_clip(ctx.robot.n_joints, ctx.robot.home)
        self._all_paths: list[np.ndarray] | None = None
        self._seen_version = -1
        self._poll_lock = threading.Lock()  # one refresh at a time (poller thread vs callers)
        self._balls_shown: bool | None = None  # has_balls of the recording the clip was built from
        self._window: tuple[int, int] | None = None  # [start, stop) of the demonstration the clip plays
        self._last_plot = 0.0
        self._closed = False

        robot = ctx.robot
        gui = self.gui
        # The page's first need first: the title and the playback controls go out before the
        # robot's meshes (tens of messages, a second of server time per tab), then the rest.
        self.title = gui.add_markdown("**lsdp-studio** · teach-in dashboard")
        with gui.add_folder("Playback", expand_by_default=True):
            self.play_button = gui.add_button(
                "Play", icon=viser.Icon.PLAYER_PLAY, hint="Play / pause the demonstration and its primitive"
            )
            self._built = False  # until then a Play click is remembered and played once built
            self._early_play = False
            self.play_button.on_click(self.guard(self._on_play_click))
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
                "Show all demonstrations", False, hint=f"Faint {getattr(ctx.robot, 'end_effector', 'end effector')} paths of every demonstration"
            )
            self.status = gui.add_markdown("")
        self._first_paint()  # the controls are on the page before any mesh is sent
        if ctx.world is not None:
            self.props = ctx.world.add_props(target)
        self.scene = RobotScene(target, robot)
        self.tabs = gui.add_tab_group()
        self.recordings_tab = self.tabs.add_tab("Recordings", viser.Icon.DATABASE)
        with self.recordings_tab:
            self.recordings = ctx.recordings_tab.panel(self)
            self.curation: Any = None  # built below, once the selection exists
        with self.tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            self.plots = JointPlots(gui, tuple(robot.joint_names))
            self.plots_download = gui.add_button_group("Joint plots figure", ("Download CSV", "SVG", "PNG"))
        #: files sent by download() (name, bytes), newest last (tests, logs)
        self.downloads: collections.deque[tuple[str, bytes]] = collections.deque(maxlen=20)
        self.panels["recordings"] = self.recordings
        self.panels["plots"] = self.plots

        self.player = Player(
            self._render, on_tick=self._on_tick, on_state=self._on_play_state, rate_hz=rate_hz,
        )
        guard = self.guard
        self.time_slider.on_update(guard(self._on_time_slider))
        self.speed.on_update(guard(self._set_speed, title="Speed"))
        self.loop.on_update(guard(lambda _e: setattr(self.player, "loop", bool(self.loop.value))))
        self.step_buttons.on_click(
            guard(lambda _e: self.player.step(-1 if self.step_buttons.value.startswith("◀") else 1))
        )
        self.show_all.on_update(guard(lambda _e: self._update_all_traces()))
        self.plots_download.on_click(guard(self._on_plots_download, title="No figure"))
        self.commands = self._add_keys()

        self._seen_version = ctx.data_version()
        self.refresh(reselect=True)
        with self.recordings_tab:
            self.curation = ctx.recordings_tab.curation(self)
        self.panels["curation"] = self.curation
        for spec in sorted(ctx.panels, key=lambda p: p.order):
            self.build_panel(spec)
        if start_player:
            self.player.start()
        self._finish_build()

    def _first_paint(self) -> None:
        """Wait (at most :data:`FIRST_PAINT_S`) until this tab has taken the messages sent so
        far (a 1×1 render request: answered after the messages before it), so that it paints
        its playback controls before the meshes arrive; a headless view does not wait."""
        if self.client is None:
            return
        try:
            self.client.flush()
            self.client.get_render(1, 1, timeout=FIRST_PAINT_S)
        except Exception:  # a tab gone, a client that does not render: build on
            pass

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

    @contextlib.contextmanager
    def gui_batch(self) -> Iterator[None]:
        """What a GUI callback changes, as one: one message batch (:meth:`atomic`:
        the tab applies it at once, the event loop wakes once), and background
        fills wait until it is done (:meth:`AppContext.gui_call
        <app.ui.common.context.AppContext.gui_call>`)."""
        with self.ctx.gui_call(), self.atomic():
            yield

    @property
    def closed(self) -> bool:
        """True once this tab is gone (:meth:`close`, or its connection ended
        before the disconnect callback closed the view): nothing more is
        drawn or sent to it."""
        if self._closed:
            return True
        try:
            return bool(self.gui._websock_interface.get_message_buffer().done)
        except AttributeError:  # a viser without these internals: close() alone tells
            return False

    # ------------------------------------------------------------ shared state
    @property
    def messages(self) -> Any:
        """The notification log (shared by all views)."""
        return self.ctx.messages

    def notify(self, title: str, body: str, *, color: str = "blue", client: Any = None) -> None:
        """A notification to ``client`` (None: this view's tab; everybody for a headless view)."""
        if client is None and self.client is not None and self.closed:
            self.ctx.messages.append((title, body, color))  # logged; the tab is gone
            return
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
        if self.closed:
            return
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
        choice, set_name = self.recordings.train_choice()
        with_rejected = self.curation is not None and bool(self.curation.include_rejected.value)
        if choice == "set" and (whole_recording is None or whole_recording):
            s = next((x for x in self.store.list_sets() if x.name == set_name), None)
            if s is not None:
                ids = self.store.set_demo_ids(s.id, include_rejected=with_rejected)
                return ([demo_id] if demo_id in ids else []) + [i for i in ids if i != demo_id]
        if whole_recording is None:
            whole_recording = choice == "recording"
        if whole_recording:
            rest = sorted(d.id for d in self.store.list_demonstrations(rec_id)
                          if d.id != demo_id and (with_rejected or d.flag != "reject"))
            return first + rest
        return first

    def selected_set(self) -> tuple[int, str] | None:
        """(id, name) of the set "Train on" names, None when it names none."""
        choice, name = self.recordings.train_choice()
        if choice != "set":
            return None
        s = next((x for x in self.store.list_sets() if x.name == name), None)
        return None if s is None else (s.id, s.name)

    def selection(self) -> Selection:
        """The view's selection (recording, playing demonstration, the set, the shown run)."""
        with self.lock:
            rec_id, demo_id, run_id = self._rec_id, self._demo_id, self._shown_run
        chosen = self.selected_set()
        return Selection(rec_id, demo_id, tuple(self.selected_demo_ids()), run_id,
                         None if chosen is None else chosen[0], None if chosen is None else chosen[1])

    def on_selection(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback()`` after every selection change of this view; returns it."""
        self._listeners.append(callback)
        return callback

    def on_clip(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback()`` whenever this view shows a new clip (selection,
        ghosts or shown primitive changed); returns it."""
        self._clip_listeners.append(callback)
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
        if self.closed:
            return
        with self.gui_batch():
            self._select(rec_id, demo_id, first_demo=first_demo)

    def _select(self, rec_id: int | None, demo_id: int | None, *, first_demo: bool) -> None:
        with self.lock:
            if rec_id is not None and first_demo and demo_id is None:
                demos = self.store.list_demonstrations(rec_id)
                demo_id = demos[0].id if demos else None
            changed = (rec_id, demo_id) != (self._rec_id, self._demo_id)
            self._rec_id, self._demo_id = rec_id, demo_id
            if changed:
                self._pinned = None
                self._extra_ghosts = []
                self._all_paths = None
            self._rebuild_clip(rewind=changed)
        self.recordings.refresh()
        self._update_all_traces()
        if changed:
            self.fire_selection()

    def refresh(self, *, reselect: bool = False) -> None:
        """Re-read the store: lists, a vanished selection, new primitives."""
        if self.closed:
            return
        recs = self.store.list_recordings()
        ids = [r.id for r in recs]
        self.ctx.drop_stale_recordings(recs)
        with self.lock:
            rec_id, demo_id = self._rec_id, self._demo_id
            if rec_id not in ids:
                rec_id = ids[0] if ids else None
                demo_id = None
                reselect = True
            elif demo_id is not None:
                window = {d.id: (d.start, d.stop) for d in self.store.list_demonstrations(rec_id)}
                if demo_id not in window:
                    demo_id = None
                    reselect = True
                elif self._window is not None and window[demo_id] != self._window:
                    reselect = True  # trimmed (here or in another tab): play the new window
        if reselect:
            self.select(rec_id, demo_id, first_demo=demo_id is None)
            return
        with self.lock:
            info = next((r for r in recs if r.id == self._rec_id), None)
            stale = info is not None and self._balls_shown is not None and info.has_balls != self._balls_shown
            if stale or (self._pinned is None and self.latest_run() != self._shown_run):
                self._rebuild_clip(rewind=False)
        self.recordings.refresh(recs)
        if self.curation is not None:
            self.curation.refresh()

    def poll_store(self) -> None:
        """Refresh when the store changed since this view last looked."""
        if self.closed:
            return
        with self._poll_lock:
            v = self.ctx.data_version()
            if v != self._seen_version:
                self._seen_version = v
                with self.gui_batch():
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
        with self.gui_batch(), self.lock:
            self._pinned = None if primitive is None else (primitive, run_id)
            if primitive is not None:
                self._shown_run = run_id
            self._rebuild_clip(rewind=False)

    def set_ghosts(self, run_ids: list[int]) -> None:
        """Show up to four runs as ghosts at once, in this order (colours
        :data:`app.ui.common.scene.GHOST_COLORS`); [] goes back to the stored
        primitive of the playing demonstration alone.

        Raises
        ------
        ValueError
            More than four runs, or a run without a primitive.
        """
        from app.ui.common.scene import MAX_GHOSTS

        ids = list(dict.fromkeys(int(r) for r in run_ids))
        if len(ids) > MAX_GHOSTS:
            raise ValueError(f"at most {MAX_GHOSTS} ghosts at once, got {len(ids)}")
        prims = [self.ctx.primitive(r) for r in ids]
        missing = [r for r, p in zip(ids, prims, strict=True) if p is None]
        if missing:
            raise ValueError(f"run(s) {missing} have no primitive to show")
        with self.gui_batch(), self.lock:
            self._pinned = (prims[0], ids[0]) if ids else None
            self._shown_run = ids[0] if ids else None
            self._extra_ghosts = ids[1:]
            self._rebuild_clip(rewind=False)

    def ghost_runs(self) -> list[int | None]:
        """Runs shown as ghosts 1..k (None for a shown primitive without a run)."""
        with self.lock:
            ghosts = self._clip.extras.get("ghosts") or []
            return [g["run_id"] for g in ghosts]

    def ghost_legend(self) -> list[tuple[str, tuple[int, int, int]]]:
        """(label, RGB colour) of the demonstration and of every ghost shown."""
        from app.ui.common.scene import DEMO_COLOR, GHOST_COLORS

        with self.lock:
            ghosts = self._clip.extras.get("ghosts") or []
        return [("demonstration (solid robot)", DEMO_COLOR)] + [
            (g["label"], GHOST_COLORS[k]) for k, g in enumerate(ghosts)
        ]

    def show_basis(self, curves: list[tuple[np.ndarray, np.ndarray]] | None) -> None:
        """Draw basis function(s) on the per-joint plots.

        Parameters
        ----------
        curves : list of (t (K,), y (K,)) or None
            One curve drawn on every joint plot, or one per joint; ``t`` in
            the playing clip's seconds, ``y`` in rad. None clears.
        """
        if not self.closed:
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
        if not self.closed:
            self.plots.set_shading(key, spans, color=color)

    # ------------------------------------------------------------ close
    def close(self) -> None:
        """Stop the player thread and close the panels (the tab is gone): from
        now on nothing is drawn or sent to the tab (:attr:`closed`), and the
        panels' subscriptions end (their ``close()``)."""
        if self._closed:
            return
        self._closed = True
        self.player.stop()
        panels = dict(self.panels)
        extra = getattr(self, "training_panel", None)  # attached to the view directly (scripts, tests)
        if extra is not None and all(extra is not p for p in panels.values()):
            panels["training (attached)"] = extra
        for name, panel in panels.items():
            if name in ("recordings", "plots"):
                continue
            closer = getattr(panel, "close", None)
            if closer is not None:
                try:
                    closer()
                except Exception:
                    traceback.print_exc()


def _md(text: str) -> str:
    from app.ui.common.text import escape_md

    return escape_md(text)
