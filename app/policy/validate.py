"""Field checks of the policy file, on top of the model file's (:mod:`app.core.model.limits`).

Every helper raises :class:`PolicyError` (a ``ValueError``) naming the field,
with the same wording as the model file's checks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.model.limits import PrimitiveError, _array, _scalar

__all__ = ["PolicyError", "require", "number", "array"]


class PolicyError(ValueError):
    """A policy (file, fit or query) that cannot be used; the message names the field or value."""


def require(data: dict[str, Any], key: str, where: str = "") -> Any:
    """``data[key]``, or a PolicyError "field 'where.key': missing"."""
    if not isinstance(data, dict):
        raise PolicyError(f"field '{where}': expected an object")
    if key not in data:
        raise PolicyError(f"field '{f'{where}.' if where else ''}{key}': missing")
    return data[key]


def number(value: Any, name: str, *, minimum: float | None = None, maximum: float | None = None,
           positive: bool = False) -> float:
    """A finite number in range (``positive``: also > 0)."""
    try:
        out = _scalar(value, name, minimum=minimum, maximum=maximum)
    except PrimitiveError as exc:
        raise PolicyError(str(exc)) from None
    if positive and not out > 0:
        raise PolicyError(f"field '{name}': is {out}, expected > 0")
    return out


def array(value: Any, name: str, shape: tuple[int | None, ...], *, positive: bool = False,
          nonneg: bool = False) -> NDArray[np.float64]:
    """A finite float array of ``shape`` (None = any length)."""
    try:
        out = _array(value, name, shape)
    except PrimitiveError as exc:
        raise PolicyError(str(exc)) from None
    if positive and not np.all(out > 0):
        raise PolicyError(f"field '{name}': every value must be > 0")
    if nonneg and not np.all(out >= 0):
        raise PolicyError(f"field '{name}': every value must be >= 0")
    return out
