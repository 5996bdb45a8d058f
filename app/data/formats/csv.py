"""CSV files with a header naming the columns (a time column ``t``/``time`` and the joints)."""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from app.data.formats.common import _TIME_NAMES, FloatArray, RecordingError
from app.data.formats.sl import _LineNumbers
from app.data.formats.text import _data_lines, _decode, _parse_table
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


def _read_csv(
    label: str, data: bytes, names: tuple[str, ...] | None
) -> tuple[FloatArray, FloatArray, tuple[str, ...], list[str], list[int]]:
    fast = _csv_fast(data)
    text = ""
    if fast is not None:  # numpy's C parser read it: no Python lists of lines and fields
        numbers, contents, arr_fast = fast
    else:
        text = _decode(label, data)
        numbers, contents = _data_lines(text)
        arr_fast = None
    if not contents:
        raise RecordingError(f"{label}: empty file; expected a header line such as 't,j1,j2,...' and samples")
    delim = ";" if contents[0].count(";") > contents[0].count(",") else ","
    header = [h.strip().strip('"').strip("'") for h in contents[0].split(delim)]
    try:
        [float(h) for h in header]
    except ValueError:
        pass
    else:
        raise RecordingError(f"{label}, line {numbers[0]}: numbers where the header should be; "
                             "expected a header row naming the columns, with a time column 't' or 'time'")
    empty = [i for i, h in enumerate(header) if not h]
    if empty:
        raise RecordingError(f"{label}, line {numbers[0]}, column {empty[0] + 1}: empty column name in the header")
    lower = [h.lower() for h in header]
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise RecordingError(f"{label}, line {numbers[0]}: column {dup[0]!r} appears twice in the header")
    time_cols = [i for i, h in enumerate(lower) if h in _TIME_NAMES]
    if not time_cols:
        raise RecordingError(f"{label}, line {numbers[0]}: no time column; expected a column named 't' or 'time' "
                             f"(seconds), found {header}")
    if len(time_cols) > 1:
        raise RecordingError(f"{label}, line {numbers[0]}: two time columns {[header[i] for i in time_cols]}; "
                             "expected one")
    it = time_cols[0]
    if arr_fast is not None and arr_fast.shape[1] == len(header):
        numbers_d: Sequence[int] = _Shifted(numbers, 1)
        arr = arr_fast
    else:
        if arr_fast is not None:  # the general parser names the line at fault
            text = _decode(label, data)
            numbers, contents = _data_lines(text)
        numbers_d, arr = _parse_table(label, text, delim, numbers=list(numbers[1:]), contents=contents[1:],
                                      columns=header)
    if names is not None:
        idx = []
        for nm in names:
            if nm in header:
                idx.append(header.index(nm))
            else:
                raise RecordingError(f"{label}, line {numbers[0]}: no column {nm!r} for that joint; "
                                     f"the header has {header}")
        joint_names = names
    else:
        idx = [i for i in range(len(header)) if i != it]
        joint_names = tuple(header[i] for i in idx)
    if not idx:
        raise RecordingError(f"{label}, line {numbers[0]}: only a time column; expected one column per joint")
    notes: list[str] = []
    if names is not None and len(idx) < len(header) - 1:
        unused = [header[i] for i in range(len(header)) if i != it and i not in idx]
        notes.append(f"ignored columns {unused}")
    return arr[:, it].copy(), arr[:, idx].copy(), joint_names, notes, numbers_d


def _csv_fast(data: bytes) -> tuple[Sequence[int], list[str], FloatArray] | None:
    """An ASCII CSV through numpy's C parser: (line numbers (lazy), [header], data (rows, cols)).

    None when numpy cannot read the rows (quotes, words, ragged rows, non-ASCII bytes,
    no rows): the general parser then reads the file and names the line at fault.
    The 50 MB upload limit costs ~3x less memory this way than through Python lists.
    """
    if not data or not data.isascii():
        return None
    pos = 0
    header = None
    while pos < len(data):  # the header: the first line that is neither blank nor a comment
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        line = data[pos:end].strip()
        pos = end + 1
        if line and not line.startswith(b"#"):
            header = line.decode("ascii")
            break
    if header is None or pos >= len(data):
        return None
    delim = ";" if header.count(";") > header.count(",") else ","
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            arr = np.loadtxt(io.BytesIO(data[pos:]), dtype=float, delimiter=delim, comments="#", ndmin=2)
    except ValueError:
        return None
    if arr.size == 0:
        return None
    return _LineNumbers(data, arr.shape[0] + 1), [header], arr


class _Shifted(Sequence[int]):
    """``base[offset:]`` without materialising it (line numbers of the data rows)."""

    def __init__(self, base: Sequence[int], offset: int) -> None:
        self._base, self._offset = base, offset

    def __len__(self) -> int:
        return len(self._base) - self._offset

    def __getitem__(self, k):  # type: ignore[no-untyped-def, override]
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        if k < 0:
            k += len(self)
        return self._base[k + self._offset]


def write_csv(path: str | os.PathLike[str], item: Recording | Demonstration) -> Path:
    """Write a recording or demonstration as CSV with a header ``t,<joint names>``.

    Times are written with 6 decimals (µs), angles with 8 significant digits.
    For a demonstration a comment line ``# start=..., stop=...`` precedes the header.
    """
    p = Path(path)
    t = np.asarray(item.t, dtype=float)
    q = np.asarray(item.q, dtype=float)
    with atomic_writer(p, "w", encoding="utf-8", newline="") as fh:  # temp file, fsync, rename
        if item.source:
            fh.write(f"# source: {item.source}\n")
        if isinstance(item, Demonstration):
            fh.write(f"# start={item.start}, stop={item.stop}\n")
        fh.write(",".join(("t", *item.joint_names)) + "\n")
        np.savetxt(fh, np.column_stack([t, q]), delimiter=",", fmt=["%.6f"] + ["%.8g"] * q.shape[1])
    return p
