"""Store methods for recordings (arrays as ``.npy`` blobs, balls, names)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.data.recording import Recording
from app.store import parse
from app.store.base import StoreBase
from app.store.blobs import _balls_blob, _dumps, array_to_blob
from app.store.rows import RecordingInfo


#: A recording's summary (no arrays): the columns of :func:`app.store.parse.recording_info`.
RECORDING_INFO_SQL = (
    "SELECT r.id, r.name, r.source, r.n_samples, r.n_joints, r.sample_rate, "
    "r.joint_names, r.notes, r.balls IS NOT NULL, r.created, "
    "(SELECT count(*) FROM demonstrations d WHERE d.recording_id = r.id) FROM recordings r"
)


class RecordingsMixin(StoreBase):
    """Recordings: add, get, list, rename, balls, delete."""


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
        return Recording(**self._parse("recordings", parse.recording_arrays, row, int(rec_id)))

    def list_recordings(self) -> list[RecordingInfo]:
        """All recordings, oldest first (no arrays are decoded)."""
        return list(self._snapshot(("recordings",), lambda conn: self._rows(
            conn, "recordings", RECORDING_INFO_SQL, alias="r"),
            lambda rows: self._parse_all("recordings", parse.recording_info, rows)))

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
            notes = self._parse("recordings", lambda r: parse.json_of(r[0], "notes", list), row, int(rec_id))
            notes += [str(note)] if note else []
            conn.execute("UPDATE recordings SET balls = ?, notes = ? WHERE id = ?",
                         (blob, _dumps(notes), int(rec_id)))

    def delete_recording(self, rec_id: int) -> None:
        """Delete recording ``rec_id`` and its demonstrations (runs stay); undoable
        (:meth:`~app.store.trash.TrashMixin.undo_delete`)."""
        rid = int(rec_id)
        with self._write() as conn:
            row = conn.execute("SELECT name FROM recordings WHERE id = ?", (rid,)).fetchone()
            if row is None:
                raise KeyError(f"no recording with id {rec_id} in {self.path}")
            demos = "demo_id IN (SELECT id FROM demonstrations WHERE recording_id = ?)"
            self._to_trash(conn, "recording", f"recording {rid} {row[0]!r}", [
                ("recordings", "id = ?", (rid,)),
                ("demonstrations", "recording_id = ?", (rid,)),
                ("set_members", demos, (rid,)),
                ("executions", "recording_id = ?", (rid,)),
            ])
            conn.execute("DELETE FROM recordings WHERE id = ?", (rid,))

