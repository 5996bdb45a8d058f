"""Readers and writers for joint-space recordings.

Three input formats are understood, chosen by file extension or, failing
that, by content:

**SL text dumps** (``.txt``, ``.dat``, ``.log`` or any whitespace-separated
numeric text)
    One sample a row: a time column, then one column per joint (radians).
    The lab's dumps print the time with five significant digits
    (``1.5351e+09``), so it is constant or repeats for several rows and cannot
    serve as a time axis. Such *degenerate* time stamps (the column never
    decreases but repeats on at least half of the rows) are replaced by
    ``t = k / rate`` with ``rate`` from the caller (default
    :data:`DEFAULT_RATE` = 500 Hz); the recording's ``notes`` say so and a
    :class:`RecordingWarning` is emitted (and logged).
**CSV with a header** (``.csv``)
    A header row naming the columns; a time column called ``t`` or ``time``
    (seconds, case-insensitive) and one column per joint, by name. Lines
    starting with ``#`` are comments.
**NumPy archives** (``.npz``)
    Arrays ``t`` (N,) in seconds and ``q`` (N, n) in radians, optionally
    ``joint_names`` (n,) of str and ``balls`` (M, 4): ball observations
    (t [s] on the clock of ``t``, x, y, z [m]) that go into
    ``Recording.balls``. Files written by ``lsdp segment`` also carry
    ``start``/``stop``; they are ignored here.

Time stamps that are strictly increasing but not uniform (more than 0.1 % of
the median step apart) are resampled by linear interpolation onto a uniform
grid, at ``rate`` if given, else at the median rate; the notes say so.

Every problem with a file raises :class:`RecordingError` (a
:class:`ValueError`) naming the file, the line (1-based, as an editor shows
it) or column, and what was expected.

Ball observations (``ball_*.txt``: time, x, y, z) are read by
:func:`read_balls` (a file) and :func:`read_balls_bytes` (an upload); they are
irregular by nature and are not resampled.
"""

from __future__ import annotations

import io
import logging
import math
import os
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.data.recording import Demonstration, Recording

__all__ = [
    "DEFAULT_RATE",
    "WAM_JOINT_NAMES",
    "RecordingError",
    "RecordingWarning",
    "read_recording",
    "read_bytes",
    "read_balls",
    "read_balls_bytes",
    "write_npz",
    "write_csv",
    "write_sl",
    "write_recording",
]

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


class RecordingWarning(UserWarning):
    """Something was assumed or changed while reading (rate, resampling)."""


# --------------------------------------------------------------------------- public API


def read_recording(
    path: str | os.PathLike[str],
    *,
    rate: float | None = None,
    joint_names: Sequence[str] | None = None,
    n_joints: int | None = None,
    format: str | None = None,
) -> Recording:
    """Read a joint-space recording from a file.

    Parameters
    ----------
    path : str or path-like
        The file. The format comes from the extension (``.npz``, ``.csv``,
        ``.txt``/``.dat``/``.log`` for SL dumps) or, for other names, from
        the content.
    rate : float, optional
        Sample rate in Hz. Used as the time axis when the file's time stamps
        are degenerate (SL dumps; default :data:`DEFAULT_RATE`), and as the
        target grid when irregular samples are resampled (default: the
        median rate of the file; a uniform file at another rate is resampled
        to ``rate``).
    joint_names : sequence of str, optional
        Names for the joint columns. For CSV files these select the columns
        by name (in this order); for SL dumps and NPZ files without names
        they name the columns. Their number fixes the expected joint count.
    n_joints : int, optional
        The number of joints the robot has; a file with a different count is
        an error.
    format : {"sl", "csv", "npz"}, optional
        Force a format instead of guessing it.

    Returns
    -------
    Recording
        On a uniform, strictly increasing time grid; ``notes`` lists what was
        assumed or changed.

    Raises
    ------
    RecordingError
        When the file is missing, empty, has a single sample, non-numeric
        text, NaN/inf, ragged rows, non-monotonic or repeated time stamps, or
        the wrong number of joints.
    """
    p = Path(path)
    label = str(path)
    data = _read_file(label, p, "a recording file")
    return _read(label, p.name, data, rate=rate, joint_names=joint_names, n_joints=n_joints, format=format)


def read_bytes(
    name: str,
    data: bytes,
    *,
    rate: float | None = None,
    joint_names: Sequence[str] | None = None,
    n_joints: int | None = None,
    format: str | None = None,
) -> Recording:
    """Read a recording from memory (a browser upload), without temporary files.

    Parameters
    ----------
    name : str
        The uploaded file's name; its extension picks the format and it is
        used in error messages and as ``source``.
    data : bytes
        The file content.
    rate, joint_names, n_joints, format
        As for :func:`read_recording`.

    Returns
    -------
    Recording
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise RecordingError(f"{name}: expected the file content as bytes, got {type(data).__name__}")
    return _read(
        name, Path(name).name, bytes(data), rate=rate, joint_names=joint_names, n_joints=n_joints, format=format
    )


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


def write_npz(path: str | os.PathLike[str], item: Recording | Demonstration) -> Path:
    """Write a recording or demonstration as ``.npz``.

    The archive holds ``t`` (N,) [s], ``q`` (N, n) [rad], ``joint_names`` (n,),
    ``sample_rate`` [Hz] and ``source``; for a recording with ball
    observations also ``balls`` (M, 4) (t [s], x, y, z [m]); for a
    demonstration also ``start`` and ``stop`` (sample indices of the window in
    its recording, stop exclusive).

    Returns
    -------
    Path
        The written file.
    """
    p = Path(path)
    arrays: dict[str, object] = {
        "t": np.asarray(item.t, dtype=float),
        "q": np.asarray(item.q, dtype=float),
        "joint_names": np.asarray(item.joint_names, dtype=str),
        "source": np.asarray(item.source, dtype=str),
    }
    balls = getattr(item, "balls", None)
    if balls is not None:
        arrays["balls"] = np.asarray(balls, dtype=float)
    if isinstance(item, Demonstration):
        arrays["start"] = np.int64(item.start)
        arrays["stop"] = np.int64(item.stop)
        if item.n_samples > 1:
            arrays["sample_rate"] = np.float64(1.0 / float(item.t[1] - item.t[0]))
    else:
        arrays["sample_rate"] = np.float64(item.sample_rate)
    with p.open("wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]
    return p


def write_csv(path: str | os.PathLike[str], item: Recording | Demonstration) -> Path:
    """Write a recording or demonstration as CSV with a header ``t,<joint names>``.

    Times are written with 6 decimals (µs), angles with 8 significant digits.
    For a demonstration a comment line ``# start=..., stop=...`` precedes the header.
    """
    p = Path(path)
    t = np.asarray(item.t, dtype=float)
    q = np.asarray(item.q, dtype=float)
    with p.open("w", encoding="utf-8", newline="") as fh:
        if item.source:
            fh.write(f"# source: {item.source}\n")
        if isinstance(item, Demonstration):
            fh.write(f"# start={item.start}, stop={item.stop}\n")
        fh.write(",".join(("t", *item.joint_names)) + "\n")
        np.savetxt(fh, np.column_stack([t, q]), delimiter=",", fmt=["%.6f"] + ["%.8g"] * q.shape[1])
    return p


def write_sl(path: str | os.PathLike[str], item: Recording | Demonstration) -> Path:
    """Write an SL-style whitespace text dump: time, then one column per joint.

    Every value is printed like the lab's dumps, ``%.4e`` (five significant
    digits), tab-separated; joint names are not stored.
    """
    p = Path(path)
    data = np.column_stack([np.asarray(item.t, dtype=float), np.asarray(item.q, dtype=float)])
    with p.open("w", encoding="ascii") as fh:
        np.savetxt(fh, data, delimiter="\t", fmt="%.4e")
    return p


def write_recording(path: str | os.PathLike[str], item: Recording | Demonstration) -> Path:
    """Write by extension: ``.npz`` (:func:`write_npz`), ``.csv`` (:func:`write_csv`),
    ``.txt``/``.dat`` (:func:`write_sl`).

    Raises
    ------
    ValueError
        For any other extension.
    """
    ext = Path(path).suffix.lower()
    if ext == ".npz":
        return write_npz(path, item)
    if ext == ".csv":
        return write_csv(path, item)
    if ext in {".txt", ".dat"}:
        return write_sl(path, item)
    raise ValueError(f"{path}: unknown output format {ext or '(no extension)'!r}; expected .npz, .csv or .txt")


# --------------------------------------------------------------------------- dispatch


def _read_file(label: str, path: Path, what: str) -> bytes:
    """The bytes of ``path``; a RecordingError naming ``label`` when it cannot be read."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise RecordingError(f"{label}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{label}: is a directory, expected {what}") from None
    except OSError as exc:
        raise RecordingError(f"{label}: cannot read ({exc.strerror or exc})") from None



def _read(
    label: str,
    filename: str,
    data: bytes,
    *,
    rate: float | None,
    joint_names: Sequence[str] | None,
    n_joints: int | None,
    format: str | None,
) -> Recording:
    if rate is not None:
        rate = float(rate)
        if not (math.isfinite(rate) and rate > 0):
            raise RecordingError(f"{label}: sample rate must be a positive number of Hz, got {rate!r}")
    names = tuple(str(n) for n in joint_names) if joint_names is not None else None
    if names is not None:
        if len(set(names)) != len(names):
            raise RecordingError(f"{label}: joint names must be unique, got {list(names)}")
        if n_joints is not None and len(names) != n_joints:
            raise RecordingError(f"{label}: {len(names)} joint names given for a robot with {n_joints} joints")
    fmt = (format or _guess_format(filename, data)).lower()
    balls: FloatArray | None = None
    if fmt == "npz":
        t, q, file_names, notes, ts_ok, balls = _read_npz(label, data)
        lines: list[int] = []
    elif fmt == "csv":
        t, q, file_names, notes, lines = _read_csv(label, data, names)
        ts_ok = True
    elif fmt == "sl":
        t, q, lines = _read_sl(label, data)
        file_names, notes, ts_ok = None, [], True
    else:
        raise RecordingError(f"{label}: unknown format {fmt!r}; expected 'sl', 'csv' or 'npz'")

    if fmt != "npz" and q.shape[0] == 0:
        raise RecordingError(f"{label}: no data rows; expected a header and samples" if fmt == "csv" else
                             f"{label}: no data rows; expected one sample a line")
    if q.shape[0] < 2:
        loc = f", line {lines[0]}" if fmt != "npz" else ""
        raise RecordingError(f"{label}{loc}: only one sample; a recording needs at least 2")

    # joint count and names
    n = q.shape[1]
    expected = n_joints if n_joints is not None else (len(names) if names is not None else None)
    if expected is not None and n != expected:
        why = "for the robot" if n_joints is not None else f"for the {expected} joint names given"
        if fmt == "sl":
            raise RecordingError(
                f"{label}, line {lines[0]}: {n + 1} columns (time + {n} joints); "
                f"expected {expected + 1} columns (time + {expected} joints) {why}"
            )
        raise RecordingError(f"{label}: {n} joint columns; expected {expected} {why}")
    if file_names is not None:
        final_names = tuple(file_names)
        if names is not None and fmt == "npz" and final_names != names:
            notes.append(f"joint names in the file {list(final_names)} replaced by {list(names)}")
            final_names = names
    elif names is not None:
        final_names = names
    elif n == len(WAM_JOINT_NAMES):
        final_names = WAM_JOINT_NAMES
    else:
        final_names = tuple(f"q{i + 1}" for i in range(n))

    # finite values
    bad = ~np.isfinite(q)
    if ts_ok:
        bad_t = ~np.isfinite(t)
    else:
        bad_t = np.zeros(t.shape, dtype=bool)
    if bad.any() or bad_t.any():
        rows = np.flatnonzero(bad.any(axis=1) | bad_t)
        r = int(rows[0])
        if bad_t[r]:
            col_label, value = "time", t[r]
        else:
            c = int(np.flatnonzero(bad[r])[0])
            col_label, value = f"joint {final_names[c]!r}", q[r, c]
        raise RecordingError(f"{label}, {_loc(fmt, lines if fmt != 'npz' else None, r, col_label)}: "
                             f"{_fmt_value(value)}; expected a finite number")

    # time axis
    if fmt == "sl":
        t, sl_notes = _sl_time(label, t, lines, rate)
        notes.extend(sl_notes)
    else:
        _check_increasing(label, t, fmt, lines if fmt != "npz" else None)
    t, q, grid_notes, sample_rate = _uniform(label, t, q, rate)
    notes.extend(grid_notes)

    for note in notes:
        if note.startswith(("assumed", "resampled", "time stamps")):
            warnings.warn(f"{label}: {note}", RecordingWarning, stacklevel=3)
            log.info("%s: %s", label, note)
    return Recording(
        t=t,
        q=np.ascontiguousarray(q, dtype=float),
        joint_names=final_names,
        sample_rate=float(sample_rate),
        source=label,
        name=Path(filename).stem,
        notes=tuple(notes),
        balls=balls,
    )


def _guess_format(filename: str, data: bytes) -> str:
    ext = Path(filename).suffix.lower()
    if ext == ".npz":
        return "npz"
    if ext == ".csv":
        return "csv"
    if ext in _SL_EXT:
        return "sl"
    if data[:4] == b"PK\x03\x04":
        return "npz"
    head = data[:4096].decode("utf-8", errors="replace")
    for line in head.splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        return "csv" if ("," in s and any(ch.isalpha() for ch in s.replace("e", "").replace("E", ""))) else "sl"
    return "sl"


# --------------------------------------------------------------------------- text parsing


def _decode(label: str, data: bytes) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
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


# --------------------------------------------------------------------------- balls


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


# --------------------------------------------------------------------------- npz


def _read_npz(
    label: str, data: bytes
) -> tuple[FloatArray, FloatArray, tuple[str, ...] | None, list[str], bool, FloatArray | None]:
    if not data:
        raise RecordingError(f"{label}: empty file; expected a NumPy .npz archive with arrays 't' and 'q'")
    try:
        archive = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise RecordingError(f"{label}: not a readable .npz archive ({exc}); "
                             "expected arrays 't' and 'q' saved with numpy.savez") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise RecordingError(f"{label}: a single .npy array, not an .npz archive; expected arrays 't' and 'q'")
    with archive:
        keys = set(archive.files)
        for key in ("t", "q"):
            if key not in keys:
                raise RecordingError(f"{label}: no array {key!r} in the archive (found {sorted(keys)}); "
                                     "expected 't' (N,) in seconds and 'q' (N, n) in radians")
        try:
            t_raw = archive["t"]
            q_raw = archive["q"]
            names_raw = archive["joint_names"] if "joint_names" in keys else None
            balls_raw = archive["balls"] if "balls" in keys else None
        except ValueError as exc:
            raise RecordingError(f"{label}: cannot load arrays ({exc}); expected plain numeric arrays") from None
    try:
        t = np.asarray(t_raw, dtype=float)
        q = np.asarray(q_raw, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(f"{label}: arrays 't' and 'q' must be numeric, got {t_raw.dtype} and {q_raw.dtype}") \
            from None
    if t.ndim != 1:
        raise RecordingError(f"{label}: array 't' has shape {t.shape}; expected (N,)")
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2:
        raise RecordingError(f"{label}: array 'q' has shape {q.shape}; expected (N, n)")
    if q.shape[0] != t.shape[0]:
        raise RecordingError(f"{label}: array 'q' has {q.shape[0]} rows but 't' has {t.shape[0]}; expected equal")
    if q.shape[0] == 0:
        raise RecordingError(f"{label}: arrays 't' and 'q' are empty; expected samples")
    names: tuple[str, ...] | None = None
    if names_raw is not None:
        flat = np.atleast_1d(names_raw)
        if flat.ndim != 1 or flat.shape[0] != q.shape[1] or flat.dtype.kind not in "US":
            raise RecordingError(f"{label}: array 'joint_names' has shape {flat.shape} ({flat.dtype}); "
                                 f"expected {q.shape[1]} strings, one per column of 'q'")
        names = tuple(str(x) for x in flat)
    balls = None if balls_raw is None else _npz_balls(label, balls_raw)
    return t, q, names, [], True, balls


def _npz_balls(label: str, raw: NDArray[Any]) -> FloatArray | None:
    """The optional ``balls`` array of an archive, checked; None when it has no rows."""
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(f"{label}: array 'balls' is {raw.dtype}; expected numbers "
                             "(M, 4): t [s], x, y, z [m]") from None
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise RecordingError(f"{label}: array 'balls' has shape {arr.shape}; expected (M, 4): t [s], x, y, z [m]")
    if arr.shape[0] == 0:
        return None
    _check_balls(label, arr, None)
    return np.ascontiguousarray(arr)


# --------------------------------------------------------------------------- time axis


def _loc(fmt: str, lines: list[int] | None, row: int, col_label: str) -> str:
    if lines is not None:
        return f"line {lines[row]}, {col_label}"
    return f"row {row} of the arrays, {col_label}"


def _fmt_value(v: float) -> str:
    return "NaN" if np.isnan(v) else ("inf" if v > 0 else "-inf")


def _check_increasing(label: str, t: FloatArray, fmt: str, lines: list[int] | None) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if not bad.size:
        return
    k = int(bad[0]) + 1
    where = f"line {lines[k]}" if lines is not None else f"array 't', row {k}"
    prev = f"line {lines[k - 1]}" if lines is not None else f"row {k - 1}"
    if dt[k - 1] == 0:
        raise RecordingError(f"{label}, {where}: repeated time stamp {t[k]:.9g} s (same as {prev}); "
                             "expected strictly increasing time stamps")
    raise RecordingError(f"{label}, {where}: time goes backwards ({t[k]:.9g} s after {t[k - 1]:.9g} s); "
                         "expected strictly increasing time stamps")


def _sl_time(label: str, t: FloatArray, lines: list[int], rate: float | None) -> tuple[FloatArray, list[str]]:
    """Decide whether an SL time column is usable; return the time axis and notes."""
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        k = int(back[0]) + 1
        raise RecordingError(f"{label}, line {lines[k]}, column 1 (time): time goes backwards "
                             f"({t[k]:.9g} after {t[k - 1]:.9g}); expected non-decreasing time stamps")
    repeats = np.flatnonzero(dt == 0)
    if repeats.size == 0:
        return t, []
    if repeats.size >= _DEGENERATE_SHARE * dt.size:
        r = DEFAULT_RATE if rate is None else rate
        how = "from --rate/rate" if rate is not None else "the default"
        why = "constant" if t[0] == t[-1] else f"repeated on {repeats.size} of {dt.size} rows"
        note = (f"assumed a sample rate of {r:g} Hz ({how}): the time column is {why} "
                f"(printed with too few digits) and cannot be used as a time axis")
        return np.arange(t.size, dtype=float) / r, [note]  # exactly uniform: _uniform keeps it
    k = int(repeats[0]) + 1
    raise RecordingError(f"{label}, line {lines[k]}, column 1 (time): repeated time stamp {t[k]:.9g} "
                         f"(same as line {lines[k - 1]}); expected strictly increasing time stamps")


def _uniform(
    label: str, t: FloatArray, q: FloatArray, rate: float | None
) -> tuple[FloatArray, FloatArray, list[str], float]:
    """Put (t, q) on a uniform grid; returns (t, q, notes, rate [Hz]).

    Steps within 0.1 % of the median are print rounding: the grid is rebuilt
    exactly, without interpolation. Anything else is resampled (noted).
    """
    dt = np.diff(t)
    med = float(np.median(dt))
    dev = float(np.max(np.abs(dt - med)))
    file_rate = _nice_rate(1.0 / med)
    uniform = dev <= _UNIFORM_TOL * med
    if uniform and (rate is None or abs(file_rate - rate) <= _UNIFORM_TOL * rate):
        r = file_rate if rate is None else rate
        return t[0] + np.arange(t.size) / r, q, [], r
    r = rate if rate is not None else file_rate
    n = int(math.floor((t[-1] - t[0]) * r * (1 + 1e-12))) + 1
    if n < 2:
        raise RecordingError(f"{label}: only {n} sample at {r:g} Hz over {t[-1] - t[0]:g} s; need at least 2")
    grid = t[0] + np.arange(n) / r
    qn = _interp_columns(grid, t, q)
    if not uniform:
        note = (f"resampled irregular time stamps (steps {dt.min():.6g}-{dt.max():.6g} s) by linear "
                f"interpolation onto a uniform {r:g} Hz grid ({t.size} -> {n} samples)")
    else:
        note = f"resampled from {file_rate:g} Hz to {r:g} Hz by linear interpolation ({t.size} -> {n} samples)"
    return grid, qn, [note], r


def _nice_rate(r: float) -> float:
    """``r`` rounded to 6 significant digits when that is within float noise (1e-6)."""
    nice = float(f"{r:.6g}")
    return nice if abs(nice - r) <= 1e-6 * r else r


def _interp_columns(x: FloatArray, xp: FloatArray, fp: FloatArray) -> FloatArray:
    """Linear interpolation of every column of ``fp`` (M, n) at ``x`` (K,); vectorised."""
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    w = ((x - xp[i]) / (xp[i + 1] - xp[i]))[:, None]
    return fp[i] * (1.0 - w) + fp[i + 1] * w
