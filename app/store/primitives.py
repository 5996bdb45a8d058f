"""Store methods for primitives (``Primitive.to_json()`` text per run)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from app.store import parse
from app.store.base import StoreBase
from app.store.rows import PrimitiveInfo

if TYPE_CHECKING:  # app.core is imported lazily: the store must open without it
    from app.core.model.primitive import Primitive


class PrimitivesMixin(StoreBase):
    """Primitives: save, get (JSON or decoded), the latest of a run, list."""


    def save_primitive(self, run_id: int | None, primitive: Primitive | str) -> int:
        """Store a primitive (a :class:`Primitive` or its JSON text) for ``run_id``.

        Returns the primitive id. ``run_id`` may be None for an uploaded model.
        """
        if isinstance(primitive, str):
            from app.core.model.primitive import Primitive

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
        return str(self._parse("primitives", lambda r: parse.words(r[0], "json"), row, int(prim_id)))

    def get_primitive(self, prim_id: int) -> Primitive:
        """Return primitive ``prim_id`` (``Primitive.from_json`` of the stored text).

        Raises
        ------
        DamagedRowError
            The stored text does not load (a StoreError naming the row).
        """
        return self._parse("primitives", lambda r: parse.primitive(r[0]), (self.get_primitive_json(prim_id),),
                           int(prim_id))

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
                "SELECT json, id FROM primitives WHERE run_id = ? ORDER BY id DESC LIMIT 1",
                (int(run_id),),
            ).fetchone()
        if row is None:
            return None
        return str(self._parse("primitives", lambda r: parse.words(r[0], "json"), row, row[1]))

    def list_primitives(self) -> list[PrimitiveInfo]:
        """All primitives (not decoded), oldest first."""
        with self._read() as conn:
            rows = self._rows(conn, "primitives", "SELECT id, run_id, method, created, length(json) FROM primitives")
        return list(self._parse_all("primitives", parse.primitive_info, rows))
