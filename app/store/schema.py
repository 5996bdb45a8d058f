"""Schema of the session store and the migrations that build it.

The schema version lives in SQLite's ``PRAGMA user_version``. ``MIGRATIONS[i]``
brings a database from version ``i`` to ``i + 1``; a fresh file (version 0, no
tables) is migrated step by step to :data:`SCHEMA_VERSION`. Each step runs in
its own transaction together with the ``user_version`` bump, so a failed step
leaves the file at the previous version.

To change the schema: append a migration (never edit a released one), bump
:data:`SCHEMA_VERSION` to ``len(MIGRATIONS)`` and add a test that opens a file
written at the previous version.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Sequence

Migration = Callable[[sqlite3.Connection], None]

#: Tables every lsdp-studio store has (used to recognise foreign databases).
TABLES = ("meta", "recordings", "demonstrations", "runs", "primitives", "sets", "set_members", "trash",
          "executions")

#: Run statuses, in the order a run normally passes through them.
STATUSES = ("queued", "running", "done", "failed", "cancelled")


def run_script(conn: sqlite3.Connection, script: str) -> None:
    """Execute ``script`` statement by statement inside the current transaction.

    ``sqlite3.Connection.executescript`` commits a pending transaction first,
    which would make a migration non-atomic; this splits the script on
    complete statements instead.
    """
    pending = ""
    for line in script.splitlines(keepends=True):
        pending += line
        if sqlite3.complete_statement(pending):
            conn.execute(pending)
            pending = ""
    if pending.strip():
        raise ValueError(f"incomplete SQL statement in migration: {pending.strip()!r}")


def _v0_to_v1(conn: sqlite3.Connection) -> None:
    """Create the first schema: meta, recordings, demonstrations, runs, primitives."""
    statuses = ", ".join(f"'{s}'" for s in STATUSES)
    run_script(
        conn,
        f"""
        CREATE TABLE meta (
            key   TEXT PRIMARY KEY,
            value TEXT NOT NULL
        );
        INSERT INTO meta (key, value) VALUES ('data_version', '0');

        CREATE TABLE recordings (
            id          INTEGER PRIMARY KEY AUTOINCREMENT,
            name        TEXT    NOT NULL,
            source      TEXT    NOT NULL DEFAULT '',
            sample_rate REAL    NOT NULL,
            n_samples   INTEGER NOT NULL,
            n_joints    INTEGER NOT NULL,
            joint_names TEXT    NOT NULL,          -- JSON list of str
            t           BLOB    NOT NULL,          -- .npy bytes, (N,) float
            q           BLOB    NOT NULL,          -- .npy bytes, (N, n) float
            balls       BLOB,                      -- .npy bytes, (M, 4) or NULL
            notes       TEXT    NOT NULL DEFAULT '[]',  -- JSON list of str
            created     REAL    NOT NULL           -- Unix time, s
        );

        CREATE TABLE demonstrations (
            id           INTEGER PRIMARY KEY AUTOINCREMENT,
            recording_id INTEGER NOT NULL
                         REFERENCES recordings(id) ON DELETE CASCADE,
            start        INTEGER NOT NULL,         -- sample index, inclusive
            stop         INTEGER NOT NULL,         -- sample index, exclusive
            name         TEXT    NOT NULL,
            created      REAL    NOT NULL,
            CHECK (0 <= start AND start < stop)
        );
        CREATE INDEX demonstrations_by_recording ON demonstrations(recording_id);

        CREATE TABLE runs (
            id        INTEGER PRIMARY KEY AUTOINCREMENT,
            method    TEXT    NOT NULL,
            lambda1   REAL    NOT NULL,
            lambda2   REAL    NOT NULL,
            demo_ids  TEXT    NOT NULL,            -- JSON list of int
            options   TEXT    NOT NULL DEFAULT '{{}}',  -- JSON object
            status    TEXT    NOT NULL DEFAULT 'queued' CHECK (status IN ({statuses})),
            progress  REAL    NOT NULL DEFAULT 0,  -- percent, 0..100
            history   TEXT    NOT NULL DEFAULT '[]',  -- JSON list of dict
            timings   TEXT    NOT NULL DEFAULT '{{}}',  -- JSON object, seconds
            error     TEXT,
            created   REAL    NOT NULL,
            started   REAL,
            finished  REAL
        );

        CREATE TABLE primitives (
            id      INTEGER PRIMARY KEY AUTOINCREMENT,
            run_id  INTEGER REFERENCES runs(id) ON DELETE CASCADE,
            method  TEXT    NOT NULL,
            json    TEXT    NOT NULL,              -- Primitive.to_json()
            created REAL    NOT NULL
        );
        CREATE INDEX primitives_by_run ON primitives(run_id);
        """
    )


def _v1_to_v2(conn: sqlite3.Connection) -> None:
    """Curation (issue 10): demonstration flag + note, run name + note + pin,
    named sets of demonstrations, and the trash that makes deletes undoable."""
    run_script(
        conn,
        """
        ALTER TABLE demonstrations ADD COLUMN flag TEXT CHECK (flag IS NULL OR flag IN ('keep', 'reject'));
        ALTER TABLE demonstrations ADD COLUMN note TEXT NOT NULL DEFAULT '';
        ALTER TABLE runs ADD COLUMN name TEXT NOT NULL DEFAULT '';
        ALTER TABLE runs ADD COLUMN note TEXT NOT NULL DEFAULT '';
        ALTER TABLE runs ADD COLUMN pinned INTEGER NOT NULL DEFAULT 0;

        CREATE TABLE sets (
            id      INTEGER PRIMARY KEY AUTOINCREMENT,
            name    TEXT    NOT NULL UNIQUE,
            note    TEXT    NOT NULL DEFAULT '',
            created REAL    NOT NULL
        );
        CREATE TABLE set_members (
            set_id   INTEGER NOT NULL REFERENCES sets(id) ON DELETE CASCADE,
            demo_id  INTEGER NOT NULL REFERENCES demonstrations(id) ON DELETE CASCADE,
            position INTEGER NOT NULL,
            PRIMARY KEY (set_id, demo_id)
        );
        CREATE INDEX set_members_by_demo ON set_members(demo_id);

        CREATE TABLE trash (
            id      INTEGER PRIMARY KEY AUTOINCREMENT,
            kind    TEXT    NOT NULL,              -- recording | demonstration | run | set
            label   TEXT    NOT NULL,              -- what was deleted, for "Undo delete of ..."
            payload TEXT    NOT NULL,              -- JSON: {table: [row, ...]} in restore order
            deleted REAL    NOT NULL
        );
        """,
    )


def _v2_to_v3(conn: sqlite3.Connection) -> None:
    """Review loop speed (issue 10): each run's Table-1 numbers, cached per
    demonstration window (JSON ``{demo_id: {start, stop, n_parameters, ...}}``),
    so the runs table never re-evaluates 500 primitives."""
    run_script(conn, "ALTER TABLE runs ADD COLUMN metrics TEXT NOT NULL DEFAULT '{}';")


def _v3_to_v4(conn: sqlite3.Connection) -> None:
    """Executions on a robot (issue 21): what the arm did is a recording (measured q);
    its row here links it to the primitive and keeps the commanded positions, the phase
    of each sample, the reported effort and the run's figures."""
    run_script(
        conn,
        """
        CREATE TABLE executions (
            id           INTEGER PRIMARY KEY AUTOINCREMENT,
            recording_id INTEGER NOT NULL UNIQUE
                         REFERENCES recordings(id) ON DELETE CASCADE,
            primitive_id INTEGER REFERENCES primitives(id) ON DELETE SET NULL,
            method       TEXT    NOT NULL DEFAULT '',
            demo         INTEGER NOT NULL DEFAULT 0,
            speed        REAL    NOT NULL,
            target       TEXT    NOT NULL,         -- 'sim' or udp://HOST:PORT
            status       TEXT    NOT NULL,         -- done, stopped, lost
            message      TEXT    NOT NULL DEFAULT '',
            q_cmd        BLOB    NOT NULL,         -- .npy bytes, (N, n) rad
            phase        BLOB    NOT NULL,         -- .npy bytes, (N,) int8, index into PHASES
            effort       BLOB,                     -- .npy bytes, (N, n) N m, or NULL
            metrics      TEXT    NOT NULL DEFAULT '{}',  -- JSON: tracking RMS/max, peak effort, ...
            created      REAL    NOT NULL
        );
        CREATE INDEX executions_by_primitive ON executions(primitive_id);
        """,
    )


#: ``MIGRATIONS[i]`` migrates a store from schema version ``i`` to ``i + 1``.
MIGRATIONS: tuple[Migration, ...] = (_v0_to_v1, _v1_to_v2, _v2_to_v3, _v3_to_v4)

#: The schema version this lsdp-studio writes.
SCHEMA_VERSION = len(MIGRATIONS)


class StoreError(ValueError):
    """The store file cannot be used (not a database, foreign, corrupt)."""


class StoreVersionError(StoreError):
    """The store was written by a newer lsdp-studio (higher schema version)."""


def user_version(conn: sqlite3.Connection) -> int:
    """Return the schema version recorded in the file (``PRAGMA user_version``)."""
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def migrate(
    conn: sqlite3.Connection,
    *,
    where: str,
    migrations: Sequence[Migration] = MIGRATIONS,
) -> int:
    """Bring the database on ``conn`` up to ``len(migrations)``.

    Parameters
    ----------
    conn : sqlite3.Connection
        Connection in autocommit mode (``isolation_level=None``).
    where : str
        Name of the file, for error messages.
    migrations : sequence of callables
        The migration list (``MIGRATIONS`` unless testing the mechanism).

    Returns
    -------
    int
        The schema version after migrating.

    Raises
    ------
    StoreVersionError
        The file's version is higher than ``len(migrations)``.
    StoreError
        A version-0 file holds tables of some other application.
    """
    target = len(migrations)
    version = user_version(conn)
    if version > target:
        raise StoreVersionError(
            f"{where}: store was written by a newer lsdp-studio (schema version "
            f"{version}, this version reads up to {target}); upgrade lsdp-studio "
            "or choose another store file"
        )
    if version == 0:
        names = [
            r[0]
            for r in conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table' "
                "AND name NOT LIKE 'sqlite_%'"
            )
        ]
        if names:
            raise StoreError(
                f"{where}: not an lsdp-studio store (a SQLite database with "
                f"schema version 0 and foreign tables {sorted(names)})"
            )
    while version < target:
        conn.execute("BEGIN IMMEDIATE")
        try:
            migrations[version](conn)
            conn.execute(f"PRAGMA user_version = {version + 1}")
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        version += 1
    return version
