"""SL text dumps: whitespace-separated rows of time, then one column per joint."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from app.data.formats.common import FloatArray, RecordingError
from app.data.formats.text import _data_lines, _decode, _parse_table
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


def _read_sl(label: str, data: bytes) -> tuple[FloatArray, FloatArray, list[int]]:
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
    return arr[:, 0].copy(), arr[:, 1:].copy(), numbers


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
