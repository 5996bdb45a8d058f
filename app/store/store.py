"""The session store: one SQLite file holding everything a session has.

Recordings (arrays as ``.npy`` blobs), demonstrations (windows into
recordings), training runs (settings, status, progress, history, timings) and
the primitives they learned (``Primitive.to_json()`` text). The store is the
only place state lives; the dashboard holds handles to it, not truth.

Concurrency
-----------
One :class:`Store` owns one connection guarded by a re-entrant lock, so it can
be shared by the dashboard's threads. The file is in WAL mode, so several
``Store`` objects (threads, processes) may open the same file: readers never
block, writers queue (``busy_timeout``). Every write transaction bumps a
``data_version`` counter kept in the ``meta`` table, so it is visible to every
connection and process; the UI polls :attr:`Store.data_version` to refresh.

Times are Unix times in seconds (``time.time()``).
"""

from __future__ import annotations

import io
import json
import math
import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from app.data.recording import Demonstration, Recording
from app.store.schema import (
    MIGRATIONS,
    SCHEMA_VERSION,
    STATUSES,
    Migration,
    StoreError,
    migrate,
)

if TYPE_CHECKING:  # app.core is imported lazily: the store must open without it
    from app.core.primitive import Primitive

#: Statuses a run cannot leave.
TERMINAL_STATUSES = ("done", "failed", "cancelled")

#: Error written to runs a crashed server left running / queued.
INTERRUPTED_RUNNING = "server stopped while running"
INTERRUPTED_QUEUED = "server stopped before the run started"


def default_store_path() -> Path:
    """Return the default store file, ``<user data dir>/lsdp-studio/session.sqlite``.

    The directory is not created here; :class:`Store` creates it on open.
    """
    import platformdirs

    return Path(platformdirs.user_data_dir("lsdp-studio")) / "session.sqlite"


# ---------------------------------------------------------------------------
# Row types


@dataclass(frozen=True)
class RecordingInfo:
    """Summary of a stored recording (no arrays).

    Attributes
    ----------
    id : int
    name, source : str
    n_samples, n_joints : int
    sample_rate : float
        Hz.
    duration : float
        Seconds, ``t[-1] - t[0]``.
    joint_names : tuple of str
    notes : tuple of str
    has_balls : bool
    n_demonstrations : int
    created : float
        Unix time, s.
    """

    id: int
    name: str
    source: str
    n_samples: int
    n_joints: int
    sample_rate: float
    duration: float
    joint_names: tuple[str, ...]
    notes: tuple[str, ...]
    has_balls: bool
    n_demonstrations: int
    created: float


@dataclass(frozen=True)
class DemoInfo:
    """A demonstration window ``[start, stop)`` (sample indices) of a recording.

    Attributes
    ----------
    id, recording_id, start, stop : int
    name : str
    n_samples : int
        ``stop - start``.
    duration : float
        Seconds, ``n_samples / sample_rate`` of the recording.
    created : float
        Unix time, s.
    """

    id: int
    recording_id: int
    start: int
    stop: int
    name: str
    n_samples: int
    duration: float
    created: float


@dataclass(frozen=True)
class RunInfo:
    """One training run as stored.

    Attributes
    ----------
    id : int
    method : str
        ``"lsdp" | "clsdp" | "dmp" | "ridge"`` (or a registered test method).
    lambda1, lambda2 : float
        Regularisers of eq. (1).
    demo_ids : tuple of int
    options : dict
        Estimator keyword arguments plus job options (``warm_start_run``).
    status : str
        ``"queued" | "running" | "done" | "failed" | "cancelled"``.
    progress : float
        Percent, 0..100.
    history : list of dict
        One entry per fit iteration (iteration, cost, residual, n_features, seconds, ...).
    timings : dict
        Seconds: ``queued`` (submit to start), ``fit``, ``total`` (submit to done), ...
    error : str or None
        Why the run failed or was cancelled.
    created, started, finished : float or None
        Unix times, s.
    primitive_id : int or None
        The primitive the run produced (latest), if any.
    """

    id: int
    method: str
    lambda1: float
    lambda2: float
    demo_ids: tuple[int, ...]
    options: dict[str, Any]
    status: str
    progress: float
    history: list[dict[str, Any]]
    timings: dict[str, Any]
    error: str | None
    created: float
    started: float | None
    finished: float | None
    primitive_id: int | None

    @property
    def is_finished(self) -> bool:
        """True when the status is terminal (done, failed, cancelled)."""
        return self.status in TERMINAL_STATUSES


@dataclass(frozen=True)
class PrimitiveInfo:
    """A stored primitive without decoding it: id, run_id, method, created."""

    id: int
    run_id: int | None
    method: str
    created: float
    size: int = field(default=0)


# ---------------------------------------------------------------------------
# Array blobs


def array_to_blob(a: NDArray[Any]) -> bytes:
    """Serialise an array to ``.npy`` bytes (dtype and shape in the header)."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def blob_to_array(b: bytes) -> NDArray[Any]:
    """Inverse of :func:`array_to_blob`; the result is a fresh writeable array."""
    return np.load(io.BytesIO(b), allow_pickle=False)


def _balls_blob(balls: NDArray[Any] | None, where: str) -> bytes | None:
    """``.npy`` bytes of ball observations (M, 4), None for none; ValueError when malformed."""
    if balls is None:
        return None
    raw = np.asarray(balls)
    try:
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: balls must be numbers (M, 4): t [s], x, y, z [m]") from None
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{where}: balls have shape {arr.shape}; expected (M, 4): t [s], x, y, z [m]")
    if arr.shape[0] == 0:
        return None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: balls contain NaN or inf; expected finite numbers")
    return array_to_blob(raw if raw.dtype.kind == "f" else arr)  # floats stored bit for bit


def _dumps(obj: Any) -> str:
    return json.dumps(obj, default=_json_default)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    raise TypeError(f"cannot store {type(o).__name__} as JSON")


# ---------------------------------------------------------------------------
# The store


class Store:
    """The session store on a SQLite file.

    Parameters
    ----------
    path : str or Path
        The database file; created (with its directory) when missing, migrated
        when older.
    read_only : bool
        Open without write access (no creation, no migration).
    timeout : float
        Seconds to wait for another writer before failing (``busy_timeout``).

    Raises
    ------
    StoreError
        ``path`` is a directory, not a SQLite database, or another
        application's database.
    StoreVersionError
        The file was written by a newer lsdp-studio.

    Notes
    -----
    Thread-safe: one connection, guarded by a re-entrant lock. Use as a
    context manager or call :meth:`close`.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        read_only: bool = False,
        timeout: float = 30.0,
        _migrations: Sequence[Migration] = MIGRATIONS,
    ) -> None:
        self.path = Path(path).expanduser()
        self.read_only = read_only
        self._lock = threading.RLock()
        self._tx_depth = 0  # > 0 inside transaction(): inner writes join it
        self._closed = False
        where = str(self.path)
        if self.path.is_dir():
            raise StoreError(f"{where}: is a directory, expected a store file (.sqlite)")
        try:
            if read_only:
                if not self.path.exists():
                    raise StoreError(f"{where}: no such store file")
                uri = f"{self.path.resolve().as_uri()}?mode=ro"
                conn = sqlite3.connect(
                    uri, uri=True, timeout=timeout, isolation_level=None,
                    check_same_thread=False,
                )
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                conn = sqlite3.connect(
                    str(self.path), timeout=timeout, isolation_level=None,
                    check_same_thread=False,
                )
        except (OSError, sqlite3.Error) as exc:
            raise StoreError(f"{where}: cannot open the store file ({exc})") from exc
        self._conn = conn
        try:
            conn.execute(f"PRAGMA busy_timeout = {int(timeout * 1000)}")
            # The first real read: fails here for a file that is not a database.
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
            conn.execute("PRAGMA foreign_keys = ON")
            if not read_only:
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":  # pragma: no cover - exotic filesystems
                    conn.execute("PRAGMA journal_mode = DELETE")
                conn.execute("PRAGMA synchronous = NORMAL")
                self.schema_version = migrate(conn, where=where, migrations=_migrations)
            else:
                from app.store.schema import StoreVersionError, user_version

                self.schema_version = user_version(conn)
                if self.schema_version > len(_migrations):
                    raise StoreVersionError(
                        f"{where}: store was written by a newer lsdp-studio (schema "
                        f"version {self.schema_version}, this version reads up to "
                        f"{len(_migrations)})"
                    )
                if self.schema_version < len(_migrations):
                    raise StoreError(
                        f"{where}: store has schema version {self.schema_version}; "
                        "open it once for writing to migrate it"
                    )
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise StoreError(f"{where}: not an lsdp-studio store ({exc})") from exc
        except BaseException:
            conn.close()
            raise

    # -- plumbing -----------------------------------------------------------

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Store({str(self.path)!r})"

    def close(self) -> None:
        """Close the connection (idempotent)."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._conn.close()

    @contextmanager
    def transaction(self) -> Iterator[Store]:
        """Group several writes into one transaction (all or nothing).

        Every method that writes joins it instead of committing on its own;
        ``data_version`` is bumped once, at the commit. Other threads using
        this ``Store`` wait until it ends.

        Examples
        --------
        >>> with store.transaction():                          # doctest: +SKIP
        ...     run_id = store.create_run("lsdp", 0.1, 2.7e-6, [], {})
        ...     store.save_primitive(run_id, primitive)
        """
        with self._write():
            self._tx_depth += 1
            try:
                yield self
            finally:
                self._tx_depth -= 1

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction; bumps ``data_version``; rolls back on error.
        Inside :meth:`transaction` it joins the open transaction (as a savepoint)."""
        if self.read_only:
            raise StoreError(f"{self.path}: store is open read-only")
        with self._lock:
            self._check_open()
            conn = self._conn
            if self._tx_depth:  # inside transaction(): a savepoint keeps this write all or nothing
                conn.execute("SAVEPOINT write")
                try:
                    yield conn
                except BaseException:
                    conn.execute("ROLLBACK TO write")
                    raise
                finally:
                    conn.execute("RELEASE write")
                return
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
                conn.execute(
                    "UPDATE meta SET value = CAST(value AS INTEGER) + 1 "
                    "WHERE key = 'data_version'"
                )
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise

    @contextmanager
    def _read(self) -> Iterator[sqlite3.Connection]:
        """A consistent read (one transaction) under the lock; inside :meth:`transaction`
        it reads the open transaction (its uncommitted writes included)."""
        with self._lock:
            self._check_open()
            conn = self._conn
            if self._tx_depth:
                yield conn
                return
            conn.execute("BEGIN")
            try:
                yield conn
            finally:
                conn.execute("COMMIT")

    def _check_open(self) -> None:
        if self._closed:
            raise StoreError(f"{self.path}: store is closed")

    @property
    def data_version(self) -> int:
        """Monotone counter bumped by every write (from any connection or process)."""
        with self._lock:
            self._check_open()
            row = self._conn.execute(
                "SELECT value FROM meta WHERE key = 'data_version'"
            ).fetchone()
        return int(row[0])

    def changed_since(self, version: int) -> bool:
        """True when something was written after ``data_version`` was ``version``."""
        return self.data_version != version

    # -- recordings -----------------------------------------------------------

    def add_recording(self, rec: Recording, name: str | None = None) -> int:
        """Store a recording and return its id.

        Parameters
        ----------
        rec : Recording
            t (N,) s, q (N, n) rad, joint names, sample rate (Hz), ...
        name : str, optional
            Label; defaults to ``rec.name``, then ``"recording <id>"``.
        """
        t = np.asarray(rec.t)
        q = np.asarray(rec.q)
        if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
            raise ValueError(
                f"recording {rec.name or rec.source!r}: expected t (N,) and q (N, n), "
                f"got t {t.shape} and q {q.shape}"
            )
        if len(rec.joint_names) != q.shape[1]:
            raise ValueError(
                f"recording {rec.name or rec.source!r}: {len(rec.joint_names)} joint "
                f"names for {q.shape[1]} columns of q"
            )
        balls = _balls_blob(rec.balls, f"recording {rec.name or rec.source!r}")
        with self._write() as conn:
            cur = conn.execute(
                "INSERT INTO recordings (name, source, sample_rate, n_samples, n_joints, "
                "joint_names, t, q, balls, notes, created) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                (
                    name or rec.name or "",
                    rec.source or "",
                    float(rec.sample_rate),
                    int(q.shape[0]),
                    int(q.shape[1]),
                    _dumps(list(rec.joint_names)),
                    array_to_blob(t),
                    array_to_blob(q),
                    balls,
                    _dumps(list(rec.notes)),
                    time.time(),
                ),
            )
            rec_id = int(cur.lastrowid or 0)
            if not (name or rec.name):
                conn.execute(
                    "UPDATE recordings SET name = ? WHERE id = ?", (f"recording {rec_id}", rec_id)
                )
        return rec_id

    def get_recording(self, rec_id: int) -> Recording:
        """Return the stored recording ``rec_id`` with its arrays, exactly as stored."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT name, source, sample_rate, joint_names, t, q, balls, notes "
                "FROM recordings WHERE id = ?",
                (int(rec_id),),
            ).fetchone()
        if row is None:
            raise KeyError(f"no recording with id {rec_id} in {self.path}")
        name, source, rate, names, t, q, balls, notes = row
        return Recording(
            t=blob_to_array(t),
            q=blob_to_array(q),
            joint_names=tuple(json.loads(names)),
            sample_rate=float(rate),
            source=source,
            name=name,
            notes=tuple(json.loads(notes)),
            balls=None if balls is None else blob_to_array(balls),
        )

    def list_recordings(self) -> list[RecordingInfo]:
        """All recordings, oldest first (no arrays are decoded)."""
        with self._read() as conn:
            rows = conn.execute(
                "SELECT r.id, r.name, r.source, r.n_samples, r.n_joints, r.sample_rate, "
                "r.joint_names, r.notes, r.balls IS NOT NULL, r.created, "
                "(SELECT count(*) FROM demonstrations d WHERE d.recording_id = r.id) "
                "FROM recordings r ORDER BY r.id"
            ).fetchall()
        return [
            RecordingInfo(
                id=int(r[0]),
                name=r[1],
                source=r[2],
                n_samples=int(r[3]),
                n_joints=int(r[4]),
                sample_rate=float(r[5]),
                duration=(int(r[3]) - 1) / float(r[5]) if float(r[5]) > 0 else math.nan,
                joint_names=tuple(json.loads(r[6])),
                notes=tuple(json.loads(r[7])),
                has_balls=bool(r[8]),
                n_demonstrations=int(r[10]),
                created=float(r[9]),
            )
            for r in rows
        ]

    def rename_recording(self, rec_id: int, name: str) -> None:
        """Rename recording ``rec_id``; ``name`` must not be blank."""
        if not str(name).strip():
            raise ValueError(f"recording {rec_id}: name must not be empty")
        with self._write() as conn:
            cur = conn.execute(
                "UPDATE recordings SET name = ? WHERE id = ?", (str(name).strip(), int(rec_id))
            )
            if cur.rowcount == 0:
                raise KeyError(f"no recording with id {rec_id} in {self.path}")

    def set_balls(self, rec_id: int, balls: NDArray[Any] | None, note: str | None = None) -> None:
        """Attach ball observations to recording ``rec_id`` (replacing any it had).

        Parameters
        ----------
        rec_id : int
        balls : ndarray, shape (M, 4), or None
            Rows ``(t [s] on the recording's clock, x, y, z [m])``, finite.
            None (or no rows) removes the recording's balls.
        note : str, optional
            Appended to the recording's notes in the same transaction (where
            the balls came from, what was done to their times).

        Raises
        ------
        ValueError
            ``balls`` is not a finite (M, 4) array (nothing is written).
        KeyError
            No such recording.
        """
        blob = _balls_blob(balls, f"recording {rec_id}")
        with self._write() as conn:
            row = conn.execute("SELECT notes FROM recordings WHERE id = ?", (int(rec_id),)).fetchone()
            if row is None:
                raise KeyError(f"no recording with id {rec_id} in {self.path}")
            notes = json.loads(row[0]) + ([str(note)] if note else [])
            conn.execute("UPDATE recordings SET balls = ?, notes = ? WHERE id = ?",
                         (blob, _dumps(notes), int(rec_id)))

    def delete_recording(self, rec_id: int) -> None:
        """Delete recording ``rec_id`` and its demonstrations (runs stay)."""
        with self._write() as conn:
            cur = conn.execute("DELETE FROM recordings WHERE id = ?", (int(rec_id),))
            if cur.rowcount == 0:
                raise KeyError(f"no recording with id {rec_id} in {self.path}")

    # -- demonstrations -------------------------------------------------------

    def _insert_windows(
        self,
        conn: sqlite3.Connection,
        rec_id: int,
        windows: Sequence[tuple[int, int]],
        names: Sequence[str] | None,
    ) -> list[int]:
        row = conn.execute(
            "SELECT n_samples, name FROM recordings WHERE id = ?", (int(rec_id),)
        ).fetchone()
        if row is None:
            raise KeyError(f"no recording with id {rec_id} in {self.path}")
        n_samples, rec_name = int(row[0]), row[1]
        if names is not None and len(names) != len(windows):
            raise ValueError(
                f"recording {rec_id}: {len(names)} names for {len(windows)} windows"
            )
        first = int(
            conn.execute(
                "SELECT count(*) FROM demonstrations WHERE recording_id = ?", (int(rec_id),)
            ).fetchone()[0]
        )
        ids = []
        now = time.time()
        for k, window in enumerate(windows):
            try:
                start, stop = (int(v) for v in window)
            except (TypeError, ValueError):
                raise ValueError(
                    f"recording {rec_id}: window {k} is {window!r}, expected (start, stop)"
                ) from None
            if not 0 <= start < stop <= n_samples or stop - start < 2:
                raise ValueError(
                    f"recording {rec_id} ({rec_name!r}): window {k} [{start}, {stop}) must "
                    f"satisfy 0 <= start, start + 2 <= stop <= {n_samples} (samples)"
                )
            name = names[k] if names is not None else f"{rec_name} #{first + k + 1}"
            cur = conn.execute(
                "INSERT INTO demonstrations (recording_id, start, stop, name, created) "
                "VALUES (?,?,?,?,?)",
                (int(rec_id), start, stop, name, now),
            )
            ids.append(int(cur.lastrowid or 0))
        return ids

    def add_demonstrations(
        self,
        rec_id: int,
        windows: Sequence[tuple[int, int]],
        names: Sequence[str] | None = None,
    ) -> list[int]:
        """Add windows ``[start, stop)`` (sample indices) of recording ``rec_id``.

        Returns the new demonstration ids in the order of ``windows``. All or
        nothing: one bad window stores none.
        """
        with self._write() as conn:
            return self._insert_windows(conn, rec_id, windows, names)

    def replace_demonstrations(
        self,
        rec_id: int,
        windows: Sequence[tuple[int, int]],
        names: Sequence[str] | None = None,
    ) -> list[int]:
        """Replace all demonstrations of ``rec_id`` by ``windows`` ("accept segmentation").

        Atomic: on a bad window the old demonstrations stay.
        """
        with self._write() as conn:
            conn.execute("DELETE FROM demonstrations WHERE recording_id = ?", (int(rec_id),))
            return self._insert_windows(conn, rec_id, windows, names)

    def rename_demonstration(self, demo_id: int, name: str) -> None:
        """Rename demonstration ``demo_id``."""
        if not str(name).strip():
            raise ValueError(f"demonstration {demo_id}: name must not be empty")
        with self._write() as conn:
            cur = conn.execute(
                "UPDATE demonstrations SET name = ? WHERE id = ?",
                (str(name).strip(), int(demo_id)),
            )
            if cur.rowcount == 0:
                raise KeyError(f"no demonstration with id {demo_id} in {self.path}")

    def delete_demonstration(self, demo_id: int) -> None:
        """Delete demonstration ``demo_id`` (its recording stays)."""
        with self._write() as conn:
            cur = conn.execute("DELETE FROM demonstrations WHERE id = ?", (int(demo_id),))
            if cur.rowcount == 0:
                raise KeyError(f"no demonstration with id {demo_id} in {self.path}")

    def list_demonstrations(self, rec_id: int | None = None) -> list[DemoInfo]:
        """Demonstrations of recording ``rec_id`` (all when None), by id."""
        sql = (
            "SELECT d.id, d.recording_id, d.start, d.stop, d.name, d.created, r.sample_rate "
            "FROM demonstrations d JOIN recordings r ON r.id = d.recording_id"
        )
        args: tuple[Any, ...] = ()
        if rec_id is not None:
            sql += " WHERE d.recording_id = ?"
            args = (int(rec_id),)
        with self._read() as conn:
            rows = conn.execute(sql + " ORDER BY d.id", args).fetchall()
        return [
            DemoInfo(
                id=int(r[0]),
                recording_id=int(r[1]),
                start=int(r[2]),
                stop=int(r[3]),
                name=r[4],
                n_samples=int(r[3]) - int(r[2]),
                duration=(int(r[3]) - int(r[2])) / float(r[6]) if float(r[6]) > 0 else math.nan,
                created=float(r[5]),
            )
            for r in rows
        ]

    def get_demonstration(self, demo_id: int) -> Demonstration:
        """Return demonstration ``demo_id``: its window of the recording, t shifted to 0."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT d.recording_id, d.start, d.stop, r.t, r.q, r.joint_names, r.source "
                "FROM demonstrations d JOIN recordings r ON r.id = d.recording_id "
                "WHERE d.id = ?",
                (int(demo_id),),
            ).fetchone()
        if row is None:
            raise KeyError(f"no demonstration with id {demo_id} in {self.path}")
        rec_id, start, stop, t_blob, q_blob, names, source = row
        t = blob_to_array(t_blob)[start:stop]
        q = blob_to_array(q_blob)[start:stop]
        return Demonstration(
            t=np.ascontiguousarray(t - t[0]),
            q=np.ascontiguousarray(q),
            joint_names=tuple(json.loads(names)),
            start=int(start),
            stop=int(stop),
            recording_id=int(rec_id),
            source=source,
        )

    # -- runs -----------------------------------------------------------------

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
            cur = conn.execute(
                f"UPDATE runs SET {', '.join(sets)} WHERE id = ?", (*args, int(run_id))
            )
            if cur.rowcount == 0:
                raise KeyError(f"no run with id {run_id} in {self.path}")

    _RUN_SQL = (
        "SELECT r.id, r.method, r.lambda1, r.lambda2, r.demo_ids, r.options, r.status, "
        "r.progress, r.history, r.timings, r.error, r.created, r.started, r.finished, "
        "(SELECT max(p.id) FROM primitives p WHERE p.run_id = r.id) FROM runs r"
    )

    @staticmethod
    def _run_from_row(r: Sequence[Any]) -> RunInfo:
        return RunInfo(
            id=int(r[0]),
            method=r[1],
            lambda1=float(r[2]),
            lambda2=float(r[3]),
            demo_ids=tuple(int(i) for i in json.loads(r[4])),
            options=json.loads(r[5]),
            status=r[6],
            progress=float(r[7]),
            history=json.loads(r[8]),
            timings=json.loads(r[9]),
            error=r[10],
            created=float(r[11]),
            started=None if r[12] is None else float(r[12]),
            finished=None if r[13] is None else float(r[13]),
            primitive_id=None if r[14] is None else int(r[14]),
        )

    def get_run(self, run_id: int) -> RunInfo:
        """Return run ``run_id``."""
        with self._read() as conn:
            row = conn.execute(self._RUN_SQL + " WHERE r.id = ?", (int(run_id),)).fetchone()
        if row is None:
            raise KeyError(f"no run with id {run_id} in {self.path}")
        return self._run_from_row(row)

    def list_runs(self, status: str | Sequence[str] | None = None) -> list[RunInfo]:
        """All runs (optionally only those with the given status(es)), oldest first."""
        sql, args = self._RUN_SQL, ()
        if status is not None:
            wanted = (status,) if isinstance(status, str) else tuple(status)
            sql += f" WHERE r.status IN ({','.join('?' * len(wanted))})"
            args = wanted
        with self._read() as conn:
            rows = conn.execute(sql + " ORDER BY r.id", args).fetchall()
        return [self._run_from_row(r) for r in rows]

    def delete_run(self, run_id: int) -> None:
        """Delete run ``run_id`` and its primitives."""
        with self._write() as conn:
            cur = conn.execute("DELETE FROM runs WHERE id = ?", (int(run_id),))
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

    # -- primitives -----------------------------------------------------------

    def save_primitive(self, run_id: int | None, primitive: Primitive | str) -> int:
        """Store a primitive (a :class:`Primitive` or its JSON text) for ``run_id``.

        Returns the primitive id. ``run_id`` may be None for an uploaded model.
        """
        if isinstance(primitive, str):
            from app.core.primitive import Primitive

            text = primitive
            try:
                method = Primitive.from_json(text).method  # validates
            except ValueError as exc:
                raise ValueError(f"primitive for run {run_id}: {exc}") from None
        else:
            text = primitive.to_json()
            method = str(primitive.method)
        with self._write() as conn:
            if run_id is not None and conn.execute(
                "SELECT 1 FROM runs WHERE id = ?", (int(run_id),)
            ).fetchone() is None:
                raise KeyError(f"no run with id {run_id} in {self.path}")
            cur = conn.execute(
                "INSERT INTO primitives (run_id, method, json, created) VALUES (?,?,?,?)",
                (None if run_id is None else int(run_id), method, text, time.time()),
            )
            return int(cur.lastrowid or 0)

    def get_primitive_json(self, prim_id: int) -> str:
        """Return the stored JSON text of primitive ``prim_id``."""
        with self._read() as conn:
            row = conn.execute("SELECT json FROM primitives WHERE id = ?", (int(prim_id),)).fetchone()
        if row is None:
            raise KeyError(f"no primitive with id {prim_id} in {self.path}")
        return str(row[0])

    def get_primitive(self, prim_id: int) -> Primitive:
        """Return primitive ``prim_id`` (``Primitive.from_json`` of the stored text)."""
        from app.core.primitive import Primitive

        return Primitive.from_json(self.get_primitive_json(prim_id))

    def primitive_for_run(self, run_id: int) -> Primitive | None:
        """The (latest) primitive run ``run_id`` produced, or None."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT max(id) FROM primitives WHERE run_id = ?", (int(run_id),)
            ).fetchone()
        if row is None or row[0] is None:
            return None
        return self.get_primitive(int(row[0]))

    def primitive_json_for_run(self, run_id: int) -> str | None:
        """JSON text of the (latest) primitive of run ``run_id``, or None."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT json FROM primitives WHERE run_id = ? ORDER BY id DESC LIMIT 1",
                (int(run_id),),
            ).fetchone()
        return None if row is None else str(row[0])

    def list_primitives(self) -> list[PrimitiveInfo]:
        """All primitives (not decoded), oldest first."""
        with self._read() as conn:
            rows = conn.execute(
                "SELECT id, run_id, method, created, length(json) FROM primitives ORDER BY id"
            ).fetchall()
        return [
            PrimitiveInfo(
                id=int(r[0]),
                run_id=None if r[1] is None else int(r[1]),
                method=r[2],
                created=float(r[3]),
                size=int(r[4]),
            )
            for r in rows
        ]


__all__ = [
    "DemoInfo",
    "PrimitiveInfo",
    "RecordingInfo",
    "RunInfo",
    "SCHEMA_VERSION",
    "Store",
    "StoreError",
    "TERMINAL_STATUSES",
    "array_to_blob",
    "blob_to_array",
    "default_store_path",
]
