"""Curation of demonstrations: trim a window, flag keep / reject with a note,
and named sets of demonstrations chosen from any recordings."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from app.store import parse
from app.store.base import StoreBase
from app.store.rows import FLAGS, SetInfo

#: Fewest samples a trimmed window keeps.
MIN_WINDOW = 3


class CurationMixin(StoreBase):
    """Trim, flag, sets."""

    # -- trim / flag ------------------------------------------------------------
    def trim_demonstration(self, demo_id: int, start: int, stop: int) -> None:
        """Move demonstration ``demo_id``'s window to samples ``[start, stop)`` of
        its recording (the recording is never changed).

        Raises
        ------
        ValueError
            ``start``/``stop`` outside the recording or fewer than
            :data:`MIN_WINDOW` samples (nothing is written).
        KeyError
            No such demonstration.
        """
        start, stop = int(start), int(stop)
        with self._write() as conn:
            row = conn.execute(
                "SELECT r.n_samples, r.id FROM demonstrations d JOIN recordings r ON r.id = d.recording_id "
                "WHERE d.id = ?", (int(demo_id),),
            ).fetchone()
            if row is None:
                raise KeyError(f"no demonstration with id {demo_id} in {self.path}")
            n = self._parse("recordings", lambda r: parse.whole(r[0], "n_samples", minimum=0), row, row[1])
            if not (0 <= start and stop <= n and stop - start >= MIN_WINDOW):
                raise ValueError(
                    f"demonstration {demo_id}: window [{start}, {stop}) must lie within the recording's "
                    f"{n} samples and keep at least {MIN_WINDOW} samples"
                )
            conn.execute("UPDATE demonstrations SET start = ?, stop = ? WHERE id = ?", (start, stop, int(demo_id)))

    def flag_demonstration(self, demo_id: int, flag: str | None, note: str | None = None) -> None:
        """Flag demonstration ``demo_id`` ``"keep"``/``"reject"`` (None clears);
        ``note`` (when given) replaces its note."""
        if flag is not None and flag not in FLAGS:
            raise ValueError(f"demonstration {demo_id}: flag must be one of {FLAGS} or None, got {flag!r}")
        with self._write() as conn:
            if note is None:
                cur = conn.execute("UPDATE demonstrations SET flag = ? WHERE id = ?", (flag, int(demo_id)))
            else:
                cur = conn.execute(
                    "UPDATE demonstrations SET flag = ?, note = ? WHERE id = ?", (flag, str(note), int(demo_id))
                )
            if cur.rowcount == 0:
                raise KeyError(f"no demonstration with id {demo_id} in {self.path}")

    def note_demonstration(self, demo_id: int, note: str) -> None:
        """Set demonstration ``demo_id``'s note (its flag stays)."""
        with self._write() as conn:
            cur = conn.execute("UPDATE demonstrations SET note = ? WHERE id = ?", (str(note), int(demo_id)))
            if cur.rowcount == 0:
                raise KeyError(f"no demonstration with id {demo_id} in {self.path}")

    # -- sets -------------------------------------------------------------------
    def create_set(self, name: str, demo_ids: Sequence[int] = (), note: str = "") -> int:
        """Create a named set of demonstrations (any recordings) and return its id.

        Raises
        ------
        ValueError
            Blank or taken name, or unknown demonstration ids.
        """
        name = str(name).strip()
        if not name:
            raise ValueError("set: name must not be empty")
        with self._write() as conn:
            if conn.execute("SELECT 1 FROM sets WHERE name = ?", (name,)).fetchone():
                raise ValueError(f"set: a set named {name!r} exists already")
            cur = conn.execute("INSERT INTO sets (name, note, created) VALUES (?,?,?)", (name, str(note), time.time()))
            set_id = int(cur.lastrowid or 0)
            self._write_members(conn, set_id, demo_ids)
            return set_id

    def _write_members(self, conn: object, set_id: int, demo_ids: Sequence[int]) -> None:
        ids = list(dict.fromkeys(int(i) for i in demo_ids))
        if ids:
            marks = ",".join("?" * len(ids))
            found = {int(r[0]) for r in conn.execute(  # type: ignore[attr-defined]
                f"SELECT id FROM demonstrations WHERE id IN ({marks})", ids)}
            missing = [i for i in ids if i not in found]
            if missing:
                raise ValueError(f"set {set_id}: no demonstration with id(s) {missing} in {self.path}")
        conn.execute("DELETE FROM set_members WHERE set_id = ?", (set_id,))  # type: ignore[attr-defined]
        conn.executemany(  # type: ignore[attr-defined]
            "INSERT INTO set_members (set_id, demo_id, position) VALUES (?,?,?)",
            [(set_id, d, k) for k, d in enumerate(ids)],
        )

    def set_members(self, set_id: int, demo_ids: Sequence[int]) -> None:
        """Replace the members of set ``set_id`` (in this order)."""
        with self._write() as conn:
            if conn.execute("SELECT 1 FROM sets WHERE id = ?", (int(set_id),)).fetchone() is None:
                raise KeyError(f"no set with id {set_id} in {self.path}")
            self._write_members(conn, int(set_id), demo_ids)

    def rename_set(self, set_id: int, name: str) -> None:
        """Rename set ``set_id`` (names are unique)."""
        name = str(name).strip()
        if not name:
            raise ValueError(f"set {set_id}: name must not be empty")
        with self._write() as conn:
            other = conn.execute("SELECT id FROM sets WHERE name = ?", (name,)).fetchone()
            if other is not None and int(other[0]) != int(set_id):
                raise ValueError(f"set: a set named {name!r} exists already")
            cur = conn.execute("UPDATE sets SET name = ? WHERE id = ?", (name, int(set_id)))
            if cur.rowcount == 0:
                raise KeyError(f"no set with id {set_id} in {self.path}")

    def list_sets(self) -> list[SetInfo]:
        """All sets, oldest first, with their members in order."""
        def fetch(conn: Any) -> tuple[list[Any], list[Any]]:
            return (self._rows(conn, "sets", "SELECT id, name, note, created FROM sets"),
                    conn.execute("SELECT set_id, demo_id FROM set_members ORDER BY set_id, position").fetchall())

        def build(rows: tuple[list[Any], list[Any]]) -> tuple[SetInfo, ...]:
            sets, members = rows
            by_set: dict[int, list[int]] = {}
            for sid, did in self._parse_all("set_members", parse.set_member, members):
                by_set.setdefault(sid, []).append(did)
            return self._parse_all("sets", lambda r: parse.set_info(r, tuple(by_set.get(r[0], ()))), sets)

        return list(self._snapshot(("sets",), fetch, build))

    def get_set(self, set_id: int) -> SetInfo:
        """Set ``set_id``."""
        for s in self.list_sets():
            if s.id == int(set_id):
                return s
        raise KeyError(f"no set with id {set_id} in {self.path}")

    def set_demo_ids(self, set_id: int, *, include_rejected: bool = False) -> list[int]:
        """The demonstrations of set ``set_id`` a training uses: its members in
        order, without the rejected ones unless ``include_rejected``."""
        ids = list(self.get_set(set_id).demo_ids)
        if include_rejected or not ids:
            return ids
        with self._read() as conn:
            marks = ",".join("?" * len(ids))
            rejected = {int(r[0]) for r in conn.execute(
                f"SELECT id FROM demonstrations WHERE flag = 'reject' AND id IN ({marks})", ids)}
        return [i for i in ids if i not in rejected]

    def delete_set(self, set_id: int) -> None:
        """Delete set ``set_id`` (its demonstrations stay); undoable."""
        with self._write() as conn:
            row = conn.execute("SELECT name FROM sets WHERE id = ?", (int(set_id),)).fetchone()
            if row is None:
                raise KeyError(f"no set with id {set_id} in {self.path}")
            self._to_trash(conn, "set", f"set {set_id} {row[0]!r}", [  # type: ignore[attr-defined]
                ("sets", "id = ?", (int(set_id),)),
                ("set_members", "set_id = ?", (int(set_id),)),
            ])
            conn.execute("DELETE FROM sets WHERE id = ?", (int(set_id),))
