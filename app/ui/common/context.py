"""What every browser tab of the dashboard shares: :class:`AppContext`.

One :class:`AppContext` per server holds the store, the job manager, the
robot, the notification log, the cache of decoded recordings and racket
paths, the registry of panels and the store poller. Each browser tab gets its
own :class:`~app.ui.common.view.ClientView` (selection, playback, camera, open tab,
ghosts); views and panels receive the context, never the server module.

Data changes (a recording uploaded in one tab, a run finished in the worker,
a write from another process) are noticed by polling ``store.data_version``
on one thread; every view and every :meth:`AppContext.subscribe` callback is
told.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import viser

    from app.jobs import JobManager
    from app.robots import Robot
    from app.store import Store

#: A view of one browser tab (:class:`~app.ui.common.view.ClientView`); the context
#: itself only calls its ``build_panel``, ``poll_store``, ``recording_changed`` and ``close``.
ClientView = Any

#: Seconds between two looks at ``store.data_version``.
POLL_PERIOD_S = 0.5

#: Background fills (ranking path, collision check, frontier, metrics) start
#: once no GUI callback has run for this long (s) ...
QUIET_S = 0.25
#: ... or after this long at the latest (s): a busy GUI never starves them.
QUIET_MAX_WAIT_S = 3.0


@dataclass(frozen=True)
class PanelSpec:
    """A panel every view builds: ``factory(view)`` inside a tab ``label``.

    Attributes
    ----------
    name : str
        Key of the panel in :attr:`ClientView.panels <app.ui.common.view.ClientView.panels>`.
    label : str
        Tab title.
    icon : str or None
        Name of a ``viser.Icon`` (e.g. ``"CHART_DOTS"``).
    factory : callable(view) -> object
        Builds the panel's widgets (called inside the tab's context). The
        object may have ``close()`` (called when the tab is closed).
    order : float
        Tabs are laid out by ascending order (Recordings 10, Plots 20,
        Train 30, Compare 35, Ranking 40, Export 50; others default to 60).
    """

    name: str
    label: str
    icon: str | None
    factory: Callable[[Any], Any]
    order: float = 60.0


@dataclass(frozen=True)
class RecordingsTab:
    """How a view builds its Recordings tab, the tab that holds the view's selection.

    The composition root (:mod:`app.ui.server`) gives the panels of
    :mod:`app.ui.recordings`; every view builds them itself inside its
    Recordings tab, ``panel`` before its first refresh and ``curation`` after it.

    Attributes
    ----------
    panel : callable(view) -> object
        The recordings list and the selection (``refresh(recs=None)``, ``train_choice()``).
    curation : callable(view) -> object
        Trimming and sets (``refresh()``, ``include_rejected``).
    """

    panel: Callable[[Any], Any]
    curation: Callable[[Any], Any]


@dataclass(frozen=True)
class RunTabs:
    """The tabs that show the run the Train tab shows: Ranking and Export.

    The composition root (:mod:`app.ui.server`) gives the panels of
    :mod:`app.ui.ranking` and :mod:`app.ui.export`; the Train panel
    (:mod:`app.ui.train`) builds them in their own tabs after its own and shows
    each run it shows in them (``show(run_id, primitive)``), so no tab imports another.

    Attributes
    ----------
    ranking : callable(view) -> object
        The Ranking tab's panel (``show``, ``run_id``, ``primitive``, ``close``).
    export : callable(view, on_uploaded=callable(run_id, primitive)) -> object
        The Export tab's panel (``show``); ``on_uploaded`` is called after a model upload was stored.
    """

    ranking: Callable[[Any], Any]
    export: Callable[..., Any]


class AppContext:
    """Shared state of one dashboard server.

    Parameters
    ----------
    server : viser.ViserServer
    store : app.store.Store
    robot : app.robots.Robot
    jobs : app.jobs.JobManager or None
    upload_limit_bytes : int
    recordings_tab : RecordingsTab
        The panels of every view's Recordings tab.
    run_tabs : RunTabs
        The panels of the tabs that show the Train tab's run.

    Attributes
    ----------
    server, store, robot, jobs, upload_limit_bytes
        As given.
    messages : deque of (title, body, color)
        The last notifications sent (tests and logs).
    panels : list of PanelSpec
        Registered panels, by registration.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        store: Store,
        robot: Robot,
        jobs: JobManager | None = None,
        *,
        upload_limit_bytes: int = 50_000_000,
        recordings_tab: RecordingsTab | None = None,
        run_tabs: RunTabs | None = None,
    ) -> None:
        self.server = server
        self.recordings_tab = recordings_tab
        self.run_tabs = run_tabs
        self.store = store
        self.robot = robot
        self.jobs = jobs
        self.upload_limit_bytes = int(upload_limit_bytes)
        #: The server-wide World (set by the Dashboard): each view adds its table and floor.
        self.world: Any = None
        self.messages: collections.deque[tuple[str, str, str]] = collections.deque(maxlen=200)
        self.panels: list[PanelSpec] = []
        self.lock = threading.RLock()
        self._views: dict[Any, ClientView] = {}
        self._subscribers: list[Callable[[], None]] = []
        self._recordings_cache: collections.OrderedDict[int, Any] = collections.OrderedDict()
        self._path_cache: dict[tuple[Any, ...], np.ndarray] = {}
        self._primitive_cache: collections.OrderedDict[int, Any] = collections.OrderedDict()
        self._memo: collections.OrderedDict[tuple[Any, ...], Any] = collections.OrderedDict()
        #: slots other modules keep shared state in (e.g. the frontier cache of app.ui.compare.tradeoff)
        self.extras: dict[str, Any] = {}
        self._seen_version = self.data_version()
        self._stop = threading.Event()
        self._poll_lock = threading.Lock()
        self._poller: threading.Thread | None = None
        self._quiet = threading.Condition()
        self._gui_calls = 0  # GUI callbacks running now
        self._gui_last = 0.0  # monotonic end of the last one
        self._awaited = 0  # callbacks waiting for background work right now

    # ------------------------------------------------------------ GUI vs background work
    @contextlib.contextmanager
    def gui_call(self) -> Iterator[None]:
        """Mark a GUI callback (or what one does) running: background fills
        wait (:meth:`wait_quiet`) instead of taking the CPU and the GIL from it."""
        with self._quiet:
            self._gui_calls += 1
        try:
            yield
        finally:
            with self._quiet:
                self._gui_calls -= 1
                self._gui_last = time.monotonic()
                self._quiet.notify_all()

    @contextlib.contextmanager
    def awaiting_background(self) -> Iterator[None]:
        """A GUI callback waits for background work (e.g. an upload's check
        result): meanwhile background fills do not wait for it to end."""
        with self._quiet:
            self._awaited += 1
            self._quiet.notify_all()
        try:
            yield
        finally:
            with self._quiet:
                self._awaited -= 1

    def wait_quiet(self, quiet_s: float = QUIET_S, max_wait_s: float = QUIET_MAX_WAIT_S) -> None:
        """Block (a background thread) until no GUI callback runs and none has for
        ``quiet_s`` seconds, or ``max_wait_s`` passed: heavy work for a panel the
        user may not look at waits for a pause in the clicking (the newest request
        then wins), and GUI callbacks keep the machine to themselves."""
        deadline = time.monotonic() + max_wait_s
        with self._quiet:
            while not self._stop.is_set() and not self._awaited:
                now = time.monotonic()
                if now >= deadline:
                    return
                if self._gui_calls == 0 and now - self._gui_last >= quiet_s:
                    return
                left = (self._gui_last + quiet_s - now) if self._gui_calls == 0 else deadline - now
                self._quiet.wait(max(min(left, deadline - now), 0.001))

    # ------------------------------------------------------------ views
    def views(self) -> list[ClientView]:
        """The open views (one per connected browser tab, plus a headless one in tests)."""
        with self.lock:
            return list(self._views.values())

    def add_view(self, key: Any, view: ClientView) -> None:
        with self.lock:
            self._views[key] = view

    def remove_view(self, key: Any) -> ClientView | None:
        with self.lock:
            return self._views.pop(key, None)

    def view_for(self, client: Any) -> ClientView | None:
        """The view of a ``viser.ClientHandle`` (or client id), None when it has none."""
        cid = getattr(client, "client_id", client)
        with self.lock:
            return self._views.get(cid)

    # ------------------------------------------------------------ panels
    def register_panel(
        self, name: str, label: str, factory: Callable[[Any], Any], *,
        icon: str | None = None, order: float = 60.0,
    ) -> PanelSpec:
        """Give every view (those open now and every later one) a tab ``label``
        holding ``factory(view)``; the panel is ``view.panels[name]``."""
        spec = PanelSpec(name, label, icon, factory, float(order))
        with self.lock:
            if any(p.name == name for p in self.panels):
                raise ValueError(f"a panel named {name!r} is registered already")
            self.panels.append(spec)
            views = list(self._views.values())
        for view in views:
            view.build_panel(spec)
        return spec

    # ------------------------------------------------------------ notifications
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
        ``title`` to ``client`` (None: everybody) and the views re-read the
        store; any other exception is printed and reported as an internal error.

        Returns
        -------
        object or None
            What ``fn`` returned, None when it raised.
        """
        try:
            with self.gui_call():
                return fn()
        except (ValueError, KeyError) as err:
            text = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
            self.notify(title, text, color="red", client=client)
            if isinstance(err, KeyError):
                self.refresh_views()
        except Exception as err:
            traceback.print_exc()
            self.notify("Internal error", f"{type(err).__name__}: {err}", color="red", client=client)
        return None

    def guard(self, callback: Callable[[Any], Any], *, title: str = "Not done") -> Callable[[Any], Any]:
        """``callback(event)`` wrapped by :meth:`run_guarded` (errors go to ``event.client``)."""

        @functools.wraps(callback)
        def guarded(event: Any) -> Any:
            return self.run_guarded(lambda: callback(event), getattr(event, "client", None), title=title)

        return guarded

    # ------------------------------------------------------------ data changes
    def data_version(self) -> int:
        v = self.store.data_version
        return int(v() if callable(v) else v)

    def subscribe(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback()`` (on the poller thread) after the store changed,
        whoever changed it. Returns a function that unsubscribes."""
        with self.lock:
            self._subscribers.append(callback)

        def unsubscribe() -> None:
            with self.lock:
                if callback in self._subscribers:
                    self._subscribers.remove(callback)

        return unsubscribe

    def poll(self) -> bool:
        """Look at ``store.data_version`` once; on a change tell every view and
        subscriber. True when something changed."""
        with self._poll_lock:  # a caller waits for a poll in flight (and sees its result)
            try:
                v = self.data_version()
            except Exception:  # store closed during shutdown
                return False
            if v == self._seen_version:
                return False
            self._seen_version = v
            self.refresh_views()
            with self.lock:
                subs = list(self._subscribers)
            for cb in subs:
                try:
                    cb()
                except Exception:
                    traceback.print_exc()
            return True

    def refresh_views(self) -> None:
        """Every view re-reads the store (lists, vanished selections, new runs)."""
        for view in self.views():
            try:
                view.poll_store()
            except Exception:
                traceback.print_exc()

    def start_polling(self, period: float = POLL_PERIOD_S) -> None:
        """Start the poller thread (idempotent)."""
        if self._poller is not None:
            return

        def run() -> None:
            while not self._stop.wait(period):
                self.poll()

        self._poller = threading.Thread(target=run, name="lsdp-store-poll", daemon=True)
        self._poller.start()

    def close(self) -> None:
        """Stop the poller and close every view."""
        self._stop.set()
        with self._quiet:
            self._quiet.notify_all()
        if self._poller is not None:
            self._poller.join(2.0)
            self._poller = None
        for key, view in list(self._views.items()):
            self.remove_view(key)
            view.close()
        for extra in list(self.extras.values()):
            closer = getattr(extra, "close", None)
            if closer is not None:
                closer()

    # ------------------------------------------------------------ caches
    def get_recording(self, rec_id: int) -> Any:
        """A stored recording (cached: its arrays never change once stored; when
        its balls do, :meth:`reload_recording` drops the copy)."""
        with self.lock:
            rec = self._recordings_cache.get(rec_id)
            if rec is None:
                rec = self.store.get_recording(rec_id)
                self._recordings_cache[rec_id] = rec
                while len(self._recordings_cache) > 8:
                    self._recordings_cache.popitem(last=False)
            return rec

    def forget_recording(self, rec_id: int) -> None:
        """Drop the cached copy of recording ``rec_id``."""
        with self.lock:
            self._recordings_cache.pop(rec_id, None)

    def drop_stale_recordings(self, recs: list[Any]) -> set[int]:
        """Drop cached recordings whose balls were attached or removed elsewhere;
        returns their ids."""
        stale: set[int] = set()
        with self.lock:
            for r in recs:
                cached = self._recordings_cache.get(r.id)
                if cached is not None and (cached.balls is not None) != r.has_balls:
                    del self._recordings_cache[r.id]
                    stale.add(r.id)
        return stale

    def reload_recording(self, rec_id: int) -> None:
        """Forget recording ``rec_id``'s cached copy and redraw every view showing it."""
        self.forget_recording(rec_id)
        for view in self.views():
            view.recording_changed(rec_id)

    def fk_path(self, key: tuple[Any, ...], q: np.ndarray) -> np.ndarray | None:
        """Racket-centre path (M, 3) m of joint angles ``q`` (M, n), cached by ``key``."""
        with self.lock:
            path = self._path_cache.get(key)
        if path is None:
            try:
                path = np.asarray(self.robot.fk_path(q), dtype=np.float64)
            except Exception:
                return None
            with self.lock:
                if len(self._path_cache) > 128:
                    self._path_cache.clear()
                self._path_cache[key] = path
        return path

    def primitive(self, run_id: int) -> Any:
        """The (latest) primitive of run ``run_id`` (cached; a run's primitive never
        changes once stored), None when it has none."""
        with self.lock:
            hit = self._primitive_cache.get(int(run_id))
        if hit is not None:
            return hit
        try:
            prim = self.store.primitive_for_run(int(run_id))
        except KeyError:
            return None
        if prim is not None:
            with self.lock:
                self._primitive_cache[int(run_id)] = prim
                while len(self._primitive_cache) > 64:
                    self._primitive_cache.popitem(last=False)
        return prim

    def memo(self, key: tuple[Any, ...], compute: Callable[[], Any]) -> Any:
        """``compute()`` once per ``key`` (shared by all views; at most 4096 kept).
        Keys must name everything the value depends on (ids and windows)."""
        with self.lock:
            if key in self._memo:
                self._memo.move_to_end(key)
                return self._memo[key]
        value = compute()
        with self.lock:
            self._memo[key] = value
            while len(self._memo) > 4096:
                self._memo.popitem(last=False)
        return value

    def forget_run(self, run_id: int) -> None:
        """Drop cached values of run ``run_id`` (it was deleted)."""
        with self.lock:
            self._primitive_cache.pop(int(run_id), None)
            for key in [k for k in self._memo if len(k) > 1 and k[0] == "run" and k[1] == int(run_id)]:
                del self._memo[key]

    def latest_run(self, demo_id: int | None) -> int | None:
        """Newest finished training run with a primitive trained on ``demo_id``
        (never a λ sweep or a ranking check); None when there is none."""
        if demo_id is None:
            return None
        return self.store.latest_training_run(int(demo_id))
