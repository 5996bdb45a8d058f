"""Every row the store reads is checked here before it becomes a row type.

A store file can be damaged (a disk, a copy cut short, another program's
write): a REAL column may hold NULL or text, a JSON column text that does not
parse, a ``.npy`` blob a header that lies about its shape. Each parser below
turns one row (a tuple as SQLite returns it) into the row type of
:mod:`app.store.rows`, or raises :class:`BadField` naming the column and what
was expected. The store turns that into a :class:`DamagedRowError` naming the
file, the table and the row; ``lsdp doctor`` runs the same parsers over every
row (:func:`app.store.doctor.examine`), so what the store refuses the doctor names.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.store.rows import FLAGS, DemoInfo, PrimitiveInfo, RecordingInfo, RunInfo, SetInfo, TrashInfo
from app.store.schema import STATUSES, StoreError


class BadField(ValueError):
    """One column of a row holds what it never holds in a sound store.

    Parameters
    ----------
    column : str
        The column's name.
    problem : str
        What it holds and what was expected ("is NULL, expected a number").
    """

    def __init__(self, column: str, problem: str) -> None:
        super().__init__(f"column {column!r} {problem}")
        self.column = column
        self.problem = problem


class DamagedRowError(StoreError):
    """A row of the store file is damaged; the other rows stay usable.

    Attributes
    ----------
    table : str
    row_id : int or None
    column : str
        The first bad column found.
    """

    def __init__(self, message: str, *, table: str, row_id: int | None, column: str) -> None:
        super().__init__(message)
        self.table = table
        self.row_id = row_id
        self.column = column


def damaged_row(path: Any, table: str, row_id: Any, bad: BadField) -> DamagedRowError:
    """The :class:`DamagedRowError` for ``bad`` in row ``row_id`` of ``table`` of the store ``path``."""
    rid = row_id if isinstance(row_id, int) else None
    label = f"{table} row {rid}" if rid is not None else f"a {table} row"
    return DamagedRowError(
        f"{path}: {label} is damaged: {bad}; the rest of the store is usable "
        f"(`lsdp doctor --store {path}` lists every damaged row)",
        table=table, row_id=rid, column=bad.column)


# --------------------------------------------------------------------------- fields


def _show(v: Any) -> str:
    if v is None:
        return "NULL"
    if isinstance(v, bytes):
        return f"a blob of {len(v)} bytes"
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def integer(v: Any, column: str, *, nullable: bool = False, minimum: int | None = None) -> int | None:
    """An INTEGER column (Python int; NULL only when ``nullable``)."""
    if v is None and nullable:
        return None
    if not isinstance(v, int) or isinstance(v, bool):
        raise BadField(column, f"is {_show(v)}, expected an integer")
    if minimum is not None and v < minimum:
        raise BadField(column, f"is {v}, expected an integer >= {minimum}")
    return v


def whole(v: Any, column: str, *, minimum: int | None = None) -> int:
    """A non-NULL INTEGER column."""
    out = integer(v, column, minimum=minimum)
    assert out is not None
    return out


def real(v: Any, column: str, *, nullable: bool = False, minimum: float | None = None,
         positive: bool = False) -> float | None:
    """A REAL column: a finite number (NULL only when ``nullable``)."""
    if v is None and nullable:
        return None
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise BadField(column, f"is {_show(v)}, expected a finite number")
    if (minimum is not None and v < minimum) or (positive and v <= 0):
        raise BadField(column, f"is {v!r}, expected a number {'> 0' if positive else f'>= {minimum}'}")
    return float(v)


def number(v: Any, column: str, **kw: Any) -> float:
    """A non-NULL REAL column."""
    out = real(v, column, **kw)
    assert out is not None
    return out


def text(v: Any, column: str, *, nullable: bool = False) -> str | None:
    """A TEXT column (NULL only when ``nullable``)."""
    if v is None and nullable:
        return None
    if not isinstance(v, str):
        raise BadField(column, f"is {_show(v)}, expected text")
    return v


def words(v: Any, column: str) -> str:
    """A non-NULL TEXT column."""
    out = text(v, column)
    assert out is not None
    return out


def json_of(v: Any, column: str, kind: type, *, items: type | None = None) -> Any:
    """A JSON column holding a ``kind`` (list or dict), with list ``items`` of one type."""
    if not isinstance(v, str):
        raise BadField(column, f"is {_show(v)}, expected JSON text")
    try:
        out = json.loads(v)
    except (ValueError, RecursionError) as exc:
        raise BadField(column, f"is not valid JSON ({str(exc)[:60]})") from None
    if not isinstance(out, kind):
        raise BadField(column, f"holds {type(out).__name__} JSON, expected a {kind.__name__}")
    if items is not None and not all(isinstance(x, items) and not isinstance(x, bool) for x in out):
        raise BadField(column, f"holds a list with an item that is not {items.__name__}")
    return out


def array(v: Any, column: str) -> NDArray[Any]:
    """A ``.npy`` blob column, read only after its header's dtype and shape agree
    with the bytes there are (a damaged header never allocates what it claims)."""
    if not isinstance(v, bytes):
        raise BadField(column, f"is {_show(v)}, expected .npy bytes")
    fp = io.BytesIO(v)
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            raise ValueError(f"npy version {version}")
        if dtype.hasobject or dtype.kind not in "biuf":
            raise ValueError(f"dtype {dtype}")
        count = math.prod(shape)
        if count * dtype.itemsize != len(v) - fp.tell():
            raise ValueError(f"shape {shape} of {dtype} does not match {len(v) - fp.tell()} data bytes")
        out = np.frombuffer(v, dtype=dtype, count=count, offset=fp.tell())
        return out.reshape(shape, order="F" if fortran else "C").copy()
    except Exception as exc:  # numpy's header parser raises anything (ValueError, TokenError, SyntaxError, ...)
        raise BadField(column, f"is not a readable .npy array ({type(exc).__name__}: {str(exc)[:80]})") from None


# --------------------------------------------------------------------------- rows


def recording_info(r: Sequence[Any]) -> RecordingInfo:
    """Columns: id, name, source, n_samples, n_joints, sample_rate, joint_names, notes,
    balls IS NOT NULL, created, count of demonstrations."""
    n_samples = whole(r[3], "n_samples", minimum=0)
    n_joints = whole(r[4], "n_joints", minimum=0)
    rate = number(r[5], "sample_rate", positive=True)
    names = json_of(r[6], "joint_names", list, items=str)
    if len(names) != n_joints:
        raise BadField("joint_names", f"names {len(names)} joints, expected n_joints = {n_joints}")
    return RecordingInfo(
        id=whole(r[0], "id"), name=words(r[1], "name"), source=words(r[2], "source"),
        n_samples=n_samples, n_joints=n_joints, sample_rate=rate,
        duration=(n_samples - 1) / rate, joint_names=tuple(names),
        notes=tuple(json_of(r[7], "notes", list, items=str)), has_balls=bool(r[8]),
        n_demonstrations=int(r[10]), created=number(r[9], "created"))


def recording_arrays(r: Sequence[Any]) -> dict[str, Any]:
    """Columns: name, source, sample_rate, joint_names, t, q, balls, notes → Recording's fields."""
    t = array(r[4], "t")
    q = array(r[5], "q")
    names = json_of(r[3], "joint_names", list, items=str)
    if t.ndim != 1 or t.dtype.kind != "f":
        raise BadField("t", f"holds a {t.dtype} array of shape {t.shape}, expected (N,) floats")
    if q.ndim != 2 or q.shape != (t.shape[0], len(names)):
        raise BadField("q", f"holds an array of shape {q.shape}, expected ({t.shape[0]}, {len(names)}) "
                            "(t's samples × joint names)")
    balls = None if r[6] is None else array(r[6], "balls")
    if balls is not None and (balls.ndim != 2 or balls.shape[1] != 4):
        raise BadField("balls", f"holds an array of shape {balls.shape}, expected (M, 4)")
    return dict(t=t, q=q, joint_names=tuple(names), sample_rate=number(r[2], "sample_rate", positive=True),
                source=words(r[1], "source"), name=words(r[0], "name"),
                notes=tuple(json_of(r[7], "notes", list, items=str)), balls=balls)


def _window(start: Any, stop: Any, n_samples: Any) -> tuple[int, int]:
    a, b = whole(start, "start", minimum=0), whole(stop, "stop")
    n = whole(n_samples, "recording n_samples", minimum=0)
    if not a < b <= n:
        raise BadField("stop", f"window [{a}, {b}) does not fit its recording's {n} samples")
    return a, b


def demo_info(r: Sequence[Any]) -> DemoInfo:
    """Columns: id, recording_id, start, stop, name, created, recording sample_rate, flag, note,
    recording name, recording n_samples."""
    start, stop = _window(r[2], r[3], r[10])
    flag = text(r[7], "flag", nullable=True)
    if flag is not None and flag not in FLAGS:
        raise BadField("flag", f"is {flag!r}, expected one of {FLAGS} or NULL")
    return DemoInfo(
        id=whole(r[0], "id"), recording_id=whole(r[1], "recording_id"), start=start, stop=stop,
        name=words(r[4], "name"), n_samples=stop - start,
        duration=(stop - start) / number(r[6], "recording sample_rate", positive=True),
        created=number(r[5], "created"), flag=flag, note=words(r[8], "note"),
        recording_name=words(r[9], "recording name"), recording_samples=int(r[10]))


def demo_window(r: Sequence[Any]) -> tuple[int, int]:
    """Columns: recording_id, start, stop, the recording's sample count → (start, stop)."""
    return _window(r[1], r[2], r[3])


def run_info(r: Sequence[Any]) -> RunInfo:
    """Columns of :attr:`app.store.runs.RunsMixin._RUN_SQL`."""
    status = words(r[6], "status")
    if status not in STATUSES:
        raise BadField("status", f"is {status!r}, expected one of {STATUSES}")
    return RunInfo(
        id=whole(r[0], "id"),
        method=words(r[1], "method"),
        lambda1=number(r[2], "lambda1", minimum=0.0),
        lambda2=number(r[3], "lambda2", minimum=0.0),
        demo_ids=tuple(json_of(r[4], "demo_ids", list, items=int)),
        options=json_of(r[5], "options", dict),
        status=status,
        progress=number(r[7], "progress"),
        history=json_of(r[8], "history", list),
        timings=json_of(r[9], "timings", dict),
        error=text(r[10], "error", nullable=True),
        created=number(r[11], "created"),
        started=real(r[12], "started", nullable=True),
        finished=real(r[13], "finished", nullable=True),
        primitive_id=integer(r[14], "primitive id", nullable=True),
        name=words(r[15], "name"),
        note=words(r[16], "note"),
        pinned=bool(whole(r[17], "pinned")),
        metrics=json_of(r[18], "metrics", dict) if r[18] else {},
    )


def primitive_info(r: Sequence[Any]) -> PrimitiveInfo:
    """Columns: id, run_id, method, created, length(json)."""
    return PrimitiveInfo(id=whole(r[0], "id"), run_id=integer(r[1], "run_id", nullable=True),
                         method=words(r[2], "method"), created=number(r[3], "created"),
                         size=whole(r[4], "json", minimum=0) if r[4] is not None else 0)


def primitive(v: Any) -> Any:
    """A primitive's ``json`` column as the :class:`~app.core.Primitive` it holds."""
    from app.core import Primitive  # (lazily: the store opens without app.core)

    try:
        return Primitive.from_json(words(v, "json"))
    except BadField:
        raise
    except ValueError as exc:  # PrimitiveError
        raise BadField("json", f"does not load as a primitive ({str(exc)[:160]})") from None


def set_info(r: Sequence[Any], members: tuple[int, ...]) -> SetInfo:
    """Columns: id, name, note, created (members from set_members)."""
    return SetInfo(whole(r[0], "id"), words(r[1], "name"), words(r[2], "note"), members,
                   number(r[3], "created"))


def set_member(r: Sequence[Any]) -> tuple[int, int]:
    """Columns: set_id, demo_id."""
    return whole(r[0], "set_id"), whole(r[1], "demo_id")


def trash_info(r: Sequence[Any]) -> TrashInfo:
    """Columns: id, kind, label, deleted."""
    return TrashInfo(whole(r[0], "id"), words(r[1], "kind"), words(r[2], "label"), number(r[3], "deleted"))


def trash_payload(v: Any, columns: dict[str, set[str]]) -> dict[str, list[dict[str, Any]]]:
    """A trash entry's ``payload``: ``{table: [row, ...]}`` with only the store's tables and columns."""
    payload = json_of(v, "payload", dict)
    for table, rows in payload.items():
        if table not in columns or not isinstance(rows, list):
            raise BadField("payload", f"names {_show(table)}, expected a table of the store with a list of rows")
        for row in rows:
            if not isinstance(row, dict) or not set(row) <= columns[table]:
                raise BadField("payload", f"holds a {table} row with columns that table does not have")
            for v in row.values():
                if isinstance(v, dict) and not (set(v) == {"b64"} and isinstance(v["b64"], str)
                                                and _is_base64(v["b64"])):
                    raise BadField("payload", f"holds a {table} value that is neither a plain value nor a blob")
                if isinstance(v, list):
                    raise BadField("payload", f"holds a {table} value that is a list")
    return payload


def _is_base64(s: str) -> bool:
    import base64
    import binascii

    try:
        base64.b64decode(s, validate=True)
    except (binascii.Error, ValueError):
        return False
    return True
