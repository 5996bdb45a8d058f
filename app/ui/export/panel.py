"""Safety check, model export (download) and model import (upload).

Part of the training side of the dashboard (issue 6, collisions issue 13). The
panel lives in its own tab ("Export") and shows, for the primitive currently shown:

- the result of the limit check (joint position, velocity and acceleration
  over the primitive's whole duration, against the robot's limits), as
  "pass" or a table of which joint exceeds what, by how much and when; the
  violating stretches are shaded on the joint plots;
- the collision and workspace check (:func:`app.export.collision.check_collisions`:
  arm and racket against the mount, table, floor, extra obstacles and
  themselves), run in the background: the first contact (time, bodies,
  penetration) and the minimum clearance; on a contact the playback jumps to
  it, the colliding links (and what they hit) turn red, the contact
  intervals are shaded. The obstacles are edited in the "Obstacles" folder
  (:mod:`app.ui.export.view`), shared by every tab;
- **Download model**: sends :meth:`Primitive.to_json` to the browser that
  clicked. A primitive that fails either check is only sent after an explicit
  confirmation in a modal ("Download anyway");
- **Upload model**: a model JSON is read back (size limit, validated with
  :meth:`Primitive.from_json`, joint count checked against the robot), stored
  as a run with its primitive (so it survives a restart) and played.

The numerics (the checks themselves) live in :func:`app.core.evaluate.joint_limits.check_limits`
and :mod:`app.export.collision`; this module only formats and routes. The
functions the GUI callbacks call are public (:meth:`SafetyPanel.request_download`,
:meth:`SafetyPanel.confirm_download`, :meth:`SafetyPanel.upload`) so tests
drive exactly what a click does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import html
import threading
from typing import TYPE_CHECKING, Any, Callable

from app.ui.export.check import (
    CHECK_RATE_HZ,
    MAX_MODEL_BYTES,
    ExportNeedsConfirmation,
    LimitViolation,
    SafetyReport,
    add_collisions,
    check_primitive,
    export_model,
    fingerprint,
    load_model,
    model_filename,
    report_html,
    store_uploaded,
)

if TYPE_CHECKING:  # pragma: no cover
    import viser

    from app.core import Primitive

__all__ = [
    "CHECK_RATE_HZ",
    "MAX_MODEL_BYTES",
    "ExportNeedsConfirmation",
    "LimitViolation",
    "SafetyReport",
    "SafetyPanel",
    "check_primitive",
    "export_model",
    "load_model",
    "model_filename",
    "report_html",
    "store_uploaded",
]


# ---------------------------------------------------------------------------
# the panel
# ---------------------------------------------------------------------------


def default_scene_has_table(robot: Any) -> bool:
    """Whether the robot's default scene has a table (the WAM's lab mount, or a robot's scene file)."""
    from app.export.obstacles import SceneError, default_scene

    try:
        return default_scene(robot).table is not None
    except SceneError:
        return False


class SafetyPanel:
    """Limit and collision check, obstacles, **Download model** and **Upload model** (tab "Export").

    Parameters
    ----------
    dashboard : ClientView
        The browser tab's view (``gui``, ``store``, ``robot``, ``notify``,
        ``show_primitive``, ``shade``, ``player``, ``target``).
    on_uploaded : callable, optional
        ``on_uploaded(run_id, primitive)`` after an upload was stored (the
        training panel uses it to show the run everywhere).
    """

    def __init__(
        self,
        dashboard: Any,
        *,
        on_uploaded: Callable[[int, Primitive], None] | None = None,
        max_bytes: int = MAX_MODEL_BYTES,
    ) -> None:
        from concurrent.futures import ThreadPoolExecutor

        from app.ui.export.view import ContactOverlay, ObstacleEditor

        self.dashboard = dashboard
        self.max_bytes = int(max_bytes)
        self._on_uploaded = on_uploaded
        self._lock = threading.RLock()
        self.primitive: Primitive | None = None
        self.run_id: int | None = None
        self.report: SafetyReport | None = None
        self._what = ""
        self._modals: dict[int, Any] = {}
        # (run id, fingerprint, scene) -> report with its collisions
        self._cache: dict[tuple[int, str, Any], SafetyReport] = {}
        self._checker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-collision")
        self._pending: Any = None  # the Future of the running collision check
        self._generation = 0
        #: (filename, bytes) of the last file sent (for tests and the log).
        self.last_download: tuple[str, bytes] | None = None
        #: report of the last export that needed a confirmation.
        self.pending_confirmation: SafetyReport | None = None

        gui = dashboard.gui
        robot = dashboard.robot
        tool = getattr(robot, "end_effector", "end effector")
        table = "the table, " if default_scene_has_table(robot) else ""
        gui.add_markdown(
            "**Safety check** — the primitive over its whole duration against the "
            f"robot's joint position, velocity and acceleration limits, and its arm and {tool} "
            f"against the mount, {table}the floor and themselves."
        )
        self.result_html = gui.add_html(report_html(None))
        self.jump_button = gui.add_button("Go to the first contact", disabled=True)
        self.jump_button.on_click(dashboard.guard(lambda _e: self.jump_to_contact()))
        self.download_button = gui.add_button("Download model", icon=None, disabled=True)
        self.download_button.on_click(dashboard.guard(self._on_download_click, title="Not exported"))
        self.overlay = ContactOverlay(dashboard.target, dashboard.robot)
        self.obstacles = ObstacleEditor(dashboard, self._on_scene_change)
        gui.add_divider()
        gui.add_markdown(
            f"Load a model JSON back (at most {self.max_bytes / 1e6:.0f} MB); it is stored as a run and played."
        )
        self.upload_button = gui.add_upload_button("Upload model", mime_type="application/json")
        self.upload_button.on_upload(dashboard.guard(self._on_upload, title="Model not loaded"))
        from app.ui.common.uploads import install_upload_guard

        # an over-large model is refused when its upload starts, before viser buffers it
        self.early_guard = install_upload_guard(dashboard.target, self.upload_button, self._refuse_early)

    @property
    def scene(self) -> Any:
        """The collision scene every tab checks against (see :mod:`app.ui.export.view`)."""
        from app.ui.export.view import shared_scene

        return shared_scene(self.dashboard.ctx, self.dashboard.robot)

    # -- state -------------------------------------------------------------
    def show(self, run_id: int | None, primitive: Primitive | None) -> SafetyReport | None:
        """Check and display ``primitive`` (None clears). Returns the report.

        The limit check is immediate; the collision check runs in the
        background (:meth:`wait_checked`) and then updates the result, the 3D
        overlay, the shading and, on a contact, the playback time.
        Nothing happens once the tab is gone (``dashboard.closed``).
        """
        if getattr(self.dashboard, "closed", False):
            return None
        report: SafetyReport | None = None
        what = ""
        scene = self.scene
        if primitive is not None:
            try:
                # a run's primitive never changes once stored: check it once per scene
                key = (int(run_id), fingerprint(primitive), scene) if run_id is not None else None
                report = self._cache.get(key) if key is not None else None
                if report is None:
                    report = check_primitive(primitive, self.dashboard.robot, scene, collisions=False)
            except ValueError as exc:
                report = None
                what = f"check impossible: {exc}"
            else:
                what = f"run #{run_id} ({primitive.method})" if run_id is not None else str(primitive.method)
        with self._lock:
            self._generation += 1
            generation = self._generation
            self.primitive, self.run_id, self.report, self._what = primitive, run_id, report, what
        self._render(report, what)
        self.download_button.disabled = primitive is None
        if report is not None and primitive is not None and report.collision_note == "pending":
            self._pending = self._checker.submit(self._check_collisions, generation, report, primitive, run_id,
                                                 scene)
        elif report is not None:
            self._after_collisions(report)
        return report

    def _render(self, report: SafetyReport | None, what: str) -> None:
        self.result_html.content = report_html(report, what=what) if report or not what else (
            f"<p style='font-size:0.85em;color:#c92a2a'>{html.escape(what)}</p>"
        )
        self.dashboard.shade("limits", report.spans if report is not None else None)
        if report is None or report.collision_note:
            self.dashboard.shade("collisions", None)
            self.overlay.hide()
            self.jump_button.disabled = True

    def _check_collisions(self, generation: int, report: SafetyReport, primitive: Primitive,
                          run_id: int | None, scene: Any) -> SafetyReport:
        """Background: the collision check, then show it if the primitive is still the one shown."""
        ctx = getattr(self.dashboard, "ctx", None)
        if ctx is not None:  # the Export tab's check waits for a pause in the GUI callbacks
            ctx.wait_quiet()
            with self._lock:
                if generation != self._generation:  # another primitive is shown meanwhile: it wins
                    return report
        done = dataclasses.replace(report)
        add_collisions(done, primitive, self.dashboard.robot, scene)
        if run_id is not None:
            self._cache[(int(run_id), fingerprint(primitive), scene)] = done
            while len(self._cache) > 32:
                self._cache.pop(next(iter(self._cache)))
        with self._lock:
            if generation != self._generation:
                return done
            self.report = done
            what = self._what
        self._render(done, what)
        self._after_collisions(done, jump=True)
        return done

    def _after_collisions(self, report: SafetyReport, *, jump: bool = False) -> None:
        """Shade the contact intervals, show the red overlay and (``jump``) move the playback there."""
        if getattr(self.dashboard, "closed", False):
            return
        hit = report.first_contact()
        if hit is None:
            self.dashboard.shade("collisions", None)
            self.overlay.hide()
            self.jump_button.disabled = True
            return
        spans = [(c.time, c.end) for c in report.collisions[0].contacts] if report.collisions else []
        self.dashboard.shade("collisions", spans, color="rgba(220,30,30,0.22)")
        self.jump_button.disabled = False
        self._show_contact(report, hit)
        if jump:
            self.jump_to_contact()

    def _show_contact(self, report: SafetyReport, hit: tuple[int, Any]) -> None:
        demo, contact = hit
        with self._lock:
            primitive = self.primitive
        if primitive is None:
            return
        robot = self.dashboard.robot
        order = robot.column_order(robot.limits_for(primitive.joint_names, "primitive")[0], "primitive")
        q = primitive.evaluate([contact.time], 0, demo)[0, order]
        at = report.collisions[demo].colliding_bodies(contact.time)
        names = {o.name: o for o in self.scene.all_obstacles()}
        self.overlay.show(q, at, [names[b] for b in at if b in names])

    def jump_to_contact(self) -> float | None:
        """Pause the playback at the first contact (its time on the clip), return that time."""
        with self._lock:
            report = self.report
        hit = report.first_contact() if report is not None else None
        if hit is None:
            return None
        player = self.dashboard.player
        player.pause()
        player.seek(hit[1].time)
        return hit[1].time

    def wait_checked(self, timeout: float = 60.0) -> SafetyReport | None:
        """Wait for the background collision check of the shown primitive; the report."""
        future = self._pending
        if future is not None:
            ctx = getattr(self.dashboard, "ctx", None)  # (a download callback waits: the check must not)
            with ctx.awaiting_background() if ctx is not None else contextlib.nullcontext():
                future.result(timeout=timeout)
        with self._lock:
            return self.report

    def _on_scene_change(self, scene: Any) -> None:
        """The obstacles changed: check the shown primitive again."""
        with self._lock:
            primitive, run_id = self.primitive, self.run_id
        if primitive is not None:
            self.show(run_id, primitive)

    def close(self) -> None:
        self._checker.shutdown(wait=False, cancel_futures=True)

    # -- download ----------------------------------------------------------
    def request_download(self, client: Any | None) -> str:
        """What a click on **Download model** does.

        Returns
        -------
        str
            ``"sent"`` when the file went to ``client``, ``"confirm"`` when the
            primitive fails the check and a confirmation modal was opened
            instead, ``"none"`` when there is no primitive.
        """
        with self._lock:
            primitive, run_id = self.primitive, self.run_id
        if primitive is None:
            self.dashboard.notify("Nothing to download", "Train a run or select one first.", color="yellow", client=client)
            return "none"
        report = self.wait_checked()
        try:
            name, data, _ = export_model(primitive, self.dashboard.robot, run_id=run_id, report=report,
                                         scene=self.scene)
        except ExportNeedsConfirmation as exc:
            self._open_confirm(client, exc.report)
            return "confirm"
        self._send(client, name, data)
        return "sent"

    def confirm_download(self, client: Any | None) -> str:
        """What **Download anyway** in the confirmation modal does: send regardless."""
        with self._lock:
            primitive, run_id = self.primitive, self.run_id
            modal = self._modals.pop(id(client), None)
        if modal is not None:
            try:
                modal.close()
            except Exception:  # already closed by the browser
                pass
        if primitive is None:
            return "none"
        name, data, report = export_model(primitive, self.dashboard.robot, run_id=run_id, confirmed=True,
                                          report=self.wait_checked(), scene=self.scene)
        self._send(client, name, data)
        if not report.ok:
            self.dashboard.notify(
                "Exported a primitive that fails the safety check",
                report.summary(),
                color="orange",
                client=client,
            )
        return "sent"

    def _send(self, client: Any | None, name: str, data: bytes) -> None:
        if client is None:
            self.last_download = (name, data)
            return
        client.send_file_download(name, data, save_immediately=True)
        self.last_download = (name, data)

    def _open_confirm(self, client: Any | None, report: SafetyReport) -> None:
        self.pending_confirmation = report
        if client is None:
            return
        with self._lock:
            old = self._modals.pop(id(client), None)
        if old is not None:
            try:
                old.close()
            except Exception:
                pass
        title = ("Primitive exceeds the robot's limits" if not report.limits_ok
                 else "Primitive collides")
        modal = client.gui.add_modal(title)
        with modal:
            client.gui.add_html(report_html(report))
            client.gui.add_markdown(
                "The robot's controllers may refuse this movement, or it may hit the robot, its mount or "
                "the scene. Download anyway?"
            )
            yes = client.gui.add_button("Download anyway", color="red")
            no = client.gui.add_button("Cancel export")

        @yes.on_click
        @self.dashboard.guard
        def _(event: viser.GuiEvent) -> None:
            self.confirm_download(event.client)

        @no.on_click
        def _(event: viser.GuiEvent) -> None:
            with self._lock:
                m = self._modals.pop(id(client), None)
            if m is not None:
                m.close()

        with self._lock:
            self._modals[id(client)] = modal

    def _on_download_click(self, event: viser.GuiEvent) -> None:
        self.request_download(event.client)

    # -- upload ------------------------------------------------------------
    def upload(self, name: str, content: bytes, client: Any | None = None) -> int | None:
        """What an upload does: validate, store as a run, show. Returns the run id.

        Errors go to a notification naming the file and field; nothing is stored.
        """
        try:
            primitive = load_model(name, content, self.dashboard.robot, max_bytes=self.max_bytes)
        except ValueError as exc:
            self.dashboard.notify("Model not loaded", str(exc), color="red", client=client)
            return None
        run_id = store_uploaded(self.dashboard.store, primitive, name)
        if self._on_uploaded is not None:
            self._on_uploaded(run_id, primitive)
        else:
            self.dashboard.show_primitive(primitive, run_id=run_id)
            self.show(run_id, primitive)
        self.dashboard.notify("Model loaded", f"{name} stored as run #{run_id}.", color="green", client=client)
        return run_id

    def _refuse_early(self, client_id: int, filename: str, size: int) -> bool:
        """Size check when a model upload starts; True (and a notification) when refused."""
        if size <= self.max_bytes:
            return False
        self.dashboard.notify(
            "Model not loaded",
            f"{filename or 'upload'}: {size / 1e6:.1f} MB is larger than the {self.max_bytes / 1e6:.1f} MB "
            "limit for a model file",
            color="red", client=self.dashboard.server.get_clients().get(client_id),
        )
        return True

    def _on_upload(self, event: viser.GuiEvent) -> None:
        f = event.target.value
        self.upload(f.name, f.content, event.client)
