"""Safety check, model export (download) and model import (upload).

Part of the training side of the dashboard (issue 6). The panel lives in its
own tab ("Export") and shows, for the primitive currently shown:

- the result of the limit check (joint position, velocity and acceleration
  over the primitive's whole duration, against the robot's limits), as
  "pass" or a table of which joint exceeds what, by how much and when;
- **Download model**: sends :meth:`Primitive.to_json` to the browser that
  clicked. A primitive that fails the check is only sent after an explicit
  confirmation in a modal ("Download anyway");
- **Upload model**: a model JSON is read back (size limit, validated with
  :meth:`Primitive.from_json`, joint count checked against the robot), stored
  as a run with its primitive (so it survives a restart) and played.

The numerics (the check itself) live in :func:`app.core.metrics.check_limits`;
this module only formats and routes. The functions the GUI callbacks call are
public (:meth:`SafetyPanel.request_download`, :meth:`SafetyPanel.confirm_download`,
:meth:`SafetyPanel.upload`) so tests drive exactly what a click does.
"""

from __future__ import annotations

import html
import math
import re
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import viser

    from app.core import Primitive

__all__ = [
    "MAX_MODEL_BYTES",
    "ExportNeedsConfirmation",
    "LimitViolation",
    "SafetyReport",
    "SafetyPanel",
    "check_primitive",
    "export_model",
    "load_model",
    "model_filename",
    "store_uploaded",
]

#: Largest model file accepted from the browser (bytes). A primitive with
#: 500 features × 7 joints is well under 1 MB of JSON.
MAX_MODEL_BYTES = 5 * 1024 * 1024

#: Samples per second of primitive time used by the limit check.
CHECK_RATE_HZ = 1000.0


# ---------------------------------------------------------------------------
# the check, as plain data
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LimitViolation:
    """One joint exceeding one limit.

    Attributes
    ----------
    joint : str
        Joint name.
    quantity : str
        ``"position"`` (rad), ``"velocity"`` (rad/s) or ``"acceleration"`` (rad/s²).
    value : float
        The worst value reached (signed position; |q̇| or |q̈| for the others).
    limit : float
        The limit it exceeds (the bound on the side it was exceeded), same unit.
    time : float
        First time the limit is exceeded, seconds on the primitive's time axis.
    demo : int
        Which demonstration's movement (cLSDP primitives have one per demonstration).
    time_of_worst : float or None
        When ``value`` is reached, seconds.
    """

    joint: str
    quantity: str
    value: float
    limit: float
    time: float
    demo: int = 0
    time_of_worst: float | None = None

    def describe(self) -> str:
        """One plain-text line: ``joint5 velocity 4.2 rad/s exceeds 3.1 at t = 0.42 s``."""
        unit = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s²"}.get(
            self.quantity, ""
        )
        demo = f" (demonstration {self.demo + 1})" if self.demo else ""
        rel = "below" if self.quantity == "position" and self.value < self.limit else "above"
        mag = "" if self.quantity == "position" else "|"
        sym = {"position": "q", "velocity": "q̇", "acceleration": "q̈"}.get(self.quantity, "")
        return (
            f"{self.joint}: {self.quantity} {mag}{sym}{mag} = {self.value:.3g} {unit} {rel} the limit "
            f"{self.limit:.3g} {unit}, first at t = {self.time:.3f} s{demo}"
        )


@dataclass
class SafetyReport:
    """Result of checking a primitive against a robot's limits.

    Attributes
    ----------
    ok : bool
        True when no limit is exceeded anywhere.
    violations : list of LimitViolation
        Worst exceedance per (joint, quantity, demonstration).
    t_start, t_end : float
        The checked time span, seconds.
    n_samples : int
        Samples per movement evaluated.
    n_movements : int
        Movements checked (number of demonstrations for cLSDP, else 1).
    """

    ok: bool
    violations: list[LimitViolation] = field(default_factory=list)
    t_start: float = 0.0
    t_end: float = 0.0
    n_samples: int = 0
    n_movements: int = 1

    def summary(self) -> str:
        """One plain-text line for notifications."""
        if self.ok:
            return (
                f"within position, velocity and acceleration limits over "
                f"t = {self.t_start:.2f}–{self.t_end:.2f} s"
            )
        first = self.violations[0].describe()
        more = len(self.violations) - 1
        return first + (f" (and {more} more)" if more > 0 else "")


class ExportNeedsConfirmation(Exception):
    """Raised by :func:`export_model` for a primitive failing the limit check.

    Attributes
    ----------
    report : SafetyReport
    """

    def __init__(self, report: SafetyReport) -> None:
        super().__init__("primitive exceeds the robot's limits: " + report.summary())
        self.report = report


def _grid(primitive: Primitive) -> np.ndarray:
    t0, t1 = float(primitive.t_start), float(primitive.t_end)
    n = int(max(2, min(20000, math.ceil((t1 - t0) * CHECK_RATE_HZ) + 1)))
    return np.linspace(t0, t1, n)


def check_primitive(primitive: Primitive, robot: Any) -> SafetyReport:
    """Check a primitive against a robot's joint limits over its whole duration.

    Parameters
    ----------
    primitive : Primitive
        Evaluated analytically on a uniform grid over ``[t_start, t_end]`` at
        :data:`CHECK_RATE_HZ` (position, velocity and acceleration), for every
        demonstration of a cLSDP primitive.
    robot : Robot
        Supplies ``lower``/``upper`` (rad), ``velocity_limits`` (rad/s) and
        ``acceleration_limits`` (rad/s²), each of shape (n,).

    Returns
    -------
    SafetyReport
        One violation per (joint, quantity, side, demonstration), with the
        worst value and the first time the limit is exceeded.

    Notes
    -----
    The check itself is :func:`app.core.metrics.check_limits` (shared with
    ``lsdp export``); this only runs it per demonstration with the robot's limits.
    """
    from app.core.metrics import check_limits

    t = _grid(primitive)
    # the robot's limits in the primitive's column order (by joint name; the
    # robot's order when the primitive carries generic names such as q1 …)
    names, lim, _ = robot.limits_for(primitive.joint_names, "primitive")
    n_demos = int(primitive.n_demos) if primitive.coupling == "demo" else 1
    out: list[LimitViolation] = []
    for demo in range(n_demos):
        rep = check_limits(primitive, t, **lim, joint_names=names, demo=demo)
        for v in rep.violations:
            out.append(LimitViolation(
                joint=str(v.joint), quantity=str(v.quantity), value=float(v.value),
                limit=float(v.limit), time=float(v.time), demo=demo,
                time_of_worst=float(v.time_of_worst),
            ))
    return SafetyReport(
        ok=not out, violations=out, t_start=float(t[0]), t_end=float(t[-1]),
        n_samples=int(t.size), n_movements=n_demos,
    )


def _fingerprint(primitive: Primitive) -> str:
    """A cheap identity of a primitive's numbers (cache key)."""
    import hashlib

    h = hashlib.sha1(str(primitive.method).encode())
    for a in (primitive.centers, primitive.widths, primitive.theta, primitive.intercepts):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    h.update(repr((primitive.t_start, primitive.t_end)).encode())
    if primitive.dmp is not None:
        h.update(primitive.to_json().encode())
    return h.hexdigest()


def model_filename(primitive: Primitive, run_id: int | None) -> str:
    """File name for a downloaded model: ``lsdp-run12.json`` (safe characters only)."""
    method = re.sub(r"[^a-z0-9]+", "", str(primitive.method).lower()) or "model"
    return f"{method}-run{run_id}.json" if run_id is not None else f"{method}-model.json"


def export_model(
    primitive: Primitive, robot: Any, *, run_id: int | None = None, confirmed: bool = False
) -> tuple[str, bytes, SafetyReport]:
    """Return ``(filename, JSON bytes, report)`` for a download.

    Raises
    ------
    ExportNeedsConfirmation
        When the primitive exceeds a limit and ``confirmed`` is False.
    """
    report = check_primitive(primitive, robot)
    if not report.ok and not confirmed:
        raise ExportNeedsConfirmation(report)
    return model_filename(primitive, run_id), primitive.to_json().encode("utf-8"), report


def load_model(name: str, content: bytes, robot: Any | None = None, *, max_bytes: int = MAX_MODEL_BYTES) -> Primitive:
    """Validate an uploaded model file and return its primitive.

    Parameters
    ----------
    name : str
        File name (for messages).
    content : bytes
        The file, whole.
    robot : Robot, optional
        When given, the primitive's joint count must match it.
    max_bytes : int
        Size limit.

    Raises
    ------
    ValueError
        Naming the file and what is wrong (size, encoding, the JSON field that
        :meth:`Primitive.from_json` rejects, the joint count).
    """
    from app.core import Primitive

    if len(content) == 0:
        raise ValueError(f"{name}: the file is empty; expected a model JSON")
    if len(content) > max_bytes:
        raise ValueError(
            f"{name}: {len(content) / 1e6:.1f} MB is larger than the {max_bytes / 1e6:.1f} MB limit for a model file"
        )
    try:
        text = content.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{name}: not UTF-8 text (byte {exc.start}); expected a model JSON") from exc
    try:
        primitive = Primitive.from_json(text)
    except ValueError as exc:  # PrimitiveError is a ValueError; json errors too
        raise ValueError(f"{name}: {exc}") from exc
    _check_evaluates(name, primitive)  # harden (issue 12): stored only after it evaluates
    if robot is not None:
        n_robot = len(robot.joint_names)
        if primitive.n_joints != n_robot:
            raise ValueError(
                f"{name}: field 'joint_names' has {primitive.n_joints} joints, "
                f"robot {getattr(robot, 'name', '')} has {n_robot}"
            )
    return primitive


def _check_evaluates(name: str, primitive: Primitive) -> None:
    """Evaluate q of every movement over the domain (bounded by the model's cost budget);
    a model that raises or yields non-finite joint positions is refused (it could not be played)."""
    t = np.linspace(primitive.t_start, primitive.t_end, primitive.reference_samples)
    n_movements = primitive.n_demos if primitive.coupling == "demo" else 1
    for demo in range(n_movements):
        try:
            with np.errstate(all="ignore"):
                q = primitive.evaluate(t, 0, demo=demo)
        except (ValueError, ArithmeticError, MemoryError) as exc:
            raise ValueError(f"{name}: the primitive does not evaluate ({exc})") from exc
        if not np.all(np.isfinite(q)):
            row, col = np.argwhere(~np.isfinite(q))[0]
            raise ValueError(f"{name}: the primitive evaluates to {q[row, col]} for joint "
                             f"{primitive.joint_names[col]!r} at t = {t[row]:.3f} s; not stored")


def store_uploaded(store: Any, primitive: Primitive, name: str) -> int:
    """Store an uploaded primitive as a finished run; return the run id.

    The run has method ``primitive.method``, its λ's, no demonstrations and
    ``options = {"source": "upload", "filename": name}``; status "done".
    """
    with store.transaction():  # the run, its primitive and "done" appear together
        run_id = int(
            store.create_run(
                primitive.method,
                float(primitive.lambda1),
                float(primitive.lambda2),
                [],
                {"source": "upload", "filename": str(name)[:200]},
            )
        )
        store.save_primitive(run_id, primitive)
        store.update_run(run_id, status="done", progress=100.0)
    return run_id


# ---------------------------------------------------------------------------
# rendering (all user-provided text escaped)
# ---------------------------------------------------------------------------


def report_html(report: SafetyReport | None, *, what: str = "") -> str:
    """HTML for the check result; every text escaped."""
    esc = html.escape
    if report is None:
        return "<p style='font-size:0.85em;opacity:0.7'>No primitive shown: train a run or select one.</p>"
    span = (
        f"t = {report.t_start:.2f}–{report.t_end:.2f} s, {report.n_samples} samples"
        + (f", {report.n_movements} movements" if report.n_movements > 1 else "")
    )
    head = f"<b>{esc(what)}</b><br>" if what else ""
    if report.ok:
        return (
            f"<div style='font-size:0.85em'>{head}<span style='color:#2b8a3e;font-weight:600'>"
            f"&#10004; PASS</span>: within position, velocity and acceleration limits "
            f"({esc(span)}).</div>"
        )
    rows = "".join(
        "<tr>"
        f"<td>{esc(v.joint)}</td><td>{esc(v.quantity)}</td>"
        f"<td style='text-align:right'>{v.value:.3g}</td>"
        f"<td style='text-align:right'>{v.limit:.3g}</td>"
        f"<td style='text-align:right'>{v.time:.3f}</td>"
        + (f"<td style='text-align:right'>{v.demo + 1}</td>" if report.n_movements > 1 else "")
        + "</tr>"
        for v in report.violations[:40]
    )
    demo_head = "<th>demo</th>" if report.n_movements > 1 else ""
    more = len(report.violations) - 40
    tail = f"<br>… and {more} more" if more > 0 else ""
    return (
        f"<div style='font-size:0.85em'>{head}<span style='color:#c92a2a;font-weight:600'>"
        f"&#10008; FAIL</span>: {len(report.violations)} limit(s) exceeded ({esc(span)})."
        "<table style='width:100%;border-collapse:collapse;margin-top:4px'>"
        "<tr><th style='text-align:left'>joint</th><th style='text-align:left'>limit</th>"
        f"<th>worst</th><th>bound</th><th>t (s)</th>{demo_head}</tr>"
        f"{rows}</table>{tail}</div>"
    )


# ---------------------------------------------------------------------------
# the panel
# ---------------------------------------------------------------------------


class SafetyPanel:
    """Limit check, **Download model** and **Upload model** (tab "Export").

    Parameters
    ----------
    dashboard : Dashboard
        The browser tab's view (``gui``, ``store``, ``robot``, ``notify``, ``show_primitive``).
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
        self.dashboard = dashboard
        self.max_bytes = int(max_bytes)
        self._on_uploaded = on_uploaded
        self._lock = threading.RLock()
        self.primitive: Primitive | None = None
        self.run_id: int | None = None
        self.report: SafetyReport | None = None
        self._modals: dict[int, Any] = {}
        self._cache: dict[tuple[int, str], SafetyReport] = {}  # (run id, fingerprint) -> report
        #: (filename, bytes) of the last file sent (for tests and the log).
        self.last_download: tuple[str, bytes] | None = None
        #: report of the last export that needed a confirmation.
        self.pending_confirmation: SafetyReport | None = None

        gui = dashboard.gui
        gui.add_markdown(
            "**Safety check** — the primitive over its whole duration against the "
            "robot's joint position, velocity and acceleration limits."
        )
        self.result_html = gui.add_html(report_html(None))
        self.download_button = gui.add_button("Download model", icon=None, disabled=True)
        self.download_button.on_click(dashboard.guard(self._on_download_click, title="Not exported"))
        gui.add_divider()
        gui.add_markdown(
            f"Load a model JSON back (at most {self.max_bytes / 1e6:.0f} MB); it is stored as a run and played."
        )
        self.upload_button = gui.add_upload_button("Upload model", mime_type="application/json")
        self.upload_button.on_upload(dashboard.guard(self._on_upload, title="Model not loaded"))
        from app.ui.recordings import install_upload_guard

        # an over-large model is refused when its upload starts, before viser buffers it
        self.early_guard = install_upload_guard(dashboard.target, self.upload_button, self._refuse_early)

    # -- state -------------------------------------------------------------
    def show(self, run_id: int | None, primitive: Primitive | None) -> SafetyReport | None:
        """Check and display ``primitive`` (None clears). Returns the report."""
        report: SafetyReport | None = None
        what = ""
        if primitive is not None:
            try:
                # a run's primitive never changes once stored: check it once
                key = (int(run_id), _fingerprint(primitive)) if run_id is not None else None
                report = self._cache.get(key) if key is not None else None
                if report is None:
                    report = check_primitive(primitive, self.dashboard.robot)
                    if key is not None:
                        self._cache[key] = report
                        while len(self._cache) > 32:
                            self._cache.pop(next(iter(self._cache)))
            except ValueError as exc:
                report = None
                what = f"check impossible: {exc}"
            else:
                what = f"run #{run_id} ({primitive.method})" if run_id is not None else str(primitive.method)
        with self._lock:
            self.primitive, self.run_id, self.report = primitive, run_id, report
        self.result_html.content = report_html(report, what=what) if report or not what else (
            f"<p style='font-size:0.85em;color:#c92a2a'>{html.escape(what)}</p>"
        )
        self.download_button.disabled = primitive is None
        return report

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
        try:
            name, data, _ = export_model(primitive, self.dashboard.robot, run_id=run_id)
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
        name, data, report = export_model(primitive, self.dashboard.robot, run_id=run_id, confirmed=True)
        self._send(client, name, data)
        if not report.ok:
            self.dashboard.notify(
                "Exported a primitive that exceeds limits",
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
        modal = client.gui.add_modal("Primitive exceeds the robot's limits")
        with modal:
            client.gui.add_html(report_html(report))
            client.gui.add_markdown(
                "The robot's controllers may refuse this movement or it may be unsafe. Download anyway?"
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
