"""The store's connection: opening and migrating the file, write and read
transactions, ``data_version``. The tables' methods live in the mixins
(:mod:`~app.store.recordings`, :mod:`~app.store.demos`, :mod:`~app.store.runs`,
:mod:`~app.store.primitives`) that :class:`app.store.Store` combines.
"""

from __future__ import annotations

import os
import sqlite3
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from app.store.parse import BadField, DamagedRowError, damaged_row
from app.store.schema import MIGRATIONS, Migration, StoreError, migrate


class StoreWarning(UserWarning):
    """Something about the store file the user should know (e.g. an empty file was initialised)."""


#: What reading a damaged store can raise: SQLite's errors, and a text column
#: whose bytes are not UTF-8 (sqlite3 decodes TEXT with Python's codec).
_DB_ERRORS = (sqlite3.Error, UnicodeDecodeError)


def _damaged(path: Path, exc: Exception) -> StoreError:
    """A StoreError naming the file for an SQLite (or text decoding) error met while using it."""
    if isinstance(exc, sqlite3.OperationalError) and "decode" not in str(exc):
        return StoreError(f"{path}: the store cannot be used right now ({exc})")
    return StoreError(f"{path}: the store file is damaged ({exc}); `lsdp doctor --store {path}` "
                      "checks it and repairs what it can")


def default_store_path() -> Path:
    """Return the default store file, ``<user data dir>/lsdp-studio/session.sqlite``.

    The directory is not created here; :class:`Store` creates it on open.
    """
    import platformdirs

    return Path(platformdirs.user_data_dir("lsdp-studio")) / "session.sqlite"


class StoreBase:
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
        #: parsed results of list reads, by key: (data_version they were read at, value)
        self._snapshots: dict[tuple[Any, ...], tuple[int, Any]] = {}
        self._snapshot_version = -1
        self._building: dict[tuple[Any, ...], threading.Lock] = {}
        self._closed = False
        #: What opening the file found worth saying (also emitted as StoreWarning).
        self.notes: list[str] = []
        #: Damaged rows met so far, by (table, row id): what is wrong. Listings leave them
        #: out (and warn once, StoreWarning); reading one of them by id raises DamagedRowError.
        self.damaged: dict[tuple[str, int | None], str] = {}
        where = str(self.path)
        if self.path.is_dir():
            raise StoreError(f"{where}: is a directory, expected a store file (.sqlite)")
        if not read_only:
            self._check_writable(where)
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
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
            conn.close()
            raise StoreError(f"{where}: not an lsdp-studio store ({exc})") from exc
        except BaseException:
            conn.close()
            raise

    def _check_writable(self, where: str) -> None:
        """Refuse, before SQLite touches anything (no -wal/-shm left behind), a file or
        directory this process cannot write; say so when an empty file is initialised."""
        import stat as _stat

        try:
            st = self.path.stat()
        except (FileNotFoundError, NotADirectoryError):
            st = None  # created below (or its directory cannot be: "cannot open the store file")
        except OSError as exc:
            raise StoreError(f"{where}: cannot use the store file ({exc.strerror or exc})") from None
        parent = self.path.parent
        if st is not None:
            if not _stat.S_ISREG(st.st_mode):
                raise StoreError(f"{where}: is not a regular file; expected a store file (.sqlite)")
            if not os.access(self.path, os.W_OK):
                raise StoreError(f"{where}: the store file is read-only for this user; fix its permissions "
                                 "or open it read-only")
            if parent.exists() and not os.access(parent, os.W_OK | os.X_OK):
                raise StoreError(f"{where}: the directory {parent} is read-only; the store needs to write "
                                 "its journal (-wal, -shm) beside the file")
            if st.st_size == 0:
                note = (f"{where}: the store file was empty (0 bytes, e.g. truncated or created by another "
                        "program); a new, empty store was initialised in it")
                self.notes.append(note)
                warnings.warn(note, StoreWarning, stacklevel=3)

    # -- plumbing -----------------------------------------------------------

    def __enter__(self) -> Any:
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
    def transaction(self) -> Iterator[Any]:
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
            try:
                conn.execute("BEGIN IMMEDIATE")
            except sqlite3.Error as exc:
                raise _damaged(self.path, exc) from None
            try:
                yield conn
                conn.execute(
                    "UPDATE meta SET value = CAST(value AS INTEGER) + 1 "
                    "WHERE key = 'data_version'"
                )
                conn.execute("COMMIT")
            except _DB_ERRORS as exc:
                _rollback(conn)
                if isinstance(exc, sqlite3.IntegrityError):  # every write checks its values first:
                    raise StoreError(  # the store's own constraints refusing them means a damaged schema
                        f"{self.path}: the store refused a write its own schema should take ({exc}); the "
                        f"file's schema is damaged: `lsdp doctor --store {self.path}` checks it") from None
                raise _damaged(self.path, exc) from None
            except BaseException:
                _rollback(conn)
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
            try:
                conn.execute("BEGIN")
            except sqlite3.Error as exc:
                raise _damaged(self.path, exc) from None
            try:
                yield conn
            except _DB_ERRORS as exc:
                if isinstance(exc, sqlite3.IntegrityError):
                    raise
                raise _damaged(self.path, exc) from None
            finally:
                try:
                    conn.execute("COMMIT")
                except sqlite3.Error:
                    pass

    # -- rows, each checked (app.store.parse) ------------------------------

    def _parse(self, table: str, parse: Callable[[Any], Any], row: Any, row_id: Any = None) -> Any:
        """``parse(row)``, or DamagedRowError naming the file, ``table`` and the row (its id is
        ``row_id``, else ``row[0]``)."""
        try:
            return parse(row)
        except BadField as bad:
            err = damaged_row(self.path, table, row[0] if row_id is None else row_id, bad)
            self.damaged.setdefault((err.table, err.row_id), str(err))
            raise err from None

    def _parse_all(self, table: str, parse: Callable[[Any], Any], rows: Sequence[Any]) -> tuple[Any, ...]:
        """``parse`` of every row; a damaged row is left out, noted in :attr:`damaged`
        and warned about once (StoreWarning), so the rest stays usable."""
        out = []
        for r in rows:
            try:
                out.append(parse(r))
            except BadField as bad:
                self._note_damage(damaged_row(self.path, table, r[0], bad))
        return tuple(out)

    def _note_damage(self, err: DamagedRowError) -> None:
        key = (err.table, err.row_id)
        if key not in self.damaged:
            self.damaged[key] = str(err)
            warnings.warn(str(err), StoreWarning, stacklevel=4)

    def _rows(self, conn: sqlite3.Connection, table: str, select: str, *, alias: str = "",
              where: str = "", args: Sequence[Any] = ()) -> list[Any]:
        """``select [WHERE where] ORDER BY id`` of ``table``; when one row cannot be read
        (text that is not UTF-8, a damaged record), the rows are read one by one and only
        the unreadable ones are left out (noted in :attr:`damaged`)."""
        a = f"{alias}." if alias else ""
        sql = select + (f" WHERE {where}" if where else "")
        try:
            return conn.execute(sql + f" ORDER BY {a}id", tuple(args)).fetchall()
        except _DB_ERRORS as exc:
            if isinstance(exc, sqlite3.OperationalError) and "decode" not in str(exc):
                raise  # (locked, busy: not damage)
        one = sql + (" AND " if where else " WHERE ") + f"{a}id = ?"
        rows = []
        for (rid,) in conn.execute(f"SELECT id FROM {table} ORDER BY id").fetchall():
            try:
                row = conn.execute(one, (*args, rid)).fetchone()
            except _DB_ERRORS as exc:
                self._note_damage(damaged_row(self.path, table, rid, BadField("*", f"cannot be read ({exc})")))
                continue
            if row is not None:
                rows.append(row)
        return rows

    def _snapshot(
        self, key: tuple[Any, ...], fetch: Callable[[sqlite3.Connection], Any], build: Callable[[Any], Any],
    ) -> Any:
        """``build(fetch(conn))``, kept until the next write (by anyone).

        ``fetch`` reads the rows (under the lock, in one read transaction with
        ``data_version``); ``build`` parses them (outside the lock). While
        ``data_version`` stays the same (no write from this or any other
        connection or process since) the parsed value is returned again;
        inside :meth:`transaction` nothing is kept (it may roll back). The
        value is shared: callers get it as it is and must not change it
        (frozen rows, tuples; list results are copied by the callers here).
        Concurrent misses of one key wait for the first to build it (no
        thundering herd after a write).
        """
        if self._tx_depth:  # in (or waiting for) a transaction: read it as it is, keep nothing
            with self._read() as conn:
                rows = fetch(conn)
            return build(rows)
        with self._lock:
            gate = self._building.setdefault(key, threading.Lock())
        with gate:  # one thread builds a key at a time; the others then find it built
            # (_read holds the lock that a transaction holds throughout: none is open here)
            with self._read() as conn:
                version = self._version(conn)
                hit = self._snapshots.get(key)
                if hit is not None and hit[0] == version:
                    return hit[1]
                rows = fetch(conn)
            value = build(rows)
            with self._lock:
                if version < self._snapshot_version:  # read before a newer write another thread saw
                    return value
                if version > self._snapshot_version or len(self._snapshots) >= 512:
                    self._snapshots = {}
                    self._snapshot_version = version
                self._snapshots[key] = (version, value)
            return value

    def _version(self, conn: sqlite3.Connection) -> int:
        """``data_version`` as ``conn`` sees it (the caller holds the lock).

        A damaged file whose counter is gone or is not an integer is a StoreError
        naming the file, like any other damage.
        """
        try:
            row = conn.execute("SELECT value FROM meta WHERE key = 'data_version'").fetchone()
        except _DB_ERRORS as exc:
            raise _damaged(self.path, exc) from None
        try:
            return int(row[0])
        except (TypeError, ValueError, OverflowError):
            raise _damaged(self.path, ValueError(
                f"meta.data_version is {'missing' if row is None else repr(row[0])[:40]}, "
                "expected an integer")) from None

    def _check_open(self) -> None:
        if self._closed:
            raise StoreError(f"{self.path}: store is closed")

    @property
    def data_version(self) -> int:
        """Monotone counter bumped by every write (from any connection or process)."""
        with self._lock:
            self._check_open()
            return self._version(self._conn)

    def _to_trash(self, conn: sqlite3.Connection, kind: str, label: str,
                  selections: Sequence[tuple[str, str, tuple[Any, ...]]]) -> int:
        """Snapshot rows before a delete (implemented by :class:`~app.store.trash.TrashMixin`)."""
        raise NotImplementedError  # pragma: no cover

    def changed_since(self, version: int) -> bool:
        """True when something was written after ``data_version`` was ``version``."""
        return self.data_version != version


def _rollback(conn: sqlite3.Connection) -> None:
    """ROLLBACK, ignoring "no transaction is active" (SQLite may have rolled back already)."""
    try:
        conn.execute("ROLLBACK")
    except sqlite3.Error:
        pass
