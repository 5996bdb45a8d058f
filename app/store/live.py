"""Appending a live recording to the store while it is made.

A live recording lives in two tables of its own until it is finished:
``live_recordings`` (one row: name, joint names, the kept candidate windows
so far) and ``live_chunks`` (the samples, one row per flush, in order). Each
:func:`append` is its own committed transaction, so a crash or ``kill -9``
loses only what had not been flushed (the recorder flushes every
``FLUSH_S`` ≤ 1 s). :func:`finish` turns it into an ordinary recording with
its demonstrations and deletes the live rows, all in one transaction;
:func:`pending` lists what an interrupted server left, for recovery.

Appends do not bump the store's ``data_version`` (nothing a viewer shows
changes until :func:`finish`), so a dashboard polling it is not woken 2×
a second. The tables are created on first use (``CREATE TABLE IF NOT
EXISTS``): stores written before them need no migration, and readers that
do not know them are not disturbed.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from app.store.store import array_to_blob, blob_to_array

if TYPE_CHECKING:
    import sqlite3

    from app.data.recording import Recording
    from app.store.store import Store

__all__ = ["LiveInfo", "begin", "append", "set_windows", "samples", "pending", "finish", "abandon"]

FloatArray = NDArray[np.float64]

_SCHEMA = (
    """CREATE TABLE IF NOT EXISTS live_recordings (
        id          INTEGER PRIMARY KEY AUTOINCREMENT,
        name        TEXT    NOT NULL,
        source      TEXT    NOT NULL DEFAULT '',
        joint_names TEXT    NOT NULL,            -- JSON list of str
        windows     TEXT    NOT NULL DEFAULT '[]',  -- JSON {"samples": [[start, stop), ...]} received-sample
                                                    -- indices (older servers: [[t_first, t_last], ...] s)
        started     REAL    NOT NULL             -- Unix time, s
    )""",
    """CREATE TABLE IF NOT EXISTS live_chunks (
        live_id INTEGER NOT NULL REFERENCES live_recordings(id) ON DELETE CASCADE,
        k       INTEGER NOT NULL,                -- 0, 1, ... in time order
        t       BLOB    NOT NULL,                -- .npy (m,) float, s
        q       BLOB    NOT NULL,                -- .npy (m, n) float, rad
        PRIMARY KEY (live_id, k)
    )""",
)


@dataclass(frozen=True)
class LiveInfo:
    """An unfinished live recording.

    Attributes
    ----------
    id : int
    name, source : str
    joint_names : tuple of str
    sample_windows : list of (int, int)
        Kept candidate windows, ``[start, stop)`` indices of the samples as received.
    windows : list of (float, float)
        The same as robot times (s) of the first and last sample, as older
        servers saved them (empty otherwise).
    n_samples : int
        Samples stored so far.
    started : float
        Unix time, s.
    """

    id: int
    name: str
    source: str
    joint_names: tuple[str, ...]
    sample_windows: list[tuple[int, int]]
    windows: list[tuple[float, float]]
    n_samples: int
    started: float


@contextmanager
def _quiet_write(store: Store) -> Iterator[sqlite3.Connection]:
    """A committed write that does not bump ``data_version`` (joins an open transaction)."""
    from app.store.schema import StoreError

    if store.read_only:
        raise StoreError(f"{store.path}: store is open read-only")
    with store._lock:  # noqa: SLF001 - this module is part of the store
        store._check_open()  # noqa: SLF001
        conn = store._conn  # noqa: SLF001
        if store._tx_depth:  # noqa: SLF001
            _ensure(conn)
            yield conn
            return
        conn.execute("BEGIN IMMEDIATE")
        try:
            _ensure(conn)
            yield conn
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise


def _ensure(conn: sqlite3.Connection) -> None:
    for stmt in _SCHEMA:
        conn.execute(stmt)


def _exists(conn: sqlite3.Connection) -> bool:
    row = conn.execute("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'live_chunks'").fetchone()
    return bool(row[0])


def begin(store: Store, *, name: str, joint_names: Sequence[str], source: str = "live") -> int:
    """Start a live recording; returns its live id (not a recording id)."""
    with _quiet_write(store) as conn:
        cur = conn.execute(
            "INSERT INTO live_recordings (name, source, joint_names, started) VALUES (?,?,?,?)",
            (str(name), str(source), json.dumps(list(joint_names)), time.time()),
        )
        return int(cur.lastrowid or 0)


def append(store: Store, live_id: int, t: FloatArray, q: FloatArray) -> None:
    """Append samples ``t`` (m,) s and ``q`` (m, n) rad to live recording ``live_id`` (committed)."""
    t = np.ascontiguousarray(t, dtype=float)
    q = np.ascontiguousarray(q, dtype=float)
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise ValueError(f"live recording {live_id}: expected t (m,) and q (m, n), got {t.shape} and {q.shape}")
    if t.size == 0:
        return
    with _quiet_write(store) as conn:
        row = conn.execute("SELECT coalesce(max(k) + 1, 0) FROM live_chunks WHERE live_id = ?",
                           (int(live_id),)).fetchone()
        conn.execute("INSERT INTO live_chunks (live_id, k, t, q) VALUES (?,?,?,?)",
                     (int(live_id), int(row[0]), array_to_blob(t), array_to_blob(q)))


def set_windows(store: Store, live_id: int, windows: Sequence[tuple[int, int]]) -> None:
    """Record the kept candidate windows so far (``[start, stop)`` indices of the samples as received),
    for recovery after a crash."""
    with _quiet_write(store) as conn:
        conn.execute("UPDATE live_recordings SET windows = ? WHERE id = ?",
                     (json.dumps({"samples": [[int(a), int(b)] for a, b in windows]}), int(live_id)))


def samples(store: Store, live_id: int) -> tuple[FloatArray, FloatArray]:
    """All samples of live recording ``live_id``: ``t`` (N,) s and ``q`` (N, n) rad."""
    with store._read() as conn:  # noqa: SLF001
        if not _exists(conn):
            raise KeyError(f"no live recording {live_id} in {store.path}")
        rows = conn.execute("SELECT t, q FROM live_chunks WHERE live_id = ? ORDER BY k", (int(live_id),)).fetchall()
        names = conn.execute("SELECT joint_names FROM live_recordings WHERE id = ?", (int(live_id),)).fetchone()
    if names is None:
        raise KeyError(f"no live recording {live_id} in {store.path}")
    n = len(json.loads(names[0]))
    if not rows:
        return np.zeros(0), np.zeros((0, n))
    return (np.concatenate([blob_to_array(r[0]) for r in rows]),
            np.concatenate([blob_to_array(r[1]) for r in rows]))


def pending(store: Store) -> list[LiveInfo]:
    """Live recordings not finished (left by a server that stopped while recording)."""
    with store._read() as conn:  # noqa: SLF001
        if not _exists(conn):
            return []
        rows = conn.execute(
            "SELECT r.id, r.name, r.source, r.joint_names, r.windows, r.started, "
            "(SELECT count(*) FROM live_chunks c WHERE c.live_id = r.id) FROM live_recordings r ORDER BY r.id"
        ).fetchall()
        counts = dict(_sample_counts(conn))
    out = []
    for r in rows:
        w = json.loads(r[4])
        by_index = w.get("samples", []) if isinstance(w, dict) else []
        by_time = w if isinstance(w, list) else []
        out.append(LiveInfo(id=int(r[0]), name=r[1], source=r[2], joint_names=tuple(json.loads(r[3])),
                            sample_windows=[(int(a), int(b)) for a, b in by_index],
                            windows=[(float(a), float(b)) for a, b in by_time],
                            n_samples=counts.get(int(r[0]), 0), started=float(r[5])))
    return out


def _sample_counts(conn: sqlite3.Connection) -> list[tuple[int, int]]:
    """(live id, samples stored) for every live recording (decodes only the time blobs)."""
    totals: dict[int, int] = {}
    for live_id, t in conn.execute("SELECT live_id, t FROM live_chunks"):
        totals[int(live_id)] = totals.get(int(live_id), 0) + int(blob_to_array(t).size)
    return list(totals.items())


def finish(store: Store, live_id: int, recording: Recording | None,
           windows: Sequence[tuple[int, int]] = ()) -> int | None:
    """Store ``recording`` (made from the live samples) with its demonstration ``windows``
    and delete the live rows, in one transaction.

    Parameters
    ----------
    recording : Recording or None
        None stores nothing (a recording with fewer than 2 samples) and only
        deletes the live rows.
    windows : sequence of (int, int)
        ``[start, stop)`` sample indices into ``recording``.

    Returns
    -------
    int or None
        The new recording's id.
    """
    with store.transaction():
        rec_id = None
        if recording is not None:
            rec_id = store.add_recording(recording)
            if windows:
                store.add_demonstrations(rec_id, list(windows))
        abandon(store, live_id)
    return rec_id


def abandon(store: Store, live_id: int) -> None:
    """Delete live recording ``live_id`` and its samples."""
    with _quiet_write(store) as conn:
        conn.execute("DELETE FROM live_chunks WHERE live_id = ?", (int(live_id),))
        conn.execute("DELETE FROM live_recordings WHERE id = ?", (int(live_id),))
