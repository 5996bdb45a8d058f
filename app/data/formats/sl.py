"""SL text dumps: whitespace-separated rows of time, then one column per joint."""

from __future__ import annotations

import io
import operator
import os
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from app.data.formats.common import FloatArray, RecordingError
from app.data.formats.text import _data_lines, _decode, _parse_table
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


#: bytes per block of the block-wise parser (cut after a line end): small enough that the general
#: parser's Python objects for one block stay small, large enough that numpy's C parser runs at speed
_BLOCK = 1 << 20
#: ASCII line breaks that str.splitlines knows besides \n and \r
_OTHER_BREAKS = (b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e")


def _read_sl(label: str, data: bytes, *, block: int = _BLOCK) -> tuple[FloatArray, FloatArray, Sequence[int]]:
    """An SL dump from its bytes; returns (t (N,), q (N, n), line numbers found on first use).

    A well-formed file goes through numpy's C parser at once. Any other is read block by block:
    each block of about ``block`` bytes (whole lines) goes through numpy's C parser; a block it
    cannot read (a word, a comma, a ragged row, non-ASCII text) goes through the general parser,
    which reads it or names the line and field at fault with the file's line numbers. The rows
    go straight into one preallocated table (no list of pieces, no concatenation), so memory
    stays at the file plus the table whatever is in it (the general parser's objects exist for one
    block at a time), and an error at the end of a large file costs about two reads of it.
    """
    if len(data) > block:  # the common case first: the whole file through numpy's C parser at once
        whole = _fast_block(data)
        if whole is not None and whole.shape[0] and whole.shape[1] >= 2:
            return (*_split_time(whole), _LineNumbers(data, whole.shape[0]))
    width: int | None = None
    out: FloatArray | None = None
    rows = 0
    line0 = 0  # lines before the current block
    first: tuple[int, str] | None = None  # (line number, text) of the first data line, once needed
    first_block: tuple[int, bytes] | None = None  # (line0, block) of the block it is in
    for i, blk in enumerate(_blocks(data, block)):
        arr = _fast_block(blk)
        if arr is None or (arr.shape[0] and width is not None and arr.shape[1] != width):
            if first is None and first_block is not None:
                first = _first_line(*first_block)
            arr, first = _general_block(label, blk, line0, first, sig=i == 0)
        if arr.shape[0]:
            if out is None:
                width = arr.shape[1]
                first_block = (line0, blk) if first is None else first_block
                out = np.empty((data.count(b"\n") + 1, width))  # rows at most; pages untouched stay free
            out[rows : rows + arr.shape[0]] = arr
            rows += arr.shape[0]
        line0 += _n_lines(blk)
    if out is None or width is None:
        raise RecordingError(f"{label}: empty file; expected one sample a line (time, then one column per joint)")
    if width < 2:
        number = first[0] if first is not None else _first_line(*first_block)[0]  # type: ignore[misc]
        raise RecordingError(f"{label}, line {number}: {width} column; "
                             "expected a time column and at least one joint column")
    return (*_split_time(out[:rows]), _LineNumbers(data, rows))


def _blocks(data: bytes, size: int) -> Iterator[bytes]:
    """``data`` in pieces of about ``size`` bytes, each ending after a b"\\n" (but perhaps the last)."""
    pos, n = 0, len(data)
    while pos < n:
        end = data.find(b"\n", min(n, pos + size) - 1)
        end = n if end < 0 else end + 1
        yield data[pos:end]
        pos = end


def _file_blocks(path: Path, size: int) -> Iterator[bytes]:
    """The bytes of a regular file in pieces as :func:`_blocks` cuts them, never the whole file at once."""
    rest = b""
    with path.open("rb") as fh:
        while chunk := fh.read(size):
            buf = rest + chunk
            cut = buf.rfind(b"\n") + 1
            if cut:
                yield buf[:cut]
            rest = buf[cut:]
    if rest:
        yield rest


def _n_lines(blk: bytes) -> int:
    """Lines in a block as ``str.splitlines`` counts them (so that line numbers match the general parser)."""
    if blk.isascii() and not any(c in blk for c in _OTHER_BREAKS):  # `in` is a memchr, a regex is not
        breaks = blk.count(b"\n")
        if b"\r" in blk:
            breaks += blk.count(b"\r") - blk.count(b"\r\n")
        return breaks + (0 if blk.endswith((b"\n", b"\r")) else 1)
    return len(blk.decode("utf-8", errors="replace").splitlines())


def _fast_block(blk: bytes) -> FloatArray | None:
    """A block of well-formed ASCII rows through numpy's C parser; None when it cannot read it."""
    if not blk.isascii():
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": a block of comments
            arr = np.loadtxt(io.BytesIO(blk), dtype=float, comments="#", ndmin=2)
    except ValueError:
        return None
    return arr if arr.shape[0] else np.empty((0, 0))


def _first_line(line0: int, blk: bytes) -> tuple[int, str]:
    """(line number, text) of the first data line of a block that has one."""
    numbers, contents = _data_lines(blk.decode("utf-8-sig" if line0 == 0 else "utf-8", errors="replace"))
    return line0 + numbers[0], contents[0]


def _general_block(
    label: str, blk: bytes, line0: int, first: tuple[int, str] | None, *, sig: bool,
) -> tuple[FloatArray, tuple[int, str] | None]:
    """A block through the general parser (it names the line and field at fault), as the whole file would be.

    ``first`` is the file's first data line (the width every row must have, and the line a ragged
    row is compared with), None while no data line has been seen.
    """
    text = _decode(label, blk, line0=line0, sig=sig)
    numbers, contents = _data_lines(text)
    if not contents:
        return np.empty((0, 0)), first
    numbers = [line0 + k for k in numbers]
    if first is None:
        first = (numbers[0], contents[0])
        if "," in contents[0]:
            raise RecordingError(f"{label}, line {numbers[0]}: commas in an SL text dump; "
                                 "expected whitespace-separated columns (or a .csv file with a header)")
        return _parse_table(label, text, None, numbers=numbers, contents=contents)[1], first
    arr = _parse_table(label, text, None, numbers=[first[0], *numbers], contents=[first[1], *contents])[1]
    return arr[1:], first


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
    return t, q, _LineNumbers(Path(path), n)


class _LineNumbers(Sequence[int]):
    """1-based line numbers of the data rows of a text file, found when asked for (an error message).

    ``source`` is the file's bytes or a regular file's path; each look-up reads it block by block
    (:func:`_blocks`), so that naming the line of a bad value at the end of a large file holds no
    more than a block as text.
    """

    def __init__(self, source: bytes | Path, n_rows: int) -> None:
        self._source = source
        self._n = n_rows
        self._found: dict[int, int] = {}

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, k):  # type: ignore[no-untyped-def, override]
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(self._n))]
        k = operator.index(k)
        if k < 0:
            k += self._n
        if not 0 <= k < self._n:
            raise IndexError(f"row {k} of {self._n}")
        if k not in self._found:
            self._found[k] = self._find(k)
        return self._found[k]

    def _find(self, k: int) -> int:
        src = self._source
        blocks = _file_blocks(src, _BLOCK) if isinstance(src, Path) else _blocks(src, _BLOCK)
        seen = line0 = 0
        for i, blk in enumerate(blocks):
            text = blk.decode("utf-8-sig" if i == 0 else "utf-8", errors="replace")
            numbers, _ = _data_lines(text)
            if seen + len(numbers) > k:
                return line0 + numbers[k - seen]
            seen += len(numbers)
            line0 += _n_lines(blk)
        raise IndexError(f"row {k}: the file has {seen} data rows")  # pragma: no cover - n_rows came from it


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
