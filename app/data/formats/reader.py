"""Reading a recording of any format: the format guess and the checks every format shares."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from app.data.formats.common import (
    _SL_EXT, WAM_JOINT_NAMES, FloatArray, RecordingError, RecordingWarning, _fmt_value, _loc, _read_file, log,
    unwrap_continuous,
)
from app.data.formats.bag import BAG_SUFFIXES, is_bag
from app.data.formats.csv import _read_csv, write_csv
from app.data.formats.npz import _read_npz, write_npz
from app.data.formats.sl import _read_sl, read_sl_file, write_sl
from app.data.formats.timeaxis import _check_increasing, _sl_time, _uniform
from app.data.recording import Demonstration, Recording

#: Time units a file's time column may use (``time_unit=``, ``--time-unit``): seconds per unit.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: Plausible sample rates [Hz] (after the time unit is applied).
MIN_RATE, MAX_RATE = 1.0, 100_000.0
#: Longest plausible recording [s] (a day).
MAX_DURATION = 86_400.0
#: Largest plausible |q| [rad]: four turns. Beyond it the column is not a joint angle in radians.
MAX_ABS_ANGLE = 8.0 * math.pi
#: Most joints (columns of q), as for a primitive (app.core.model.primitive.MAX_JOINTS).
MAX_JOINTS = 64
#: Most values (samples × joints) of a recording after resampling (128 MB of float64).
MAX_VALUES = 16_000_000


def read_recording(
    path: str | os.PathLike[str],
    *,
    rate: float | None = None,
    joint_names: Sequence[str] | None = None,
    n_joints: int | None = None,
    format: str | None = None,
    topic: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    time_unit: str = "s",
    continuous: Sequence[str] = (),
    robot_joints: Sequence[str] | None = None,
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
    format : {"sl", "csv", "npz", "bag"}, optional
        Force a format instead of guessing it. ROS bags (a ``.bag``,
        ``.mcap`` or ``.db3`` file, or a ROS 2 bag folder) are recognised by
        name and read by :func:`app.data.formats.bag.read_bag`, which
        matches ``joint_names`` by name.
    topic : str, optional
        Bags only: the JointState topic.
    joint_map : mapping, optional
        Bags only: bag joint name -> robot joint name.
    continuous : sequence of str
        Joints (by name) without position limits (a URDF's continuous
        joints): unwrapped (a jump of more than π between samples is a
        wrap-around) and not refused for winding beyond four turns.
    time_unit : {"s", "ms", "us", "ns"}
        The unit of the file's time column (default seconds); times are
        converted to seconds before any check (not for bags: their stamps are
        ROS times).
    robot_joints : sequence of str, optional
        The robot's joint names, for the message only: a file with another
        joint count is told which of the robot's joints have no column.

    Returns
    -------
    Recording
        On a uniform, strictly increasing time grid; ``notes`` lists what was
        assumed or changed.

    Raises
    ------
    RecordingError
        When the file is missing, not a regular file (a FIFO, a device), empty,
        has a single sample, non-numeric text, NaN/inf, ragged rows,
        non-monotonic or repeated time stamps, or the wrong number of joints;
        and when it is implausible: a sample rate outside 1 Hz–100 kHz (time
        stamps in ms read as s, say), longer than a day, |q| beyond four turns
        (8π rad: degrees read as radians), more than 64 joints, or more than
        16 million values once resampled.
    """
    p = Path(path)
    label = str(path)
    unit = _time_unit(label, time_unit)  # before reading: a bad option fails at once
    if format == "bag" or (format is None and is_bag(p)):
        from app.data.formats.bag import read_bag

        rec = read_bag(p, topic=topic, joint_names=joint_names, joint_map=joint_map, n_joints=n_joints, rate=rate,
                       continuous=continuous)
        _check_plausible(label, rec.t, rec.q, rate, rec.joint_names, "bag", None, "s", continuous)
        _warn_notes(label, list(rec.notes))
        return rec
    if ((format or "").lower() == "sl" or (format is None and p.suffix.lower() in _SL_EXT)) and p.is_file():
        parsed = read_sl_file(p)  # numpy's C parser on the file itself: fast, no copy of the text
        if parsed is not None:  # (is_file: a regular file only, never a FIFO that would block)
            return _read(label, p.name, b"", rate=rate, joint_names=joint_names, n_joints=n_joints, format="sl",
                         parsed=parsed, time_unit=unit, continuous=continuous, robot_joints=robot_joints)
    data = _read_file(label, p, "a recording file")
    return _read(label, p.name, data, rate=rate, joint_names=joint_names, n_joints=n_joints, format=format,
                 time_unit=unit, continuous=continuous, robot_joints=robot_joints)


def read_bytes(
    name: str,
    data: bytes,
    *,
    rate: float | None = None,
    joint_names: Sequence[str] | None = None,
    n_joints: int | None = None,
    format: str | None = None,
    topic: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    time_unit: str = "s",
    continuous: Sequence[str] = (),
    robot_joints: Sequence[str] | None = None,
) -> Recording:
    """Read a recording from memory (a browser upload), without temporary files
    (a single-file bag goes through one, as ``rosbags`` reads files).

    Parameters
    ----------
    name : str
        The uploaded file's name; its extension picks the format and it is
        used in error messages and as ``source``.
    data : bytes
        The file content.
    rate, joint_names, n_joints, format, topic, joint_map, time_unit
        As for :func:`read_recording`.

    Returns
    -------
    Recording
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise RecordingError(f"{name}: expected the file content as bytes, got {type(data).__name__}")
    if format == "bag" or (format is None and Path(name).suffix.lower() in BAG_SUFFIXES):
        from app.data.formats.bag import read_bag_bytes

        rec = read_bag_bytes(name, bytes(data), topic=topic, joint_names=joint_names, joint_map=joint_map,
                             n_joints=n_joints, rate=rate, continuous=continuous)
        _check_plausible(name, rec.t, rec.q, rate, rec.joint_names, "bag", None, "s", continuous)
        _warn_notes(name, list(rec.notes))
        return rec
    return _read(
        name, Path(name).name, bytes(data), rate=rate, joint_names=joint_names, n_joints=n_joints, format=format,
        time_unit=_time_unit(name, time_unit), continuous=continuous, robot_joints=robot_joints,
    )


def _time_unit(label: str, unit: str) -> str:
    if unit not in TIME_UNITS:
        raise RecordingError(f"{label}: unknown time unit {str(unit)[:20]!r}; expected one of {', '.join(TIME_UNITS)}")
    return unit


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


def _read(
    label: str,
    filename: str,
    data: bytes,
    *,
    rate: float | None,
    joint_names: Sequence[str] | None,
    n_joints: int | None,
    format: str | None,
    time_unit: str = "s",
    parsed: tuple[FloatArray, FloatArray, Sequence[int]] | None = None,
    continuous: Sequence[str] = (),
    robot_joints: Sequence[str] | None = None,
) -> Recording:
    if rate is not None:
        rate = float(rate)
        if not (math.isfinite(rate) and rate > 0):
            raise RecordingError(f"{label}: sample rate must be a positive number of Hz, got {rate!r}")
        if not MIN_RATE <= rate <= MAX_RATE:
            raise RecordingError(f"{label}: sample rate {rate:g} Hz is outside the plausible "
                                 f"{MIN_RATE:g} Hz–{MAX_RATE / 1000:g} kHz")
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
        t, q, lines = parsed if parsed is not None else _read_sl(label, data)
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
    if n > MAX_JOINTS:
        raise RecordingError(f"{label}: {n} joint columns, more than the {MAX_JOINTS} a recording can have")
    expected = n_joints if n_joints is not None else (len(names) if names is not None else None)
    if expected is not None and n != expected:
        why = "for the robot" if n_joints is not None else f"for the {expected} joint names given"
        which = _which_joints(n, file_names, robot_joints if n_joints is not None else None)
        if fmt == "sl":
            raise RecordingError(
                f"{label}, line {lines[0]}: {n + 1} columns (time + {n} joints); "
                f"expected {expected + 1} columns (time + {expected} joints) {why}{which}"
            )
        raise RecordingError(f"{label}: {n} joint columns; expected {expected} {why}{which}")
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

    # finite values (min/max carry a NaN or inf through without a mask the size of q; the mask is made on failure)
    if not (_all_finite(q) and (not ts_ok or _all_finite(t))):
        bad = ~np.isfinite(q)
        bad_t = ~np.isfinite(t) if ts_ok else np.zeros(t.shape, dtype=bool)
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
    if time_unit != "s":
        t = t * TIME_UNITS[time_unit]
        notes.append(f"times converted from {time_unit} to s (time unit {time_unit!r} given)")
    if fmt == "sl":
        t, sl_notes = _sl_time(label, t, lines, rate)
        notes.extend(sl_notes)
    else:
        _check_increasing(label, t, fmt, lines if fmt != "npz" else None)
    q, note = unwrap_continuous(q, final_names, continuous)
    if note:
        notes.append(note)
    _check_plausible(label, t, q, rate, final_names, fmt, lines if fmt != "npz" else None, time_unit, continuous)
    t, q, grid_notes, sample_rate = _uniform(label, t, q, rate)
    notes.extend(grid_notes)

    _warn_notes(label, notes)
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


def _check_plausible(
    label: str, t: FloatArray, q: FloatArray, rate: float | None, names: Sequence[str], fmt: str,
    lines: list[int] | None, time_unit: str, continuous: Sequence[str] = (),
) -> None:
    """Refuse a recording that cannot be what it claims: its rate, duration, angles, size.

    ``t`` is strictly increasing and finite here, in seconds. Joints named in
    ``continuous`` (no position limits) may wind any number of turns.
    """
    duration = float(t[-1] - t[0])
    hint = "" if time_unit != "s" else " (time stamps in ms, µs or ns? say so with --time-unit ms|us|ns)"
    slow_hint = hint
    with np.errstate(all="ignore"):
        step = float(np.median(np.diff(t)))
        file_rate = 1.0 / step if step > 0 else math.inf
    if not duration <= MAX_DURATION:
        raise RecordingError(f"{label}: the time stamps span {duration:.4g} s, more than a day "
                             f"({MAX_DURATION:g} s){hint}")
    if not MIN_RATE <= file_rate <= MAX_RATE and rate is None:
        raise RecordingError(f"{label}: the time stamps give a sample rate of {file_rate:.4g} Hz, outside the "
                             f"plausible {MIN_RATE:g} Hz–{MAX_RATE / 1000:g} kHz"
                             f"{slow_hint if file_rate < MIN_RATE else ''}")
    target = rate if rate is not None else file_rate
    if math.isfinite(target) and duration * target * q.shape[1] > MAX_VALUES:
        raise RecordingError(f"{label}: {duration:.4g} s at {target:.4g} Hz × {q.shape[1]} joints is more than "
                             f"{MAX_VALUES:,} values; give a lower --rate or a shorter recording")
    if continuous and q.size:
        q = q[:, [k for k, name in enumerate(names) if name not in set(continuous)]]
        names = [name for name in names if name not in set(continuous)]
    if q.size and max(-float(q.min()), float(q.max())) > MAX_ABS_ANGLE:
        big = np.abs(q) > MAX_ABS_ANGLE
        r, c = (int(x) for x in np.argwhere(big)[0])
        raise RecordingError(f"{label}, {_loc(fmt, lines, r, f'joint {names[c]!r}')}: {q[r, c]:.6g} rad is more "
                             f"than four turns (±{MAX_ABS_ANGLE:.4g} rad); expected joint angles in radians "
                             "(degrees? convert them to radians; a continuous joint? give the robot whose URDF "
                             "says so with --robot NAME)")


def _all_finite(a: FloatArray) -> bool:
    """Whether every value of ``a`` is finite, without a temporary of its size (NaN propagates through min)."""
    return a.size == 0 or bool(np.isfinite(a.min()) and np.isfinite(a.max()))


def _warn_notes(label: str, notes: list[str]) -> None:
    """Warn (and log) the notes that say something was assumed or changed."""
    for note in notes:
        if note.startswith(("assumed", "resampled", "time stamps", "header stamps", "dropped joint", "unwrapped")):
            warnings.warn(f"{label}: {note}", RecordingWarning, stacklevel=4)
            log.info("%s: %s", label, note)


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


def _which_joints(n: int, file_names: Sequence[str] | None, robot: Sequence[str] | None) -> str:
    """``": no column for j4_elbow"`` (or the extra columns) for a joint-count mismatch; "" without the
    robot's names. Named columns are matched by name, unnamed or unmatched ones by position."""
    if not robot:
        return ""
    robot = [str(j) for j in robot]
    named = file_names is not None and set(file_names) & set(robot)
    parts = []
    if named:
        missing = [j for j in robot if j not in set(file_names)]  # type: ignore[arg-type]
        extra = [c for c in file_names if c not in set(robot)]  # type: ignore[union-attr]
        if extra:
            parts.append(f"column{'s' if len(extra) > 1 else ''} {', '.join(extra)} not a joint of the robot")
    else:  # by position: the first n columns are the robot's first n joints
        missing = robot[n:]
        if n > len(robot):
            parts.append(f"{n - len(robot)} column(s) more than the robot's {len(robot)} joints")
    if missing:
        parts.insert(0, f"no column for joint{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    how = "" if named else " (columns are taken in order)"
    return (": " + "; ".join(parts) + how) if parts else ""
