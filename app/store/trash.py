"""Undoable deletes: a deleted item's rows are kept in the ``trash`` table.

Every ``delete_*`` of the store copies the rows it removes (the item and what
goes with it: a recording's demonstrations, a run's primitives, set
memberships) into one trash entry in the same transaction.
:meth:`TrashMixin.undo_delete` puts the newest entry back with its old ids
(ids are never reused: AUTOINCREMENT). The dashboard empties the trash when
it starts, so deleted items are kept for the session.
"""

from __future__ import annotations

import base64
import json
import sqlite3
import time
from collections.abc import Sequence
from typing import Any

from app.store import parse
from app.store.base import StoreBase
from app.store.rows import TrashInfo

#: Restore order (parents before children).
_ORDER = ("recordings", "demonstrations", "sets", "set_members", "runs", "primitives", "executions")


def _encode(v: Any) -> Any:
    if isinstance(v, (bytes, memoryview)):
        return {"b64": base64.b64encode(bytes(v)).decode("ascii")}
    return v


def _decode(v: Any) -> Any:
    if isinstance(v, dict) and set(v) == {"b64"}:
        return base64.b64decode(v["b64"])
    return v


class TrashMixin(StoreBase):
    """The trash: snapshot on delete, undo, list, purge."""

    def _to_trash(
        self, conn: sqlite3.Connection, kind: str, label: str,
        selections: Sequence[tuple[str, str, tuple[Any, ...]]],
    ) -> int:
        """Copy the rows ``SELECT * FROM table WHERE where`` of each selection into one trash entry."""
        payload: dict[str, list[dict[str, Any]]] = {}
        for table, where, args in selections:
            cur = conn.execute(f"SELECT * FROM {table} WHERE {where}", args)
            cols = [c[0] for c in cur.description]
            rows = [{c: _encode(v) for c, v in zip(cols, r, strict=True)} for r in cur.fetchall()]
            if rows:
                payload.setdefault(table, []).extend(rows)
        cur = conn.execute(
            "INSERT INTO trash (kind, label, payload, deleted) VALUES (?,?,?,?)",
            (kind, label, json.dumps(payload), time.time()),
        )
        return int(cur.lastrowid or 0)

    def list_trash(self) -> list[TrashInfo]:
        """Deleted items that can be brought back, newest first."""
        return list(self._snapshot(
            ("trash",), lambda conn: self._rows(conn, "trash", "SELECT id, kind, label, deleted FROM trash")[::-1],
            lambda rows: self._parse_all("trash", parse.trash_info, rows)))

    def undo_delete(self, trash_id: int | None = None) -> TrashInfo:
        """Bring back the newest deleted item (or entry ``trash_id``) with its old ids.

        Rows whose parent is gone meanwhile (a set member of a demonstration
        deleted later, a primitive's run) are left out.

        Raises
        ------
        KeyError
            Nothing to undo (or no such entry).
        """
        with self._write() as conn:
            if trash_id is None:
                row = conn.execute(
                    "SELECT id, kind, label, payload, deleted FROM trash ORDER BY id DESC LIMIT 1"
                ).fetchone()
            else:
                row = conn.execute(
                    "SELECT id, kind, label, payload, deleted FROM trash WHERE id = ?", (int(trash_id),)
                ).fetchone()
            if row is None:
                raise KeyError(f"nothing deleted to undo in {self.path}")
            self._parse("trash", parse.trash_info, (row[0], row[1], row[2], row[4]))
            columns = {t: {c[1] for c in conn.execute(f"PRAGMA table_info({t})")} for t in _ORDER}
            payload = self._parse("trash", lambda r: parse.trash_payload(r[3], columns), row)
            for table in _ORDER:
                for r in payload.get(table, []):
                    cols = list(r)
                    marks = ",".join("?" * len(cols))
                    try:
                        conn.execute(
                            f"INSERT INTO {table} ({','.join(cols)}) VALUES ({marks})",
                            [_decode(r[c]) for c in cols],
                        )
                    except sqlite3.IntegrityError:  # its parent is gone (or a name is taken): skip the row
                        if row[1] + "s" == table:  # the item itself does not fit
                            raise ValueError(f"cannot undo the delete of {row[2]}: it conflicts with "
                                             "what is in the store now") from None
            conn.execute("DELETE FROM trash WHERE id = ?", (int(row[0]),))
        return TrashInfo(int(row[0]), row[1], row[2], float(row[4]))

    def purge_trash(self) -> int:
        """Forget every deleted item (they can no longer be undone); returns how many."""
        with self._write() as conn:
            return int(conn.execute("DELETE FROM trash").rowcount)
