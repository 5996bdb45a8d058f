"""What every reader shares: the error and warning types, default rate and joint names, messages."""

from __future__ import annotations

import logging
import zipfile
import zlib
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Sample rate (Hz) assumed when a file's time stamps are unusable.
DEFAULT_RATE = 500.0

#: Joint names of the 7-DoF Barrett WAM, as in ``robots/wam7/robot.json``
#: (SL names SFE, SAA, HR, EB, WR, WFE, WAA in that order). Used when a
#: 7-column file has no names and the caller gives none.
WAM_JOINT_NAMES: tuple[str, ...] = (
    "j1_base_yaw",
    "j2_shoulder_pitch",
    "j3_upper_arm_twist",
    "j4_elbow",
    "j5_wrist_yaw",
    "j6_wrist_pitch",
    "j7_wrist_twist",
)

_TIME_NAMES = ("t", "time")
_SL_EXT = {".txt", ".dat", ".log", ".tsv", ".sl"}
#: relative deviation of a time step from the median that still counts as uniform
_UNIFORM_TOL = 1e-3
#: share of repeated time stamps above which an SL time column counts as degenerate
_DEGENERATE_SHARE = 0.5


class RecordingError(ValueError):
    """A recording file that cannot be read; the message names file and place."""


#: What :mod:`zipfile` raises on a damaged or unsupported archive or member: a bad central
#: directory or CRC, a "version needed to extract" newer than Python's, a compression or
#: encryption it does not do, a name that is not valid UTF-8 (a ValueError), a truncated stream.
ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, RuntimeError, OSError,
              ValueError, EOFError, zlib.error)


class RecordingWarning(UserWarning):
    """Something was assumed or changed while reading (rate, resampling)."""


def _read_file(label: str, path: Path, what: str) -> bytes:
    """The bytes of the regular file ``path``; a RecordingError naming ``label`` when it cannot be read.

    Read with :func:`app.io.read_regular`: a FIFO, socket or device is refused at
    once (never a read that blocks forever).
    """
    from app.io import FileError, read_regular

    try:
        return read_regular(path, what=what)
    except FileError as exc:
        raise RecordingError(f"{label}: {exc.reason}") from None


def _loc(fmt: str, lines: list[int] | None, row: int, col_label: str) -> str:
    if lines is not None:
        return f"line {lines[row]}, {col_label}"
    return f"row {row} of the arrays, {col_label}"


def _fmt_value(v: float) -> str:
    return "NaN" if np.isnan(v) else ("inf" if v > 0 else "-inf")


def unwrap_continuous(q: FloatArray, names: tuple[str, ...] | list[str], continuous: object) -> tuple[FloatArray, str]:
    """Unwrap the columns of continuous joints (a jump of more than π between samples is a ±2π wrap-around).

    Parameters
    ----------
    q : ndarray, shape (N, n)
        Joint values, rad.
    names : sequence of str, length n
        Column names.
    continuous : collection of str
        Names of the joints without position limits.

    Returns
    -------
    q : ndarray, shape (N, n)
        A copy with those columns unwrapped (``q`` itself when nothing changed).
    note : str
        ``"unwrapped continuous joint(s) ..."``, or "" when nothing changed.
    """
    wanted = set(continuous)  # type: ignore[call-overload]
    cols = [k for k, name in enumerate(names) if name in wanted]
    if not cols:
        return q, ""
    unwrapped = np.unwrap(q[:, cols], axis=0)
    moved = [names[k] for i, k in enumerate(cols) if not np.array_equal(unwrapped[:, i], q[:, k])]
    if not moved:
        return q, ""
    out = np.array(q, dtype=np.float64, copy=True)
    out[:, cols] = unwrapped
    return out, f"unwrapped continuous joint(s) {', '.join(moved)} (jumps of ±2π between samples)"

