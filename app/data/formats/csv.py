"""CSV files with a header naming the columns (a time column ``t``/``time`` and the joints)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from app.data.formats.common import _TIME_NAMES, FloatArray, RecordingError
from app.data.formats.text import _data_lines, _decode, _parse_table
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


def _read_csv(
    label: str, data: bytes, names: tuple[str, ...] | None
) -> tuple[FloatArray, FloatArray, tuple[str, ...], list[str], list[int]]:
    text = _decode(label, data)
    numbers, contents = _data_lines(text)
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
    numbers_d, arr = _parse_table(label, text, delim, numbers=numbers[1:], contents=contents[1:], columns=header)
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
