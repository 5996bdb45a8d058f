"""Numeric text tables: decoding, data lines and the vectorised table parser (SL, CSV, ball files)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.data.formats.common import FloatArray, RecordingError


def _decode(label: str, data: bytes, *, line0: int = 0, sig: bool = True) -> str:
    """``data`` as text (UTF-8; ``sig``: a leading byte-order mark is dropped).

    ``line0`` lines come before ``data`` in its file (a block of a larger file), for the message.
    """
    try:
        return data.decode("utf-8-sig" if sig else "utf-8")
    except UnicodeDecodeError as exc:
        line = line0 + data[: exc.start].count(b"\n") + 1
        raise RecordingError(f"{label}, line {line}: not a text file (byte 0x{data[exc.start]:02x}); "
                             "expected numbers as text") from None


def _data_lines(text: str) -> tuple[list[int], list[str]]:
    """1-based line numbers and contents of the non-blank, non-comment lines."""
    numbers: list[int] = []
    contents: list[str] = []
    for i, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if s and not s.startswith("#"):
            numbers.append(i)
            contents.append(s)
    return numbers, contents


def _parse_table(
    label: str, text: str, delimiter: str | None, *, numbers: list[int] | None = None,
    contents: list[str] | None = None, columns: Sequence[str] | None = None,
) -> tuple[list[int], FloatArray]:
    """Parse numeric rows; returns (line numbers, array (rows, cols))."""
    if numbers is None or contents is None:
        numbers, contents = _data_lines(text)
    if not contents:
        return numbers, np.empty((0, len(columns) if columns else 0))
    rows = [c.split(delimiter) if delimiter is None else [f.strip() for f in c.split(delimiter)] for c in contents]
    width = len(rows[0]) if columns is None else len(columns)
    lengths = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
    ragged = np.flatnonzero(lengths != width)
    if ragged.size:
        k = int(ragged[0])
        ref = "the header" if columns is not None else f"line {numbers[0]}"
        raise RecordingError(
            f"{label}, line {numbers[k]}: {lengths[k]} columns; expected {width} like {ref} (ragged rows)"
        )
    try:
        arr = np.array(rows, dtype=float)
    except ValueError:
        for k, r in enumerate(rows):
            for c, tok in enumerate(r):
                try:
                    float(tok)
                except ValueError:
                    col = f"column {c + 1}" + (f" ({columns[c]!r})" if columns is not None else "")
                    shown = tok if len(tok) <= 30 else tok[:27] + "..."
                    raise RecordingError(
                        f"{label}, line {numbers[k]}, {col}: {shown!r} is not a number; expected a number"
                    ) from None
        raise  # pragma: no cover - float() and numpy agree on what parses
    return numbers, arr
