"""Arrays as ``.npy`` blobs and JSON text for the store's columns."""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
from numpy.typing import NDArray


def array_to_blob(a: NDArray[Any]) -> bytes:
    """Serialise an array to ``.npy`` bytes (dtype and shape in the header)."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def blob_to_array(b: bytes) -> NDArray[Any]:
    """Inverse of :func:`array_to_blob`; the result is a fresh writeable array."""
    return np.load(io.BytesIO(b), allow_pickle=False)


def _balls_blob(balls: NDArray[Any] | None, where: str) -> bytes | None:
    """``.npy`` bytes of ball observations (M, 4), None for none; ValueError when malformed."""
    if balls is None:
        return None
    raw = np.asarray(balls)
    try:
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: balls must be numbers (M, 4): t [s], x, y, z [m]") from None
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{where}: balls have shape {arr.shape}; expected (M, 4): t [s], x, y, z [m]")
    if arr.shape[0] == 0:
        return None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: balls contain NaN or inf; expected finite numbers")
    return array_to_blob(raw if raw.dtype.kind == "f" else arr)  # floats stored bit for bit


def _dumps(obj: Any) -> str:
    return json.dumps(obj, default=_json_default)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    raise TypeError(f"cannot store {type(o).__name__} as JSON")
