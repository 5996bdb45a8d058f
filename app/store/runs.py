"""Store methods for training runs (settings, status, progress, history, timings)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from app.store import parse
from app.store.base import StoreBase
from app.store.blobs import _dumps
from app.store.rows import ANALYSIS_METHODS, INTERRUPTED_QUEUED, INTERRUPTED_RUNNING, TERMINAL_STATUSES, RunInfo
from app.store.schema import STATUSES, StoreError


class RunsMixin(StoreBase):
    """Runs: create, update, get, list, delete, fail the interrupted ones."""


    def create_run(
        self,
        method: str,
        lambda1: float,
        lambda2: float,
        demo_ids: Sequence[int],
        options: dict[str, Any] | None = None,
    ) -> int:
        """Create a run with status ``"queued"`` and return its id.

        Parameters
        ----------
        method : str
            ``"lsdp" | "clsdp" | "dmp" | "ridge"``.
        lambda1, lambda2 : float
            Regularisers (>= 0) of eq. (1).
        demo_ids : sequence of int
            Demonstrations to train on (must exist).
        options : dict, optional
            JSON-serialisable estimator keyword arguments and job options
            (``{"warm_start_run": id}``).
        """
        if not isinstance(method, str) or not method:
            raise ValueError(f"run: method must be a non-empty string, got {method!r}")
        for label, lam in (("lambda1", lambda1), ("lambda2", lambda2)):
            if not (isinstance(lam, (int, float, np.floating, np.integer)) and math.isfinite(lam)
                    and lam >= 0):
                raise ValueError(f"run: {label} must be a finite number >= 0, got {lam!r}")
        ids = [int(i) for i in demo_ids]
        try:
            opts = _dumps(dict(options or {}))
        except TypeError as exc:
            raise ValueError(f"run: options must be JSON-serialisable ({exc})") from None
        with self._write() as conn:
            if ids:
                marks = ",".join("?" * len(set(ids)))
                found = {
                    int(r[0])
                    for r in conn.execute(
                        f"SELECT id FROM demonstrations WHERE id IN ({marks})", sorted(set(ids))
                    )
                }
                missing = sorted(set(ids) - found)
                if missing:
                    raise ValueError(f"run: no demonstration with id(s) {missing} in {self.path}")
            cur = conn.execute(
                "INSERT INTO runs (method, lambda1, lambda2, demo_ids, options, status, "
                "created) VALUES (?,?,?,?,?,'queued',?)",
                (method, float(lambda1), float(lambda2), _dumps(ids), opts, time.time()),
            )
            return int(cur.lastrowid or 0)

    def update_run(
        self,
        run_id: int,
        *,
        status: str | None = None,
        progress: float | None = None,
        history: list[dict[str, Any]] | None = None,
        timings: dict[str, Any] | None = None,
        error: str | None = None,
    ) -> None:
        """Update fields of run ``run_id`` in one transaction.

        Moving to ``"running"`` sets ``started`` (if unset); moving to a
        terminal status sets ``finished``; moving back to ``"queued"`` clears
        both and the error.

        Raises
        ------
        StoreError
            When the run's status is terminal (done, failed, cancelled) and
            ``status`` differs: a finished run never changes its status (the
            whole update is refused).
        KeyError
            No such run.
        """
        sets: list[str] = []
        args: list[Any] = []
        now = time.time()
        if status is not None:
            if status not in STATUSES:
                raise ValueError(f"run {run_id}: status {status!r} is not one of {STATUSES}")
            sets.append("status = ?")
            args.append(status)
            if status == "running":
                sets.append("started = coalesce(started, ?)")
                args.append(now)
            elif status in TERMINAL_STATUSES:
                sets.append("finished = ?")
                args.append(now)
            elif status == "queued":
                sets.append("started = NULL, finished = NULL, error = NULL")
        if progress is not None:
            sets.append("progress = ?")
            args.append(float(min(100.0, max(0.0, progress))))
        if history is not None:
            sets.append("history = ?")
            args.append(_dumps(list(history)))
        if timings is not None:
            sets.append("timings = ?")
            args.append(_dumps(dict(timings)))
        if error is not None:
            sets.append("error = ?")
            args.append(str(error))
        if not sets:
            return
        with self._write() as conn:
            if status is not None:  # the store-level guard: a terminal status never changes
                row = conn.execute("SELECT status FROM runs WHERE id = ?", (int(run_id),)).fetchone()
                if row is None:
                    raise KeyError(f"no run with id {run_id} in {self.path}")
                if row[0] in TERMINAL_STATUSES and status != row[0]:
                    raise StoreError(f"run {run_id} is {row[0]!r}; a finished run's status never changes "
                                     f"(refused: {status!r})")
            cur = conn.execute(
                f"UPDATE runs SET {', '.join(sets)} WHERE id = ?", (*args, int(run_id))
            )
            if cur.rowcount == 0:
                raise KeyError(f"no run with id {run_id} in {self.path}")

    _RUN_COLUMNS = (
        "r.id, r.method, r.lambda1, r.lambda2, r.demo_ids, r.options, r.status, "
        "r.progress, {history}, r.timings, r.error, r.created, r.started, r.finished, "
        "(SELECT max(p.id) FROM primitives p WHERE p.run_id = r.id), r.name, r.note, r.pinned, r.metrics"
    )
    _RUN_SQL = "SELECT " + _RUN_COLUMNS.format(history="r.history") + " FROM runs r"
    #: The same without the history (the runs table needs none; a sweep's is thousands of rows).
    _RUN_SQL_LIGHT = "SELECT " + _RUN_COLUMNS.format(history="'[]'") + " FROM runs r"
    #: The last parse of the light rows, by run id (replaced, never changed in place).
    _parsed_runs: dict[int, tuple[Sequence[Any], RunInfo]] = {}

    def _runs_from_rows(self, rows: list[Sequence[Any]]) -> tuple[RunInfo, ...]:
        """Parsed light rows; a row unchanged since the last parse keeps its RunInfo
        (after a write to one run, one row is parsed again, not all). Damaged rows are
        left out (:meth:`~app.store.base.StoreBase._parse_all`)."""
        last = self._parsed_runs
        parsed: dict[int, tuple[Sequence[Any], RunInfo]] = {}
        for r in rows:
            old = last.get(r[0])
            if old is not None and old[0] == r:
                parsed[r[0]] = old
            else:
                for info in self._parse_all("runs", parse.run_info, (r,)):
                    parsed[r[0]] = (r, info)
        self._parsed_runs = parsed
        return tuple(p[1] for p in parsed.values())

    def get_run(self, run_id: int, *, history: bool = True) -> RunInfo:
        """Return run ``run_id`` (``history=False``: with an empty history, faster)."""
        sql = self._RUN_SQL if history else self._RUN_SQL_LIGHT

        def fetch(conn: Any) -> Any:
            return conn.execute(sql + " WHERE r.id = ?", (int(run_id),)).fetchone()

        def build(row: Any) -> RunInfo | None:
            return None if row is None else self._parse("runs", parse.run_info, row)

        if history:  # (not kept: a sweep's history is thousands of rows)
            with self._read() as conn:
                run = build(fetch(conn))
        else:
            run = self._snapshot(("run", int(run_id)), fetch, build)
        if run is None:
            raise KeyError(f"no run with id {run_id} in {self.path}")
        return run

    def list_runs(
        self,
        status: str | Sequence[str] | None = None,
        *,
        history: bool = True,
        kind: str | None = None,
    ) -> list[RunInfo]:
        """All runs (optionally only those with the given status(es)), oldest first.

        Parameters
        ----------
        status : str or sequence of str, optional
        history : bool
            False: leave every run's ``history`` empty (one fast query for
            tables and lists; :meth:`get_run` has it).
        kind : {"training", "analysis"}, optional
            Only trainings, or only analyses (:data:`~app.store.rows.ANALYSIS_METHODS`).
        """
        if kind is not None and kind not in ("training", "analysis"):
            raise ValueError(f"list_runs: kind must be 'training' or 'analysis', got {kind!r}")
        wanted = None if status is None else (status,) if isinstance(status, str) else tuple(status)
        if not history:  # every run's row, parsed once per store change; filtered here
            every: tuple[RunInfo, ...] = self._snapshot(
                ("runs",), lambda conn: self._rows(conn, "runs", self._RUN_SQL_LIGHT, alias="r"),
                self._runs_from_rows)
            return [r for r in every if (wanted is None or r.status in wanted)
                    and (kind is None or (r.method in ANALYSIS_METHODS) == (kind == "analysis"))]
        where: list[str] = []
        args: list[Any] = []
        if wanted is not None:
            where.append(f"r.status IN ({','.join('?' * len(wanted))})")
            args += wanted
        if kind is not None:
            neg = "NOT " if kind == "training" else ""
            where.append(f"r.method {neg}IN ({','.join('?' * len(ANALYSIS_METHODS))})")
            args += ANALYSIS_METHODS
        with self._read() as conn:
            rows = self._rows(conn, "runs", self._RUN_SQL, alias="r", where=" AND ".join(where), args=args)
        return list(self._parse_all("runs", parse.run_info, rows))

    def latest_training_run(self, demo_id: int) -> int | None:
        """The newest finished training run with a primitive that used
        demonstration ``demo_id`` (analysis runs never count); None when none."""
        want = int(demo_id)  # (from the parsed listing: after a write, one row is parsed again, not 500 id lists)
        for r in reversed(self.list_runs("done", history=False, kind="training")):  # newest first
            if r.primitive_id is not None and want in r.demo_ids:
                return int(r.id)
        return None

    def set_run_metrics(self, metrics: dict[int, dict[str, dict[str, Any]]]) -> None:
        """Merge cached Table-1 numbers into runs' ``metrics`` in one transaction.

        Parameters
        ----------
        metrics : dict
            ``{run_id: {"<demo_id>": {"start", "stop", ...numbers}}}``; entries of
            demonstrations not named are kept. Runs that are gone are skipped.
        """
        if not metrics:
            return
        with self._write() as conn:
            for run_id, per_demo in metrics.items():
                row = conn.execute("SELECT metrics FROM runs WHERE id = ?", (int(run_id),)).fetchone()
                if row is None:
                    continue
                merged = dict(self._parse("runs", lambda r: parse.json_of(r[0], "metrics", dict), row, run_id)
                              if row[0] else {})
                merged.update({str(k): dict(v) for k, v in per_demo.items()})
                conn.execute("UPDATE runs SET metrics = ? WHERE id = ?", (_dumps(merged), int(run_id)))

    def delete_run(self, run_id: int) -> None:
        """Delete run ``run_id`` and its primitives; undoable
        (:meth:`~app.store.trash.TrashMixin.undo_delete`)."""
        rid = int(run_id)
        with self._write() as conn:
            row = conn.execute("SELECT method FROM runs WHERE id = ?", (rid,)).fetchone()
            if row is None:
                raise KeyError(f"no run with id {run_id} in {self.path}")
            self._to_trash(conn, "run", f"run {rid} ({row[0]})", [
                ("runs", "id = ?", (rid,)),
                ("primitives", "run_id = ?", (rid,)),
            ])
            conn.execute("DELETE FROM runs WHERE id = ?", (rid,))

    def rename_run(self, run_id: int, name: str) -> None:
        """Give run ``run_id`` a name ("" removes it)."""
        self._set_run_field(run_id, "name", str(name).strip())

    def note_run(self, run_id: int, note: str) -> None:
        """Set run ``run_id``'s note."""
        self._set_run_field(run_id, "note", str(note))

    def pin_run(self, run_id: int, pinned: bool = True) -> None:
        """Pin (or unpin) run ``run_id`` to the top of the runs table."""
        self._set_run_field(run_id, "pinned", 1 if pinned else 0)

    def _set_run_field(self, run_id: int, column: str, value: Any) -> None:
        if column not in ("name", "note", "pinned"):  # pragma: no cover - internal
            raise ValueError(column)
        with self._write() as conn:
            cur = conn.execute(f"UPDATE runs SET {column} = ? WHERE id = ?", (value, int(run_id)))
            if cur.rowcount == 0:
                raise KeyError(f"no run with id {run_id} in {self.path}")

    def fail_interrupted_runs(self) -> list[int]:
        """Mark runs a stopped server left ``running``/``queued`` as ``failed``.

        Called by :class:`app.jobs.JobManager` when it starts (not by
        :class:`Store`, so that a second reader never touches live runs).
        Runs are not re-queued: a run that crashed the server (say, out of
        memory) would crash it again on every start.

        Returns
        -------
        list of int
            Ids of the runs marked failed.
        """
        with self._write() as conn:
            rows = conn.execute(
                "SELECT id, status FROM runs WHERE status IN ('running', 'queued') ORDER BY id"
            ).fetchall()
            now = time.time()
            for run_id, status in rows:
                conn.execute(
                    "UPDATE runs SET status = 'failed', error = ?, finished = ? WHERE id = ?",
                    (INTERRUPTED_RUNNING if status == "running" else INTERRUPTED_QUEUED, now,
                     run_id),
                )
        return [int(r[0]) for r in rows]
