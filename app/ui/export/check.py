"""The Export tab's checks as plain data: limits and collisions of a primitive, model files in and out.

:func:`check_primitive` (limits, at :data:`CHECK_RATE_HZ`), :func:`add_collisions`
(:mod:`app.export.collision` per movement), :class:`SafetyReport` and its HTML
(:func:`report_html`), and the model file's download / upload helpers
(:func:`export_model`, :func:`load_model`, :func:`store_uploaded`). The panel
that shows them is :mod:`app.ui.export.panel`.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from app.core.evaluate.joint_limits import CHECK_RATE_HZ as _CHECK_RATE_HZ

if TYPE_CHECKING:  # pragma: no cover
    from app.core import Primitive

__all__ = [
    "CHECK_RATE_HZ",
    "MAX_MODEL_BYTES",
    "ExportNeedsConfirmation",
    "LimitViolation",
    "SafetyReport",
    "add_collisions",
    "check_primitive",
    "collision_html",
    "export_model",
    "fingerprint",
    "load_model",
    "model_filename",
    "report_html",
    "store_uploaded",
]

#: Largest model file accepted from the browser (bytes). A primitive with
#: 500 features × 7 joints is well under 1 MB of JSON.
MAX_MODEL_BYTES = 5 * 1024 * 1024

#: Samples per second of primitive time used by the limit check (core's, shared with ``lsdp export``).
CHECK_RATE_HZ = _CHECK_RATE_HZ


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
    """Result of checking a primitive against a robot's limits and for collisions.

    Attributes
    ----------
    violations : list of LimitViolation
        Worst exceedance per (joint, quantity, demonstration).
    t_start, t_end : float
        The checked time span, seconds.
    n_samples : int
        Samples per movement evaluated.
    n_movements : int
        Movements checked (number of demonstrations for cLSDP, else 1).
    spans : list of (float, float)
        Time stretches [s] where a limit is exceeded (first movement).
    collisions : list of CollisionReport
        One per movement once the collision check ran (empty before, or when
        it cannot run: see ``collision_note``).
    collision_note : str
        ``"pending"`` while the check runs, why it was not made, or "".
    collision_error : str
        Why the collision check cannot run for this robot (no ``<collision>``
        geometry, an unreadable mesh), or "": a check that cannot run is not
        a pass (:attr:`ok` is False, an export asks for confirmation).
    missing_limits : tuple of str
        Limits the robot does not have (``"acceleration"``), not checked.
    """

    violations: list[LimitViolation] = field(default_factory=list)
    t_start: float = 0.0
    t_end: float = 0.0
    n_samples: int = 0
    n_movements: int = 1
    spans: list[tuple[float, float]] = field(default_factory=list)
    collisions: list[Any] = field(default_factory=list)
    collision_note: str = ""
    collision_error: str = ""
    missing_limits: tuple[str, ...] = ()

    @property
    def limits_ok(self) -> bool:
        return not self.violations

    @property
    def collisions_ok(self) -> bool:
        return all(c.ok for c in self.collisions)

    @property
    def ok(self) -> bool:
        """True when no limit is exceeded and no body touches another; False when the collision check cannot run."""
        return self.limits_ok and self.collisions_ok and not self.collision_error

    def first_contact(self) -> tuple[int, Any] | None:
        """``(movement, Contact)`` of the earliest contact, or None."""
        found = [(c.first_contact.time, j, c.first_contact) for j, c in enumerate(self.collisions)
                 if c.first_contact is not None]
        return (min(found)[1], min(found)[2]) if found else None

    def summary(self) -> str:
        """One plain-text line for notifications."""
        if self.violations:
            first = self.violations[0].describe()
            more = len(self.violations) - 1
            text = first + (f" (and {more} more)" if more > 0 else "")
            hit = self.first_contact()
            return text + (f"; collision: {hit[1]}" if hit is not None else "")
        hit = self.first_contact()
        if hit is not None:
            return f"collision: {hit[1]}"
        if self.collision_error:
            return f"the collision check cannot run: {self.collision_error}"
        missing = {m.split(" (")[0] for m in self.missing_limits if " (" not in m}
        kinds = [k for k in ("position", "velocity", "acceleration") if k not in missing]
        text = (f"within {', '.join(kinds[:-1]) + ' and ' + kinds[-1] if len(kinds) > 1 else kinds[0]} limits over "
                f"t = {self.t_start:.2f}–{self.t_end:.2f} s")
        if self.missing_limits:
            text += f" ({', '.join(self.missing_limits)}: no limit, not checked)"
        if self.collisions:
            text += f"; collision-free, {min(self.collisions, key=lambda c: c.min_clearance).clearance_text()}"
        return text


class ExportNeedsConfirmation(Exception):
    """Raised by :func:`export_model` for a primitive failing the limit check.

    Attributes
    ----------
    report : SafetyReport
    """

    def __init__(self, report: SafetyReport) -> None:
        super().__init__("primitive fails the safety check: " + report.summary())
        self.report = report


def _grid(primitive: Primitive) -> np.ndarray:
    from app.core.evaluate.joint_limits import check_times  # (the grid lsdp export checks on too)

    return check_times(primitive.t_start, primitive.t_end)


def check_primitive(primitive: Primitive, robot: Any, scene: Any = None, *, collisions: bool = True) -> SafetyReport:
    """Check a primitive against a robot's joint limits and for collisions over its whole duration.

    Parameters
    ----------
    primitive : Primitive
        Evaluated analytically on a uniform grid over ``[t_start, t_end]`` at
        :data:`CHECK_RATE_HZ` (position, velocity and acceleration), for every
        demonstration of a cLSDP primitive.
    robot : Robot
        Supplies ``lower``/``upper`` (rad), ``velocity_limits`` (rad/s) and
        ``acceleration_limits`` (rad/s²), each of shape (n,), and the URDF's
        collision geometry.
    scene : CollisionScene, optional
        Obstacles (default: the robot's).
    collisions : bool
        Also run the collision check (False: limits only, ``collision_note``
        "pending" -- :meth:`SafetyPanel` runs it in the background).

    Returns
    -------
    SafetyReport
        One violation per (joint, quantity, side, demonstration), with the
        worst value and the first time the limit is exceeded; the collision
        reports per demonstration.

    Notes
    -----
    The checks themselves are :func:`app.core.evaluate.joint_limits.check_limits` and
    :func:`app.export.collision.check_collisions` (shared with ``lsdp export``).
    """
    from app.core.evaluate.joint_limits import check_limits
    from app.ui.export.view import violation_spans

    t = _grid(primitive)
    # the robot's limits in the primitive's column order (by joint name; the
    # robot's order when the primitive carries generic names such as q1 …)
    from app.export.check import limit_keywords

    names, lim, _ = robot.limits_for(primitive.joint_names, "primitive")
    kwargs, missing = limit_keywords(lim, names)  # a limit the robot lacks is named, not "passed"
    n_demos = int(primitive.n_demos) if primitive.coupling == "demo" else 1
    out: list[LimitViolation] = []
    for demo in range(n_demos):
        rep = check_limits(primitive, t, **kwargs, joint_names=names, demo=demo)
        for v in rep.violations:
            out.append(LimitViolation(
                joint=str(v.joint), quantity=str(v.quantity), value=float(v.value),
                limit=float(v.limit), time=float(v.time), demo=demo,
                time_of_worst=float(v.time_of_worst),
            ))
    report = SafetyReport(
        violations=out, t_start=float(t[0]), t_end=float(t[-1]),
        n_samples=int(t.size), n_movements=n_demos,
        spans=violation_spans(primitive, t, lim) if out else [],
        collision_note="pending", missing_limits=tuple(missing),
    )
    if collisions:
        add_collisions(report, primitive, robot, scene)
    return report


def add_collisions(report: SafetyReport, primitive: Primitive, robot: Any, scene: Any = None) -> SafetyReport:
    """Run the collision check for every movement and put it into ``report`` (returned)."""
    from app.export.collision import check_collisions

    try:
        order = robot.column_order(robot.limits_for(primitive.joint_names, "primitive")[0], "primitive")
        report.collisions = [check_collisions(primitive, robot, scene, demo=j, joint_order=order)
                             for j in range(report.n_movements)]
        report.collision_note = ""
    except ValueError as exc:  # no collision geometry in the URDF, an unreadable mesh
        report.collisions = []
        report.collision_note = f"CANNOT BE CHECKED: {exc}"
        report.collision_error = str(exc)
    return report


def fingerprint(primitive: Primitive) -> str:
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
    primitive: Primitive, robot: Any, *, run_id: int | None = None, confirmed: bool = False,
    report: SafetyReport | None = None, scene: Any = None,
) -> tuple[str, bytes, SafetyReport]:
    """Return ``(filename, JSON bytes, report)`` for a download.

    ``report`` is a finished check of this primitive (else it is checked here,
    against ``scene``).

    Raises
    ------
    ExportNeedsConfirmation
        When the primitive exceeds a limit or collides and ``confirmed`` is False.
    """
    if report is None or report.collision_note == "pending":
        report = check_primitive(primitive, robot, scene)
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
    """HTML for the check result (limits, then collisions); every text escaped."""
    esc = html.escape
    if report is None:
        return "<p style='font-size:0.85em;opacity:0.7'>No primitive shown: train a run or select one.</p>"
    span = (
        f"t = {report.t_start:.2f}–{report.t_end:.2f} s, {report.n_samples} samples"
        + (f", {report.n_movements} movements" if report.n_movements > 1 else "")
    )
    head = f"<b>{esc(what)}</b><br>" if what else ""
    if report.limits_ok:
        limits = (
            "<span style='color:#2b8a3e;font-weight:600'>&#10004; PASS</span>: within position, velocity "
            f"and acceleration limits ({esc(span)})."
        )
    else:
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
        limits = (
            f"<span style='color:#c92a2a;font-weight:600'>&#10008; FAIL</span>: "
            f"{len(report.violations)} limit(s) exceeded ({esc(span)}); shaded on the joint plots."
            "<table style='width:100%;border-collapse:collapse;margin-top:4px'>"
            "<tr><th style='text-align:left'>joint</th><th style='text-align:left'>limit</th>"
            f"<th>worst</th><th>bound</th><th>t (s)</th>{demo_head}</tr>"
            f"{rows}</table>{tail}"
        )
    return f"<div style='font-size:0.85em'>{head}{limits}<br>{collision_html(report)}</div>"


def collision_html(report: SafetyReport) -> str:
    """The collision part of the result (escaped)."""
    esc = html.escape
    if report.collision_note == "pending":
        return "<span style='opacity:0.7'>Collisions: checking…</span>"
    if report.collision_note:
        return f"<span style='color:#e67700'>Collisions {esc(report.collision_note)}</span>"
    if not report.collisions:
        return ""
    skipped = skipped_pairs_html(report.collisions[0])
    if report.collisions_ok:
        best = min(report.collisions, key=lambda c: c.min_clearance)
        return ("<span style='color:#2b8a3e;font-weight:600'>&#10004; collision-free</span>: "
                f"{esc(best.clearance_text())}, {best.n_samples} samples "
                f"({best.step * 1e3:.2f} ms apart), {best.pairs_checked} body pairs.{skipped}")
    rows = []
    for j, col in enumerate(report.collisions):
        for c in col.contacts[:20]:
            rows.append(
                f"<tr><td>{esc(c.bodies[0])}</td><td>{esc(c.bodies[1])}</td>"
                f"<td style='text-align:right'>{c.time:.3f}</td><td style='text-align:right'>{c.end:.3f}</td>"
                f"<td style='text-align:right'>{c.depth * 1000:.1f}</td>"
                + (f"<td style='text-align:right'>{j + 1}</td>" if report.n_movements > 1 else "") + "</tr>")
    demo_head = "<th>demo</th>" if report.n_movements > 1 else ""
    first = report.first_contact()
    lead = (f"first at t = {first[1].time:.3f} s: {esc(first[1].bodies[0])} hits {esc(first[1].bodies[1])} "
            "(red in the 3D view; the playback is there)") if first is not None else ""
    n = sum(len(c.contacts) for c in report.collisions)
    return (f"<span style='color:#c92a2a;font-weight:600'>&#10008; COLLISION</span>: {n} contact(s), {lead}."
            "<table style='width:100%;border-collapse:collapse;margin-top:4px'>"
            "<tr><th style='text-align:left'>body</th><th style='text-align:left'>hits</th><th>from (s)</th>"
            f"<th>to (s)</th><th>depth (mm)</th>{demo_head}</tr>{''.join(rows)}</table>{skipped}")


def skipped_pairs_html(col: Any) -> str:
    """The body pairs the self-collision check left out, each with its reason (a folded table)."""
    esc = html.escape
    pairs = list(getattr(col, "skipped_pairs", ()))
    if not pairs:
        return ""
    rows = "".join(f"<tr><td>{esc(p.bodies[0])}</td><td>{esc(p.bodies[1])}</td><td>{esc(p.reason)}"
                   + (f" ({esc(p.detail)})" if p.detail else "") + "</td></tr>" for p in pairs)
    counts = ", ".join(f"{sum(p.reason == r for p in pairs)} {esc(r)}" for r in dict.fromkeys(p.reason for p in pairs))
    return (f"<details style='margin-top:4px'><summary>{len(pairs)} body pair(s) not checked ({counts}); "
            "every other pair is</summary><table style='width:100%;border-collapse:collapse'>"
            "<tr><th style='text-align:left'>body</th><th style='text-align:left'>and</th>"
            f"<th style='text-align:left'>reason</th></tr>{rows}</table></details>")


def _check_evaluates(name: str, primitive: Primitive) -> None:
    """Evaluate q of every movement over the domain (bounded by the model's cost budget);
    a model that raises or yields non-finite joint positions is refused (it could not be played)."""
    import numpy as np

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

