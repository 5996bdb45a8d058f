"""NumPy ``.npz`` archives: arrays ``t``, ``q`` and optional ``joint_names`` and ``balls``."""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.data.formats.balls import _check_balls
from app.data.formats.common import FloatArray, RecordingError
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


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
    with atomic_writer(p, "wb") as fh:  # temp file, fsync, rename: never a truncated archive
        np.savez(fh, **arrays)  # type: ignore[arg-type]
    return p
