"""NumPy ``.npz`` archives: arrays ``t``, ``q`` and optional ``joint_names`` and ``balls``."""

from __future__ import annotations

import io
import math
import os
import struct
import zipfile
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from app.data.formats.balls import _check_balls
from app.data.formats.common import ZIP_ERRORS, FloatArray, RecordingError
from app.data.recording import Demonstration, Recording
from app.io import atomic_writer


#: Largest total uncompressed size of an archive's members [bytes] (a 2 MB zip may declare 2 GB).
MAX_NPZ_BYTES = 128_000_000
#: Most members of an archive (a recording has t, q and a few small extras).
MAX_NPZ_MEMBERS = 64
#: The members that are read; every other member is only checked to be a .npy entry.
_NPZ_NUMERIC = ("t", "q", "balls")
_NPZ_TEXT = ("joint_names",)


def _npz_member_count(data: bytes) -> int | None:
    """Entries declared by the zip's end-of-central-directory record (None when not found).

    Read before :class:`zipfile.ZipFile` parses the central directory, so an
    archive of a million empty members is refused without building a million
    ``ZipInfo`` objects.
    """
    tail = data[-(22 + 65535):]
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or at + 22 > len(tail):
        return None
    return int(struct.unpack("<H", tail[at + 10:at + 12])[0])


def _npz_arrays(label: str, data: bytes) -> dict[str, NDArray[Any]]:
    """The arrays t, q, joint_names, balls of an ``.npz`` archive, each checked before it is read.

    For every member: the name must end in ``.npy``; its ``.npy`` header must
    parse (versions 1.0 / 2.0) and declare a plain dtype (never an object
    array, so never a pickle) and a shape whose size, with the header, is
    exactly the member's uncompressed size (a header that lies is an error),
    within :data:`MAX_NPZ_BYTES` for the whole archive. Only then are the
    bytes decompressed (at most the declared size).
    """
    if data[:6] == b"\x93NUMPY":
        raise RecordingError(f"{label}: a single .npy array, not an .npz archive; expected arrays 't' and 'q'")
    count = _npz_member_count(data)
    if count is not None and count > MAX_NPZ_MEMBERS:
        raise RecordingError(f"{label}: the archive has {count:,} members, more than the {MAX_NPZ_MEMBERS} "
                             "an .npz recording can have; expected arrays 't' and 'q'")
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except ZIP_ERRORS as exc:
        raise RecordingError(f"{label}: not a readable .npz archive ({exc}); "
                             "expected arrays 't' and 'q' saved with numpy.savez") from None
    with archive:
        infos = archive.infolist()
        if len(infos) > MAX_NPZ_MEMBERS:
            raise RecordingError(f"{label}: the archive has {len(infos):,} members, more than the "
                                 f"{MAX_NPZ_MEMBERS} an .npz recording can have")
        total = sum(int(i.file_size) for i in infos)
        if total > MAX_NPZ_BYTES:
            raise RecordingError(f"{label}: the archive unpacks to {total / 1e6:,.1f} MB, more than the "
                                 f"{MAX_NPZ_BYTES / 1e6:.0f} MB limit for a recording")
        out: dict[str, NDArray[Any]] = {}
        for info in infos:
            name = info.filename
            if info.is_dir() or not name.endswith(".npy"):
                raise RecordingError(f"{label}: member {name[:80]!r} is not a .npy array; expected an archive "
                                     "of .npy arrays written by numpy.savez")
            key = name[:-4]
            if key in out:
                raise RecordingError(f"{label}: member {name[:80]!r} appears twice in the archive")
            wanted = key in _NPZ_NUMERIC or key in _NPZ_TEXT
            try:
                with archive.open(info) as fh:
                    arr = _npy_member(label, name, fh, int(info.file_size), read=wanted)
            except RecordingError:
                raise
            except ZIP_ERRORS as exc:
                raise RecordingError(f"{label}: member {name[:80]!r} cannot be read ({exc}); "
                                     "the archive is damaged") from None
            if arr is not None:
                out[key] = arr
    return out


def _npy_member(label: str, name: str, fh: IO[bytes], size: int, *, read: bool) -> NDArray[Any] | None:
    """Check one ``.npy`` member's header against its size; the array when ``read``."""
    where = f"{label}: member {name[:80]!r}"
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise RecordingError(f"{where}: .npy format version {version} is not supported (1.0 or 2.0)")
    except (RecordingError, zipfile.BadZipFile):
        raise
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises ValueError, SyntaxError, TokenError, ...
        raise RecordingError(f"{where}: not a valid .npy header ({str(exc)[:120]})") from None
    header_len = fh.tell() if hasattr(fh, "tell") else None
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        raise RecordingError(f"{where}: dtype {dtype} is not a plain array type (object arrays and pickles "
                             "are refused); expected numbers or strings")
    if any((not isinstance(d, int)) or d < 0 for d in shape) or len(shape) > 8:
        raise RecordingError(f"{where}: invalid shape {shape} in the .npy header")
    nbytes = math.prod(shape) * dtype.itemsize  # Python ints: no overflow
    if nbytes > MAX_NPZ_BYTES:
        raise RecordingError(f"{where}: declares shape {shape} of {dtype} ({nbytes / 1e6:,.1f} MB), more than "
                             f"the {MAX_NPZ_BYTES / 1e6:.0f} MB limit for a recording")
    if header_len is not None and header_len + nbytes != size:
        raise RecordingError(f"{where}: the .npy header declares shape {shape} of {dtype} ({nbytes:,} bytes) "
                             f"but the member holds {size - header_len:,} bytes of data; the header lies "
                             "or the file is damaged")
    if not read:
        return None
    buf = fh.read(nbytes)
    if len(buf) != nbytes:
        raise RecordingError(f"{where}: {len(buf):,} bytes of data where the header declares {nbytes:,}; "
                             "the file is truncated")
    arr = np.frombuffer(buf, dtype=dtype)
    arr = arr.reshape(shape[::-1]).transpose() if fortran else arr.reshape(shape)
    return arr


def _read_npz(
    label: str, data: bytes
) -> tuple[FloatArray, FloatArray, tuple[str, ...] | None, list[str], bool, FloatArray | None]:
    if not data:
        raise RecordingError(f"{label}: empty file; expected a NumPy .npz archive with arrays 't' and 'q'")
    arrays = _npz_arrays(label, data)
    keys = set(arrays)
    for key in ("t", "q"):
        if key not in keys:
            raise RecordingError(f"{label}: no array {key!r} in the archive (found {sorted(keys)}); "
                                 "expected 't' (N,) in seconds and 'q' (N, n) in radians")
    t_raw, q_raw = arrays["t"], arrays["q"]
    names_raw = arrays.get("joint_names")
    balls_raw = arrays.get("balls")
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
