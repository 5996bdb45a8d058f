"""Ball observations (time [s], x, y, z [m]) from the vision system: files and uploads."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from app.data.formats.common import FloatArray, RecordingError, _fmt_value, _read_file
from app.data.formats.text import _decode, _parse_table


def read_balls(path: str | os.PathLike[str]) -> FloatArray:
    """Read ball observations (time [s], x, y, z [m]) from a whitespace text file.

    Parameters
    ----------
    path : str or path-like
        A ``ball_*.txt`` file: four columns, one observation a row.

    Returns
    -------
    ndarray, shape (M, 4)
        Rows in file order with exact duplicate rows dropped (the vision
        buffer pads files with copies of its first row). Time may repeat and
        have gaps (drop-outs); it must not decrease.

    Raises
    ------
    RecordingError
        Bad content (naming file and line), or time going backwards.
    """
    label = str(path)
    return _parse_balls(label, _read_file(label, Path(path), "a ball file"))


def read_balls_bytes(name: str, data: bytes) -> FloatArray:
    """Read ball observations from memory (a browser upload), like :func:`read_balls`.

    Parameters
    ----------
    name : str
        The uploaded file's name, used in error messages.
    data : bytes
        The file content: whitespace-separated text, four columns
        (time [s], x, y, z [m]), one observation a row.

    Returns
    -------
    ndarray, shape (M, 4)

    Raises
    ------
    RecordingError
        As for :func:`read_balls`.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise RecordingError(f"{name}: expected the file content as bytes, got {type(data).__name__}")
    return _parse_balls(name, bytes(data))


def _parse_balls(label: str, data: bytes) -> FloatArray:
    """Ball observations (M, 4) from a text file's bytes; exact duplicate rows dropped."""
    lines, arr = _parse_table(label, _decode(label, data), None)
    if arr.shape[0] < 1:
        raise RecordingError(f"{label}: no ball observations; expected one row a line: time [s], x, y, z [m]")
    if arr.shape[1] != 4:
        raise RecordingError(
            f"{label}, line {lines[0]}: expected 4 columns (time, x, y, z), found {arr.shape[1]}"
        )
    # the vision buffer is padded with copies of an earlier row: drop exact duplicates
    _, first = np.unique(arr, axis=0, return_index=True)
    keep = np.sort(first)
    lines = [lines[i] for i in keep]
    arr = arr[keep]
    _check_balls(label, arr, lines)
    return arr


def _check_balls(label: str, arr: FloatArray, lines: list[int] | None) -> None:
    """Finite values and non-decreasing time in ball observations (M, 4).

    ``lines`` are the file's line numbers of the rows (None: an array's rows).
    """

    def where(r: int) -> str:
        return f"line {lines[r]}" if lines is not None else f"array 'balls', row {r}"

    bad = ~np.isfinite(arr)
    if bad.any():
        r, c = (int(x[0]) for x in np.nonzero(bad))
        raise RecordingError(f"{label}, {where(r)}, column {c + 1}: {_fmt_value(arr[r, c])}; "
                             "expected a finite number")
    back = np.flatnonzero(np.diff(arr[:, 0]) < 0)
    if back.size:
        k = int(back[0]) + 1
        raise RecordingError(
            f"{label}, {where(k)}: time goes backwards ({arr[k, 0]:g} s after {arr[k - 1, 0]:g} s); "
            "expected non-decreasing time stamps"
        )
