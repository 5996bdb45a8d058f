"""SL text dumps: whitespace-separated rows of time, then one column per joint."""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from app.data.formats.common import FloatArray, RecordingError
from app.data.formats.text import _data_lines, _decode, _parse_table
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


def _read_sl(label: str, data: bytes) -> tuple[FloatArray, FloatArray, Sequence[int]]:
    fast = _parse_fast(data)
    if fast is not None and fast[0].shape[1] >= 2:
        arr, numbers = fast
        return (*_split_time(arr), numbers)
    text = _decode(label, data)
    numbers, contents = _data_lines(text)
    if not contents:
        raise RecordingError(f"{label}: empty file; expected one sample a line (time, then one column per joint)")
    if "," in contents[0]:
        raise RecordingError(f"{label}, line {numbers[0]}: commas in an SL text dump; "
                             "expected whitespace-separated columns (or a .csv file with a header)")
    numbers, arr = _parse_table(label, text, None, numbers=numbers, contents=contents)
    if arr.shape[1] < 2:
        raise RecordingError(f"{label}, line {numbers[0]}: {arr.shape[1]} column; "
                             "expected a time column and at least one joint column")
    return (*_split_time(arr), numbers)


def _split_time(arr: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The time column (N,) and the joint columns (N, c − 1) of a parsed table (N, c), both C-contiguous.

    The joint columns are moved to the front of ``arr``'s own buffer, in place
    (``arr`` is consumed): no second copy of the table is ever made, which
    saves its size in memory and the time to touch it. Blocks grow with the
    rows already moved so that a block never overlaps its own destination
    (numpy would buffer an overlapping copy).
    """
    arr = np.ascontiguousarray(arr, dtype=float)
    n, c = arr.shape
    t = arr[:, 0].copy()
    m = c - 1
    flat = arr.reshape(-1)
    r0 = 0
    while r0 < n:
        r1 = min(n, r0 + max(1, (r0 + 1) // max(m, 1)))
        flat[r0 * m : r1 * m].reshape(r1 - r0, m)[...] = arr[r0:r1, 1:]
        r0 = r1
    return t, flat[: n * m].reshape(n, m)


def _parse_fast(data: bytes) -> tuple[FloatArray, Sequence[int]] | None:
    """A well-formed ASCII dump through numpy's C parser (``np.loadtxt``), without Python loops.

    Returns (array (rows, cols), the 1-based line number of each row, computed
    only when asked for: by an error message), or None when numpy cannot
    read it (ragged rows, words, commas, non-ASCII bytes, nothing at all): the
    general parser then reads the file and names the line at fault.
    """
    if not data or not data.isascii():
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            arr = np.loadtxt(io.BytesIO(data), dtype=float, comments="#", ndmin=2)
    except ValueError:
        return None
    if arr.size == 0:
        return None
    return arr, _LineNumbers(data, arr.shape[0])


def read_sl_file(path: str | os.PathLike[str]) -> tuple[FloatArray, FloatArray, Sequence[int]] | None:
    """An SL dump read straight from its file by numpy's C parser (the file is never held as text).

    Returns (t (N,), q (N, n), line numbers found on first use), or None when
    numpy cannot read it (then the general parser reads it and names the line
    at fault).
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            arr = np.loadtxt(path, dtype=float, comments="#", ndmin=2, encoding="ascii")
    except (ValueError, UnicodeError, OSError):
        return None
    if arr.size == 0 or arr.shape[1] < 2:
        return None
    n = arr.shape[0]
    t, q = _split_time(arr)
    return t, q, _LineNumbers(lambda: Path(path).read_bytes(), n)


class _LineNumbers(Sequence[int]):
    """1-based line numbers of the data rows of a text file, found on first use (an error message)."""

    def __init__(self, data: bytes | Callable[[], bytes], n_rows: int) -> None:
        self._data = data
        self._n = n_rows
        self._numbers: list[int] | None = None

    def _get(self) -> list[int]:
        if self._numbers is None:
            data = self._data() if callable(self._data) else self._data
            self._numbers = _data_lines(data.decode("ascii"))[0]
        return self._numbers

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, k):  # type: ignore[no-untyped-def, override]
        return self._get()[k]


def write_sl(path: str | os.PathLike[str], item: Recording | Demonstration) -> Path:
    """Write an SL-style whitespace text dump: time, then one column per joint.

    Every value is printed like the lab's dumps, ``%.4e`` (five significant
    digits), tab-separated; joint names are not stored.
    """
    p = Path(path)
    data = np.column_stack([np.asarray(item.t, dtype=float), np.asarray(item.q, dtype=float)])
    with atomic_writer(p, "w", encoding="ascii") as fh:  # temp file, fsync, rename
        np.savetxt(fh, data, delimiter="\t", fmt="%.4e")
    return p
