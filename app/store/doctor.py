"""``lsdp doctor``: check a store file's health and repair what can be repaired without losing data.

Checks (on the raw SQLite file, so they also run where :class:`app.store.Store`
would refuse to open it):

* the file: present, a regular file, not empty, an SQLite database, an
  lsdp-studio store of a schema version this build reads;
* ``PRAGMA integrity_check`` (pages, b-trees, indexes);
* orphaned rows (``PRAGMA foreign_key_check``): demonstrations of a deleted
  recording, primitives of a deleted run; runs naming demonstrations that no
  longer exist;
* runs left ``running`` / ``queued`` by a server that is gone (only when no
  server holds the store's lock: :mod:`app.store.lock`);
* runs ``done`` without a primitive, and stored primitives that no longer load
  (:meth:`app.core.model.primitive.Primitive.from_json`, e.g. over the cost budget);
* every row of every table, read one by one and checked with the parsers the
  store reads it with (:mod:`app.store.parse`): each damaged row is named
  (table, id, column, what it holds) — the rows the store leaves out of its
  listings and refuses to read by id.

Repairs (never while a server holds the store, and only after a byte copy of
the file and its ``-wal`` journal to ``<store>.backup-YYYYmmdd-HHMMSS``):

* runs left running / queued → ``failed`` ("server stopped while running"),
  as a restarted server would do;
* primitives of a deleted run → kept, detached from the run (``run_id`` NULL);
* demonstrations of a deleted recording → deleted (a window into samples that
  are gone holds no data of its own);
* damaged indexes → ``REINDEX``.

Damage to tables themselves is not repaired in place: the rows that can still
be read are copied into a new store ``<store>.salvaged-YYYYmmdd-HHMMSS.sqlite``
and the original is left as it was. Whatever is reported but cannot be
repaired without losing data (a done run without its primitive, a primitive
that no longer loads) stays as it is.
"""

from __future__ import annotations

import shutil
import sqlite3
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.store import parse
from app.store.lock import StoreLock, StoreLockedError
from app.store.rows import INTERRUPTED_QUEUED, INTERRUPTED_RUNNING
from app.store.schema import SCHEMA_VERSION, TABLES

__all__ = ["Finding", "DoctorReport", "examine"]

_DOCTOR_NOTE = " (found by lsdp doctor)"


@dataclass
class Finding:
    """One thing the doctor found.

    Attributes
    ----------
    kind : str
        ``"file"``, ``"integrity"``, ``"orphan"``, ``"interrupted"``, ``"missing-primitive"``,
        ``"bad-primitive"``, ``"bad-row"`` (a damaged row: see :mod:`app.store.parse`), ``"lock"``.
    message : str
        What, in words (naming rows by id).
    severity : {"info", "warning", "error"}
    repaired : bool
        True once a repair fixed it.
    """

    kind: str
    message: str
    severity: str = "warning"
    repaired: bool = False

    def line(self) -> str:
        tag = "repaired" if self.repaired else self.severity
        return f"[{tag}] {self.message}"


@dataclass
class DoctorReport:
    """What :func:`examine` found and did."""

    path: Path
    findings: list[Finding] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)
    backup: Path | None = None
    salvaged: Path | None = None
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def healthy(self) -> bool:
        """True when nothing of severity warning / error is left unrepaired."""
        return all(f.repaired or f.severity == "info" for f in self.findings)

    def add(self, kind: str, message: str, severity: str = "warning") -> Finding:
        f = Finding(kind, message, severity)
        self.findings.append(f)
        return f

    def lines(self) -> list[str]:
        out = [f"{self.path}: " + ", ".join(f"{v} {k}" for k, v in self.counts.items()) if self.counts
               else f"{self.path}:"]
        out += [f"  checked: {c}" for c in self.checked]
        out += [f"  {f.line()}" for f in self.findings]
        if self.backup is not None:
            out.append(f"  backup copy before repairs: {self.backup}")
        if self.salvaged is not None:
            out.append(f"  readable rows copied to: {self.salvaged} (the original is unchanged)")
        out.append("  healthy" if self.healthy else "  problems remain (see above)")
        return out


def _stamp() -> str:
    return time.strftime("%Y%m%d-%H%M%S")


def _backup(path: Path) -> Path:
    """Byte copies of the store and its journal files (``-wal``, ``-shm``) beside it."""
    stamp = _stamp()
    target = path.with_name(f"{path.name}.backup-{stamp}")
    n = 1
    while target.exists():
        n += 1
        target = path.with_name(f"{path.name}.backup-{stamp}-{n}")
    shutil.copy2(path, target)
    for extra in ("-wal", "-shm"):
        src = Path(str(path) + extra)
        if src.exists():
            shutil.copy2(src, Path(str(target) + extra))
    return target


def examine(path: str | Path, *, repair: bool = True) -> DoctorReport:
    """Check the store at ``path``; with ``repair``, fix what can be fixed without losing data.

    Returns
    -------
    DoctorReport
        ``healthy`` is False when problems remain; ``lines()`` is the report.
    """
    p = Path(path).expanduser()
    report = DoctorReport(path=p)
    if not p.exists():
        report.add("file", f"no such store file: {p}", "error")
        return report
    if not p.is_file():
        report.add("file", f"{p} is not a regular file", "error")
        return report
    if p.stat().st_size == 0:
        report.add("file", "the file is empty (0 bytes): it holds no data; a server would initialise a new "
                           "store in it (and say so)", "warning")
        return report

    lock: StoreLock | None = StoreLock(p, role="lsdp doctor")
    try:
        lock.acquire()  # type: ignore[union-attr]
    except StoreLockedError as exc:
        lock = None
        report.add("lock", f"{exc}; checked read-only, nothing repaired (runs marked running may be live)",
                   "info")
        repair = False
    try:
        _examine(p, report, repair=repair, server_gone=lock is not None)
    finally:
        if lock is not None:
            lock.release()
    return report


def _examine(p: Path, report: DoctorReport, *, repair: bool, server_gone: bool) -> None:
    uri = p.resolve().as_uri() + ("" if repair else "?mode=ro")
    try:
        conn = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=10.0)
        conn.execute("PRAGMA busy_timeout = 10000")
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except (sqlite3.Error, UnicodeDecodeError) as exc:
        report.add("file", f"not an SQLite database ({exc}); nothing can be checked", "error")
        return
    try:
        missing = [t for t in TABLES if t not in tables]
        if missing:
            report.add("file", f"not an lsdp-studio store (no tables {missing})", "error")
            return
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        if version > SCHEMA_VERSION:
            report.add("file", f"written by a newer lsdp-studio (schema {version}, this one reads "
                               f"{SCHEMA_VERSION}); not checked", "error")
            return
        _check_integrity(conn, p, report, repair=repair)
        if any(f.kind == "integrity" and not f.repaired for f in report.findings):
            return  # the table checks below would read damaged pages
        for table in ("recordings", "demonstrations", "runs", "primitives"):
            report.counts[table] = int(conn.execute(f"SELECT count(*) FROM {table}").fetchone()[0])
        problems = _check_rows(conn, report, server_gone=server_gone)
        if repair and problems:
            report.backup = _backup(p)
            _repair_rows(conn, problems)
            for f in problems["findings"]:
                f.repaired = True
    except (sqlite3.Error, UnicodeDecodeError) as exc:
        report.add("integrity", f"reading the store failed ({exc})", "error")
    finally:
        conn.close()


def _check_integrity(conn: sqlite3.Connection, p: Path, report: DoctorReport, *, repair: bool) -> None:
    report.checked.append("PRAGMA integrity_check")
    try:
        rows = [r[0] for r in conn.execute("PRAGMA integrity_check(50)")]
    except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
        rows = [str(exc)]
    if rows == ["ok"]:
        return
    flat = [line.strip() for r in rows for line in str(r).splitlines() if line.strip() and "***" not in line]
    shown = "; ".join(x[:100] for x in flat[:3]) + (f" (and {len(flat) - 3} more)" if len(flat) > 3 else "")
    finding = report.add("integrity", f"integrity_check: {shown}", "error")
    if not repair:
        return
    # REINDEX rebuilds every index from its table (it reads tables, never loses rows): it cures
    # damaged indexes; when the tables themselves are damaged, the readable rows are salvaged.
    report.backup = report.backup or _backup(p)
    try:
        conn.execute("REINDEX")
        again = [r[0] for r in conn.execute("PRAGMA integrity_check(50)")]
    except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
        again = [str(exc)]
    if again == ["ok"]:
        finding.repaired = True
        finding.message += " → REINDEX rebuilt the indexes; the store is whole again"
        return
    report.salvaged, copied = _salvage(conn, p)
    finding.message += "; " + ", ".join(f"{n} {t}" for t, n in copied.items()) + " readable rows salvaged"


def _salvage(conn: sqlite3.Connection, p: Path) -> tuple[Path, dict[str, int]]:
    """Copy every row that can still be read into a new store file beside ``p``."""
    from app.store.schema import migrate

    target = p.with_name(f"{p.stem}.salvaged-{_stamp()}{p.suffix or '.sqlite'}")
    out = sqlite3.connect(target, isolation_level=None)
    copied: dict[str, int] = {}
    try:
        migrate(out, where=str(target))
        out.execute("BEGIN")
        for table in ("recordings", "demonstrations", "runs", "primitives"):
            cols = [r[1] for r in out.execute(f"PRAGMA table_info({table})")]
            col_sql = ", ".join(cols)
            marks = ", ".join("?" * len(cols))
            rows: list[tuple[Any, ...]] = []
            try:
                rows = conn.execute(f"SELECT {col_sql} FROM {table}").fetchall()
            except (sqlite3.DatabaseError, UnicodeDecodeError):
                try:
                    top = int(conn.execute(f"SELECT max(rowid) FROM {table}").fetchone()[0] or 0)
                except (sqlite3.DatabaseError, UnicodeDecodeError):
                    top = 100_000
                for rowid in range(1, min(top, 1_000_000) + 1):  # one b-tree lookup each
                    try:
                        row = conn.execute(f"SELECT {col_sql} FROM {table} WHERE rowid = ?", (rowid,)).fetchone()
                    except (sqlite3.DatabaseError, UnicodeDecodeError):
                        continue
                    if row is not None:
                        rows.append(row)
            out.execute("PRAGMA foreign_keys = OFF")
            out.executemany(f"INSERT OR IGNORE INTO {table} ({col_sql}) VALUES ({marks})", rows)
            copied[table] = len(rows)
        out.execute("COMMIT")
    finally:
        out.close()
    return target, copied


def _check_rows(conn: sqlite3.Connection, report: DoctorReport, *, server_gone: bool) -> dict[str, Any]:
    """Orphans, interrupted runs, done runs without a primitive, primitives that do not load."""
    from app.core.model.primitive import Primitive

    problems: dict[str, Any] = {"findings": [], "orphan_demos": [], "orphan_prims": [], "interrupted": []}
    report.checked.append("PRAGMA foreign_key_check (orphaned rows)")
    for table, rowid, parent, _fk in conn.execute("PRAGMA foreign_key_check"):
        if table == "demonstrations":
            problems["orphan_demos"].append(int(rowid))
        elif table == "primitives":
            problems["orphan_prims"].append(int(rowid))
        else:  # pragma: no cover - the schema has no other foreign keys
            report.add("orphan", f"{table} row {rowid} refers to a missing {parent} row", "error")
    if problems["orphan_demos"]:
        ids = problems["orphan_demos"]
        problems["findings"].append(report.add(
            "orphan", f"{len(ids)} demonstration(s) of a deleted recording (ids {_ids(ids)}): deleted on repair"))
    if problems["orphan_prims"]:
        ids = problems["orphan_prims"]
        problems["findings"].append(report.add(
            "orphan", f"{len(ids)} primitive(s) of a deleted run (ids {_ids(ids)}): kept, detached from the run"))

    demo_ids = {int(r[0]) for r in conn.execute("SELECT id FROM demonstrations")}
    with_prim = {int(r[0]) for r in conn.execute("SELECT DISTINCT run_id FROM primitives WHERE run_id IS NOT NULL")}
    report.checked.append("every row's values (the store's own checks, app.store.parse)")
    runs = _check_values(conn, report)
    report.checked.append("runs (status, demonstrations, primitives)")
    for run in runs:
        run_id, status = run.id, run.status
        gone = [d for d in run.demo_ids if d not in demo_ids]
        if gone:
            report.add("orphan", f"run {run_id} names demonstration(s) {_ids(gone)} that no longer exist "
                                 "(kept as history)", "info")
        if status in ("running", "queued"):
            if server_gone:
                problems["interrupted"].append((int(run_id), status))
            else:
                report.add("interrupted", f"run {run_id} is {status} (a server holds the store: may be live)",
                           "info")
        elif status == "done" and run_id not in with_prim:
            report.add("missing-primitive", f"run {run_id} is done but has no primitive (kept as it is)", "error")
    if problems["interrupted"]:
        ids = [r for r, _ in problems["interrupted"]]
        problems["findings"].append(report.add(
            "interrupted", f"{len(ids)} run(s) left running/queued by a server that is gone (ids {_ids(ids)}): "
                           "marked failed on repair"))

    report.checked.append("primitives load (Primitive.from_json: schema, bounds, cost budget)")
    for prim_id, text in _each_row(conn, report, "primitives", "SELECT id, json FROM primitives"):
        try:
            Primitive.from_json(text)
        except (ValueError, TypeError) as exc:
            report.add("bad-primitive", f"primitives row {prim_id} does not load as a primitive: {str(exc)[:200]} "
                                        "(kept as it is)", "error")
    return problems if problems["findings"] else {}


def _each_row(conn: sqlite3.Connection, report: DoctorReport, table: str, select: str,
              alias: str = "") -> list[Any]:
    """Every row of ``table`` (``select ... WHERE id = ?``, one by one); an unreadable row is reported."""
    a = f"{alias}." if alias else ""
    out = []
    for (rid,) in conn.execute(f"SELECT id FROM {table} ORDER BY id").fetchall():
        try:
            row = conn.execute(f"{select} WHERE {a}id = ?", (rid,)).fetchone()
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
            report.add("bad-row", f"{table} row {rid} cannot be read ({exc}) (kept as it is)", "error")
            continue
        if row is not None:
            out.append(row)
    return out


def _check_values(conn: sqlite3.Connection, report: DoctorReport) -> list[Any]:
    """Every row checked as the store reads it; a damaged row is named. Returns the sound runs."""
    from app.store.recordings import RECORDING_INFO_SQL
    from app.store.runs import RunsMixin

    named: set[tuple[str, Any]] = set()

    def check(table: str, select: str, parser: Any, alias: str = "") -> list[Any]:
        sound = []
        for row in _each_row(conn, report, table, select, alias):
            try:
                sound.append(parser(row))
            except parse.BadField as bad:
                if (table, row[0]) in named:
                    continue
                named.add((table, row[0]))
                report.add("bad-row", f"{table} row {row[0]} is damaged: {bad}; the store leaves it out "
                                      "(kept as it is)", "error")
        return sound

    check("recordings", RECORDING_INFO_SQL, parse.recording_info, "r")
    check("recordings", "SELECT id, name, source, sample_rate, joint_names, t, q, balls, notes FROM recordings",
          lambda r: parse.recording_arrays(r[1:]))
    check("demonstrations", "SELECT d.id, d.recording_id, d.start, d.stop, d.name, d.created, r.sample_rate, "
          "d.flag, d.note, r.name, r.n_samples FROM demonstrations d JOIN recordings r ON r.id = d.recording_id",
          parse.demo_info, "d")
    check("primitives", "SELECT id, run_id, method, created, length(json) FROM primitives", parse.primitive_info)
    check("sets", "SELECT id, name, note, created FROM sets", lambda r: parse.set_info(r, ()))
    columns = {t: {c[1] for c in conn.execute(f"PRAGMA table_info({t})")} for t in TABLES}
    check("trash", "SELECT id, kind, label, deleted, payload FROM trash",
          lambda r: (parse.trash_info(r), parse.trash_payload(r[4], columns)))
    return check("runs", RunsMixin._RUN_SQL, parse.run_info, "r")


def _repair_rows(conn: sqlite3.Connection, problems: dict[str, Any]) -> None:
    now = time.time()
    conn.execute("BEGIN IMMEDIATE")
    try:
        if problems["orphan_demos"]:
            conn.executemany("DELETE FROM demonstrations WHERE id = ?", [(i,) for i in problems["orphan_demos"]])
        if problems["orphan_prims"]:
            conn.executemany("UPDATE primitives SET run_id = NULL WHERE id = ?",
                             [(i,) for i in problems["orphan_prims"]])
        for run_id, status in problems["interrupted"]:
            why = (INTERRUPTED_RUNNING if status == "running" else INTERRUPTED_QUEUED) + _DOCTOR_NOTE
            conn.execute("UPDATE runs SET status = 'failed', error = ?, finished = ? "
                         "WHERE id = ? AND status IN ('running', 'queued')", (why, now, run_id))
        conn.execute("UPDATE meta SET value = CAST(value AS INTEGER) + 1 WHERE key = 'data_version'")
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise


def _ids(ids: list[int]) -> str:
    shown = ", ".join(str(i) for i in ids[:10])
    return shown + (f", … ({len(ids)} in all)" if len(ids) > 10 else "")
