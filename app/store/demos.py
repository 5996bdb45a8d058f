"""Store methods for demonstrations (windows ``[start, stop)`` into recordings)."""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from app.data.recording import Demonstration
from app.store import parse
from app.store.base import StoreBase
from app.store.rows import DemoInfo


class DemosMixin(StoreBase):
    """Demonstrations: add, replace (accept a segmentation), rename, delete, list, get."""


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
        n_samples, rec_name = self._parse("recordings", lambda r: (parse.whole(r[0], "n_samples", minimum=0),
                                                                   parse.words(r[1], "name")), row, int(rec_id))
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
        """Delete demonstration ``demo_id`` (its recording stays); undoable
        (:meth:`~app.store.trash.TrashMixin.undo_delete`)."""
        with self._write() as conn:
            row = conn.execute("SELECT name FROM demonstrations WHERE id = ?", (int(demo_id),)).fetchone()
            if row is None:
                raise KeyError(f"no demonstration with id {demo_id} in {self.path}")
            self._to_trash(conn, "demonstration", f"demonstration {demo_id} {row[0]!r}", [
                ("demonstrations", "id = ?", (int(demo_id),)),
                ("set_members", "demo_id = ?", (int(demo_id),)),
            ])
            conn.execute("DELETE FROM demonstrations WHERE id = ?", (int(demo_id),))

    def list_demonstrations(self, rec_id: int | None = None) -> list[DemoInfo]:
        """Demonstrations of recording ``rec_id`` (all when None), by id."""
        sql = (
            "SELECT d.id, d.recording_id, d.start, d.stop, d.name, d.created, r.sample_rate, "
            "d.flag, d.note, r.name, r.n_samples "
            "FROM demonstrations d JOIN recordings r ON r.id = d.recording_id"
        )
        where, args = ("", ()) if rec_id is None else ("d.recording_id = ?", (int(rec_id),))
        return list(self._snapshot(
            ("demonstrations", rec_id if rec_id is None else int(rec_id)),
            lambda conn: self._rows(conn, "demonstrations", sql, alias="d", where=where, args=args),
            lambda rows: self._parse_all("demonstrations", parse.demo_info, rows)))

    def get_demonstration(self, demo_id: int) -> Demonstration:
        """Return demonstration ``demo_id``: its window of the recording, t shifted to 0."""
        with self._read() as conn:
            row = conn.execute(
                "SELECT d.recording_id, d.start, d.stop, r.name, r.source, r.sample_rate, r.joint_names, "
                "r.t, r.q, r.balls, r.notes "
                "FROM demonstrations d JOIN recordings r ON r.id = d.recording_id "
                "WHERE d.id = ?",
                (int(demo_id),),
            ).fetchone()
        if row is None:
            raise KeyError(f"no demonstration with id {demo_id} in {self.path}")
        rec_id = row[0]
        rec = self._parse("recordings", lambda r: parse.recording_arrays(r[3:11]), row, rec_id)
        start, stop = self._parse("demonstrations", lambda r: parse.demo_window(r[:3] + (len(rec["t"]),)),
                                  row, int(demo_id))
        t, q = rec["t"][start:stop], rec["q"][start:stop]
        return Demonstration(
            t=np.ascontiguousarray(t - t[0]),
            q=np.ascontiguousarray(q),
            joint_names=rec["joint_names"],
            start=int(start),
            stop=int(stop),
            recording_id=int(rec_id),
            source=rec["source"],
        )

