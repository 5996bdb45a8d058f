"""The lsdp-studio dashboard: a viser server showing the session store.

:class:`Dashboard` makes the shared :class:`~app.ui.common.context.AppContext`
(store, jobs, robot, notifications, store poller, panel registry) and one
:class:`~app.ui.common.view.ClientView` per browser tab (selection, playback,
camera, open tab, ghosts are per tab; recordings and runs are shared and
every tab sees changes to them). Panels receive the view and never import
this module; they are registered with :meth:`Dashboard.register_panel`.

``main(argv)`` is the entry point of ``lsdp serve``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import viser

if TYPE_CHECKING:
    from app.jobs import JobManager
    from app.robots import Robot
    from app.store import Store

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
DEFAULT_UPLOAD_MB = 50.0
BUILTIN_NAME = "Built-in teach-in session"


def ensure_builtin_session(store: Store, robot: Robot | None = None) -> int | None:
    """Load the built-in teach-in session into an empty store.

    The session is a 7-DoF WAM recording: with a ``robot`` whose joints are
    not the WAM's (``--robot``, ``--urdf``) it is not loaded, and the
    dashboard starts empty.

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
    if robot is not None and tuple(robot.joint_names) != tuple(rec.joint_names):
        return None  # a WAM session: never played on another arm, even one with 7 joints
    rec_id = store.add_recording(rec, name=BUILTIN_NAME)
    demos = segment.segment(rec, len(synthetic.SESSION_MOVES), duration=1.0)
    store.add_demonstrations(rec_id, [(int(x.start), int(x.stop)) for x in demos])
    return rec_id


class Dashboard:
    """The dashboard of one viser server over one session store.

    Builds the :class:`~app.ui.common.context.AppContext` (shared by every browser
    tab) and gives each connecting tab its own
    :class:`~app.ui.common.view.ClientView` (``server.on_client_connect``); a tab's
    view is closed when it disconnects.

    Parameters
    ----------
    server : viser.ViserServer
    store : app.store.Store
    robot : app.robots.Robot
    jobs : app.jobs.JobManager or None
        Training worker(s), used by the Training panel.
    load_builtin : bool
        Load the built-in teach-in session when the store is empty.
    upload_limit_mb : float
        Largest accepted upload (MB, 10^6 bytes).
    rate_hz : float
        Playback frame rate of every view (30–60 Hz).
    start_player : bool
        Start the views' player threads (tests of pure state may not need them).
    per_client : bool
        Give every connecting tab its own view (the dashboard). False: no
        views are made on connect; use :meth:`headless_view` (tests, scripts).

    Attributes
    ----------
    server, store, robot, jobs
        As given.
    ctx : AppContext
    world : app.ui.common.scene.World
        Lights, table, floor and the starting camera (server-wide).
    builtin_recording_id : int or None
        Id of the built-in recording when this start loaded it (first start).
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
        per_client: bool = True,
    ) -> None:
        from app.ui.common.context import AppContext
        from app.ui.common.scene import World

        self.server = server
        self.store = store
        self.robot = robot
        self.jobs = jobs
        self.rate_hz = float(rate_hz)
        self.start_player = bool(start_player)
        self.builtin_recording_id: int | None = None
        self._closed = False
        self._view_ready = threading.Condition()
        if load_builtin:
            try:
                self.builtin_recording_id = ensure_builtin_session(store, robot)
            except Exception as err:  # the dashboard still starts without it
                warnings.warn(f"could not load the built-in session: {err}")
        self.ctx = AppContext(server, store, robot, jobs, upload_limit_bytes=int(upload_limit_mb * 1e6),
                              recordings_tab=_recordings_tab(), run_tabs=_run_tabs())
        server.gui.configure_theme(
            control_width="large", show_share_button=False, brand_color=(40, 120, 255),
            titlebar_content=_titlebar(),  # the app's logo (static/, issue 13)
        )
        self.world = World(server, robot)
        self.ctx.world = self.world
        from app.ui.compare import panel as compare

        self.ctx.register_panel("compare", "Compare", compare.attach, icon="CHART_DOTS", order=35)
        if per_client:
            server.on_client_connect(self._on_connect)
            server.on_client_disconnect(self._on_disconnect)
        self.ctx.start_polling()

    # ------------------------------------------------------------ views
    def _on_connect(self, client: Any) -> None:
        if self._closed:
            return
        from app.ui.common.view import ClientView

        try:
            view = ClientView(self.ctx, client, rate_hz=self.rate_hz, start_player=self.start_player)
        except Exception:
            traceback.print_exc()
            return
        self.ctx.add_view(client.client_id, view)
        with self._view_ready:
            self._view_ready.notify_all()

    def _on_disconnect(self, client: Any) -> None:
        view = self.ctx.remove_view(client.client_id)
        if view is not None:
            view.close()

    def headless_view(self) -> Any:
        """A view on the server-wide GUI and scene (made once; tests, scripts)."""
        from app.ui.common.view import ClientView

        view = self.ctx.view_for("headless")
        if view is None:
            view = ClientView(self.ctx, self.server, rate_hz=self.rate_hz, start_player=self.start_player)
            self.ctx.add_view("headless", view)
        return view

    def views(self) -> list[Any]:
        """The open views (one per connected tab)."""
        return self.ctx.views()

    def wait_views(self, n: int = 1, timeout: float = 30.0) -> list[Any]:
        """Block until at least ``n`` tabs have a view (tests); returns the views."""
        deadline = time.monotonic() + timeout
        with self._view_ready:
            while len([v for v in self.ctx.views() if v.client is not None]) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._view_ready.wait(min(left, 0.1))
        return [v for v in self.ctx.views() if v.client is not None]

    def register_panel(self, name: str, label: str, factory: Callable[[Any], Any], *,
                       icon: str | None = None, order: float = 60.0) -> Any:
        """:meth:`AppContext.register_panel <app.ui.common.context.AppContext.register_panel>`."""
        return self.ctx.register_panel(name, label, factory, icon=icon, order=order)

    def notify(self, title: str, body: str, *, color: str = "blue", client: Any = None) -> None:
        """A notification to ``client`` (None: every connected tab)."""
        self.ctx.notify(title, body, color=color, client=client)

    @property
    def messages(self) -> Any:
        return self.ctx.messages

    # ------------------------------------------------------------ close
    def close(self) -> None:
        """Stop the poller and every view's player (the server and jobs are the caller's)."""
        if self._closed:
            return
        self._closed = True
        self.ctx.close()


# ---------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lsdp serve", description="Open the lsdp-studio teach-in dashboard (viser)."
    )
    p.add_argument("--host", default=DEFAULT_HOST,
                   help="interface to bind (default 127.0.0.1; 0.0.0.0 opens it to the network, "
                        "and then every client needs the access token)")
    p.add_argument("--token", default=None,
                   help="access token off loopback (default: a random one, printed in the URL at start); "
                        "given with the default host, it is required there too")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help="port (default 8080; a busy port moves to the next free one; 0 = any)")
    p.add_argument("--store", type=Path, default=None,
                   help="session store file (default: the user data directory's session.sqlite)")
    from app.robots import available_robots

    p.add_argument("--robot", default="wam7", metavar="NAME",
                   help=f"robot of the registry (lsdp robot list; available: {', '.join(available_robots())}; "
                        "default wam7)")
    p.add_argument("--urdf", type=Path, default=None, help="use this robot URDF instead of --robot")
    p.add_argument("--joint-map", default=None,
                   help="with --urdf: the data's joint names -> URDF joints: 'data_a=urdf_a,...', URDF "
                        "names in the data's column order 'urdf_a,urdf_b,...', or a JSON file with either")
    p.add_argument("--mount", default=None,
                   help="the robot's mount (the WAM: lab or upright; default: the robot's default_mount)")
    p.add_argument("--max-upload-mb", type=float, default=DEFAULT_UPLOAD_MB,
                   help="largest accepted upload in MB (default 50)")
    p.add_argument("--workers", type=int, default=1, help="training worker processes (default 1)")
    p.add_argument("--open", action="store_true", help="open the dashboard in a web browser")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser (the default)")
    from app.live.serve import add_options as add_live_options  # --listen, --zmq, --watch (app.live)

    add_live_options(p)
    from app.ui.execute import add_options as add_execute_options  # --sim-robot, --allow-motion

    add_execute_options(p)
    return p


def make_robot(urdf: Path | None, joint_map: str | None, mount: str | None = None, robot: str = "wam7") -> Any:
    from app.robots import get_robot, load_robot

    if urdf is not None:
        return load_robot(urdf, joint_map=joint_map)
    if joint_map is not None:
        raise ValueError("--joint-map needs --urdf")
    return get_robot(robot, mount=mount)


def make_jobs(store_path: Path, n_workers: int = 1) -> JobManager:
    """The JobManager (training worker processes) on the store at ``store_path``."""
    from app.jobs import JobManager

    return JobManager(store_path, n_workers=n_workers)


def _titlebar() -> Any:
    """viser's title bar with the lsdp-studio logo (None when the asset is missing)."""
    try:
        from app.export.assets import titlebar_config

        return titlebar_config()
    except OSError:
        return None


def _recordings_tab() -> Any:
    """The panels of every view's Recordings tab (:mod:`app.ui.recordings`)."""
    from app.ui.common.context import RecordingsTab
    from app.ui.recordings.curation import CurationPanel
    from app.ui.recordings.panel import RecordingsPanel

    return RecordingsTab(panel=RecordingsPanel, curation=CurationPanel)


def _run_tabs() -> Any:
    """The Ranking and Export panels the Train panel shows its run in."""
    from app.ui.common.context import RunTabs
    from app.ui.export.panel import SafetyPanel
    from app.ui.ranking.panel import RankingPanel

    return RunTabs(ranking=RankingPanel, export=SafetyPanel)


def attach_part2(dashboard: Dashboard) -> None:
    """Register the Train/Ranking/Export panels (:func:`app.ui.train.panel.attach`)
    for every view."""
    from app.ui.train import panel as training

    dashboard.register_panel("training", "", training.attach, order=30)
    from app.ui.train import tuning  # sweep's hook: the Tuning tab (λ sweeps and λ-choice rules)

    tuning.register(dashboard)
    from app.ui import generalise  # policy's hook: the Generalise tab (app/ui/generalise/)

    generalise.register(dashboard)
    from app.ui import improve  # improve's hook: the Improve tab (policy search on the ranking)

    improve.register(dashboard)


def train_builtin(dashboard: Dashboard) -> int | None:
    """On the first start (the built-in session was just loaded), queue one run
    with the Train panel's defaults on the first demonstration, so that a
    newcomer sees a learned primitive on the ghost without touching anything.

    Returns the run id, or None when nothing was queued (not a first start,
    no worker).
    """
    if dashboard.builtin_recording_id is None or dashboard.jobs is None:
        return None
    from app.ui.train.settings import default_settings

    demos = dashboard.store.list_demonstrations(dashboard.builtin_recording_id)
    if not demos:
        return None
    s = default_settings("lsdp")
    run_id = int(dashboard.store.create_run(s.method, s.lambda1, s.lambda2, [demos[0].id], s.options))
    dashboard.jobs.submit(run_id)
    return run_id


def main(argv: Sequence[str] | None = None) -> int:
    """``lsdp serve``: run the dashboard until Ctrl-C. Returns the exit code."""
    args = build_parser().parse_args(list(argv) if argv is not None else None)
    from app.store import Store, default_store_path

    from app.ui import auth

    try:  # off loopback every client needs the token (app.ui.auth)
        gate = auth.TokenGate(args.token or auth.new_token()) if (
            args.token is not None or auth.needs_token(args.host)) else None
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    store_path = Path(args.store) if args.store is not None else default_store_path()
    try:
        robot = make_robot(args.urdf, args.joint_map, args.mount, args.robot)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from app.store import StoreError
    from app.store.lock import StoreLock

    lock = StoreLock(store_path, role="lsdp server")  # harden: one server per store file
    store = None
    try:
        lock.acquire()
        store = Store(store_path)
    except StoreError as err:
        lock.release()
        print(f"error: {err}", file=sys.stderr)
        return 1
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
    jobs = server = dashboard = live = execute = None
    try:
        jobs = make_jobs(store_path, args.workers)
        try:
            server = auth.gated_viser_server(args.host, args.port, gate, label="lsdp-studio", verbose=False)
        except RuntimeError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        lock.update(port=server.get_port())
        dashboard = Dashboard(server, store, robot, jobs, upload_limit_mb=args.max_upload_mb)
        attach_part2(dashboard)
        from app.ui.live.panel import LiveSourceError, start_for  # live capture (app.live): sources + Live panel

        try:
            live = start_for(dashboard, args)
        except LiveSourceError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        from app.ui.execute import start_for as start_execute  # the Execute tab and its target

        try:
            execute = start_execute(dashboard, args)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        train_builtin(dashboard)
        host = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
        url = auth.url_with_token(f"http://{host}:{server.get_port()}/", gate.token if gate is not None else None)
        print(f"lsdp-studio dashboard: {url}   (store: {store_path}; Ctrl-C to stop)", flush=True)
        if gate is not None:
            print(f"  reachable at {args.host}:{server.get_port()}: every client needs the token in this URL",
                  flush=True)
        print(f"live joint states: {', '.join(live.hub.addresses) or 'off'}", flush=True)
        if execute is not None:
            print(f"Execute tab target: {execute.controller.target.label}", flush=True)
        if args.open and not args.no_browser:
            import webbrowser

            threading.Thread(target=webbrowser.open, args=(url,), daemon=True).start()
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        print("lsdp-studio: shutting down", file=sys.stderr, flush=True)
        if execute is not None:
            execute.close()  # a motion stops (jerk-limited) before the server goes
        if live is not None:
            live.close()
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
        lock.release()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
