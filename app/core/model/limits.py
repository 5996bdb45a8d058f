"""Bounds of a model file and the checks of its fields (the part of
:mod:`app.core.model.primitive` that does not need the :class:`~app.core.model.primitive.Primitive`).

Every number in a model file that sets how much work loading or evaluating it
takes is bounded here (joints, features, demonstrations, durations, DMP
steps), plus the size and nesting of the JSON document; a cost estimate of
the reference evaluation (:class:`EvaluationCost`) is checked against a
budget before any work. The helpers turn a field into a typed value or raise
:class:`PrimitiveError` naming the field and what was expected. The model
file format itself is documented in :mod:`app.core.model.primitive`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Largest model file :meth:`Primitive.from_json` parses [bytes].
MAX_MODEL_BYTES = 8 * 2**20
#: Most arrays + objects (``[`` and ``{``) in a model file, checked before parsing.
MAX_CONTAINERS = 100_000
#: Most values in a model file (counted by its commas before parsing, and after).
MAX_VALUES = 2_000_000
#: Deepest nesting of arrays / objects in a model document.
MAX_DEPTH = 16
#: Joints n.
MAX_JOINTS = 64
#: Characters of one joint name.
MAX_NAME_CHARS = 256
#: Features k per joint.
MAX_FEATURES = 10_000
#: Demonstrations d (columns of the intercepts).
MAX_DEMOS = 1_000
#: Longest time domain ``t_end - t_start`` and DMP ``tau`` [s] (a day).
MAX_DURATION = 86_400.0
#: Largest |t_start|, |t_end| [s].
MAX_ABS_TIME = 1e10
#: Smallest and largest DMP ``dt`` [s].
MIN_DT = 1e-6
MAX_DT = 10.0
#: Smallest DMP ``tau`` [s].
MIN_TAU = 1e-3
#: Most DMP sub-steps per ``dt``.
MAX_SUBSTEPS = 1_000
#: Most DMP basis functions b.
MAX_DMP_BASIS = 1_000
#: Largest |alpha_z|, |beta_z|, |alpha_x| of a DMP.
MAX_DMP_GAIN = 1e6
#: The reference evaluation the cost budget is stated for: q, q̇, q̈ at this rate [Hz] over the
#: domain (the dashboard's limit check), at least REFERENCE_SAMPLES and at most MAX_REFERENCE_SAMPLES.
REFERENCE_RATE = 1000.0
REFERENCE_SAMPLES = 1001
MAX_REFERENCE_SAMPLES = 20_001
#: Budget of the reference evaluation: estimated seconds and bytes.
COST_BUDGET_SECONDS = 2.0
COST_BUDGET_BYTES = 256_000_000
# cost model (see the module docstring)
_RBF_SECONDS_PER_VALUE = 25e-9
_DMP_SECONDS_PER_STEP = 5e-6
_DMP_SECONDS_PER_FEATURE = 40e-9
_DMP_BYTES_PER_FEATURE = 16
_DMP_BYTES_PER_STEP_JOINT = 80
#: Basis-function values per evaluation chunk (bounds the memory of :meth:`Primitive.evaluate`).
_CHUNK_VALUES = 2**20

_DMP_ARRAYS = ("basis_centers", "basis_widths", "weights", "start", "start_velocity", "goal")
_DMP_SCALARS = ("tau", "alpha_z", "beta_z", "alpha_x", "dt", "t_start")


class PrimitiveError(ValueError):
    """A primitive (or its JSON model file) is malformed; the message names the field."""


_PENALTY_KEYS = ("lambda1_relative", "lambda2_relative", "lambda1_max", "time_scale")


def _validate_penalties(pen: Any) -> dict | None:
    """The optional ``penalties`` field (core's hook, issue 11): None or a checked dict."""
    if pen is None:
        return None
    if not isinstance(pen, dict):
        raise PrimitiveError("field 'penalties': expected an object or null")
    if pen.get("mode") not in ("relative", "raw"):
        raise PrimitiveError(f"field 'penalties.mode': expected 'relative' or 'raw', got {_short(pen.get('mode'))}")
    out: dict[str, Any] = {"mode": pen["mode"]}
    for key in _PENALTY_KEYS:
        if key not in pen:
            raise PrimitiveError(f"field 'penalties.{key}': missing")
        out[key] = _scalar(pen[key], f"penalties.{key}", minimum=0.0)
    return out


@dataclass(frozen=True)
class EvaluationCost:
    """Estimated cost of evaluating a primitive (see :meth:`Primitive.evaluation_cost`).

    Attributes
    ----------
    seconds : float
        Estimated time [s] (the module's cost model, not a measurement).
    bytes : int
        Estimated peak memory [bytes].
    steps : int
        DMP rollout steps M (0 for the RBF methods).
    """

    seconds: float
    bytes: int
    steps: int = 0

    def within_budget(self) -> bool:
        """True when both figures are within :data:`COST_BUDGET_SECONDS` and :data:`COST_BUDGET_BYTES`."""
        return self.seconds <= COST_BUDGET_SECONDS and self.bytes <= COST_BUDGET_BYTES

    def describe(self) -> str:
        """``"≈ 3.1 s and 420 MB"``."""
        return f"≈ {self.seconds:.3g} s and {self.bytes / 1e6:.4g} MB"


_BUDGET_TEXT = f"the budget of {COST_BUDGET_SECONDS:g} s and {COST_BUDGET_BYTES / 1e6:.0f} MB"


# --------------------------------------------------------------------------- helpers


def _jsonable(value: Any, where: str) -> Any:
    """Convert numpy containers/scalars to plain JSON types (recursively)."""
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist(), where)
    if isinstance(value, np.generic):
        return _jsonable(value.item(), where)
    if isinstance(value, dict):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise PrimitiveError(f"{where}: cannot store a value of type {type(value).__name__} in JSON")


def _check_finite_tree(value: Any, where: str) -> None:
    """Raise if any number inside a nested JSON-like value is NaN or infinite.

    The path of the offending value (``where.key[3]``) is built only when one
    is found: a model's ranking holds thousands of numbers.
    """
    bad = _nonfinite(value)
    if bad is None:
        return
    parts, found = bad
    path = where + "".join(reversed(parts))
    if isinstance(found, np.ndarray):
        raise PrimitiveError(f"{path}: contains a non-finite value (NaN or infinity)")
    raise PrimitiveError(f"{path}: is {found}, expected a finite number")


def _nonfinite(value: Any) -> tuple[list[str], Any] | None:
    """(reversed path parts, value) of the first non-finite number in ``value``, or None."""
    if isinstance(value, dict):
        for k, v in value.items():
            bad = _nonfinite(v)
            if bad is not None:
                bad[0].append(f".{k}")
                return bad
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            if type(v) is float or type(v) is int:   # the common case, without a call
                if type(v) is int or math.isfinite(v):
                    continue
            bad = _nonfinite(v)
            if bad is not None:
                bad[0].append(f"[{i}]")
                return bad
    elif isinstance(value, np.ndarray):
        if value.dtype.kind in "fc" and not np.all(np.isfinite(value)):
            return [], value
    elif isinstance(value, (float, np.floating)) and not math.isfinite(float(value)):
        return [], value
    return None


def _scalar(value: Any, name: str, *, minimum: float | None = None, maximum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PrimitiveError(f"field '{name}': expected a number, got {type(value).__name__}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise PrimitiveError(f"field '{name}': is {_short(value)}, expected a finite number")
    # comparisons written so that they fail for anything out of range
    if minimum is not None and not out >= minimum:
        raise PrimitiveError(f"field '{name}': is {out}, expected >= {minimum:g}")
    if maximum is not None and not out <= maximum:
        raise PrimitiveError(f"field '{name}': is {out:g}, expected <= {maximum:g}")
    return out


def _integer(value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
            value = int(value)
        else:
            raise PrimitiveError(f"field '{name}': expected an integer, got {_short(value)}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise PrimitiveError(f"field '{name}': is {_short(out)}, expected >= {minimum}")
    if maximum is not None and out > maximum:
        raise PrimitiveError(f"field '{name}': is {_short(out)}, expected <= {maximum:,}")
    return out


def _short(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters (huge integers, long strings)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of {len(str(abs(value))) if value.bit_length() < 13000 else 'over 4000'} digits"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _precheck_sizes(data: dict) -> None:
    """Refuse the array fields' lengths over their bounds from the lengths alone (no walk)."""
    def length(value: Any, inner: bool = False) -> int:
        if not isinstance(value, (list, tuple)):
            return 0
        if inner:
            return max((len(v) for v in value[:MAX_JOINTS + 1] if isinstance(v, (list, tuple))), default=0)
        return len(value)

    if length(data.get("joint_names")) > MAX_JOINTS:
        raise PrimitiveError(f"field 'joint_names': {length(data['joint_names']):,} joints, at most "
                             f"{MAX_JOINTS} are supported")
    for key in ("centers", "widths"):
        if length(data.get(key)) > MAX_JOINTS:
            raise PrimitiveError(f"field '{key}': {length(data[key]):,} rows, at most {MAX_JOINTS} joints are supported")
        if length(data.get(key), inner=True) > MAX_FEATURES:
            raise PrimitiveError(f"field '{key}': {length(data[key], inner=True):,} features per joint, at most "
                                 f"{MAX_FEATURES:,} are supported")
    if length(data.get("theta")) > MAX_FEATURES:
        raise PrimitiveError(f"field 'theta': {length(data['theta']):,} rows (features), at most "
                             f"{MAX_FEATURES:,} are supported")
    if length(data.get("intercepts"), inner=True) > MAX_DEMOS:
        raise PrimitiveError(f"field 'intercepts': {length(data['intercepts'], inner=True):,} demonstrations, "
                             f"at most {MAX_DEMOS:,} are supported")


_CONTAINER_TYPES = frozenset((dict, list, tuple))
_SCALAR_TYPES = frozenset((int, float, str, bool, type(None)))


def _check_document(data: Any) -> None:
    """Bound a parsed model document: nesting depth and number of values (iteratively)."""
    stack: list[tuple[Any, int]] = [(data, 1)]
    count = 0
    while stack:
        value, depth = stack.pop()
        items = list(value.values()) if isinstance(value, dict) else value
        if depth > MAX_DEPTH:
            raise PrimitiveError(f"primitive: arrays/objects nested deeper than {MAX_DEPTH} levels; "
                                 "not a model file")
        count += len(items)
        if count > MAX_VALUES:
            raise PrimitiveError(f"primitive: more than {MAX_VALUES:,} values; not a model file "
                                 "(or one far larger than any primitive)")
        kinds = set(map(type, items))  # C-speed: a list of numbers is not walked item by item
        if kinds & _CONTAINER_TYPES:
            stack.extend((v, depth + 1) for v in items if type(v) in _CONTAINER_TYPES)
        elif kinds - _SCALAR_TYPES:  # subclasses (from a Python caller): the general test
            stack.extend((v, depth + 1) for v in items if isinstance(v, (dict, list, tuple)))


def _array(value: Any, name: str, shape: tuple[int | None, ...]) -> FloatArray:
    """Parse ``value`` as a float array of ``shape`` (None = any length)."""
    try:
        arr = np.array(value, dtype=np.float64, order="C")
    except (TypeError, ValueError, OverflowError) as exc:
        raise PrimitiveError(f"field '{name}': expected a numeric array of shape "
                             f"{_shape_str(shape)} ({exc})") from None
    if arr.size == 0 and all(s is not None for s in shape) and math.prod(shape) == 0:  # type: ignore[arg-type]
        arr = arr.reshape(shape)  # [] or [[], []] for a (k=0) array
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise PrimitiveError(f"field '{name}': has shape {arr.shape}, expected {_shape_str(shape)}")
    if not np.all(np.isfinite(arr)):
        raise PrimitiveError(f"field '{name}': contains a non-finite value (NaN or infinity)")
    return arr


def _shape_str(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("?" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def validate_dmp(params: Any, n: int) -> dict:
    """The ``dmp`` field of a model file for n joints, typed and bounded (raises :class:`PrimitiveError`)."""
    if not isinstance(params, dict):
        raise PrimitiveError("field 'dmp': expected an object (dict)")
    for key in (*_DMP_SCALARS, *_DMP_ARRAYS, "substeps"):
        if key not in params:
            raise PrimitiveError(f"field 'dmp.{key}': missing")
    out = dict(params)
    for key in _DMP_SCALARS:
        out[key] = _scalar(params[key], f"dmp.{key}")
    for key in ("tau", "alpha_z", "alpha_x", "dt"):
        if not out[key] > 0:
            raise PrimitiveError(f"field 'dmp.{key}': is {out[key]}, expected > 0")
    for key in ("alpha_z", "beta_z", "alpha_x"):
        _scalar(out[key], f"dmp.{key}", minimum=-MAX_DMP_GAIN, maximum=MAX_DMP_GAIN)
    _scalar(out["tau"], "dmp.tau", minimum=MIN_TAU, maximum=MAX_DURATION)
    _scalar(out["dt"], "dmp.dt", minimum=MIN_DT, maximum=MAX_DT)
    _scalar(out["t_start"], "dmp.t_start", minimum=-MAX_ABS_TIME, maximum=MAX_ABS_TIME)
    out["substeps"] = _integer(params["substeps"], "dmp.substeps", minimum=1, maximum=MAX_SUBSTEPS)
    c = _array(params["basis_centers"], "dmp.basis_centers", (None,))
    b = c.shape[0]
    if b < 1:
        raise PrimitiveError("field 'dmp.basis_centers': needs at least one basis function")
    if b > MAX_DMP_BASIS:
        raise PrimitiveError(f"field 'dmp.basis_centers': {b:,} basis functions, at most "
                             f"{MAX_DMP_BASIS:,} are supported")
    out["basis_centers"] = c
    out["basis_widths"] = _array(params["basis_widths"], "dmp.basis_widths", (b,))
    if not np.all(out["basis_widths"] > 0):
        raise PrimitiveError("field 'dmp.basis_widths': every width must be > 0")
    out["weights"] = _array(params["weights"], "dmp.weights", (b, n))
    for key in ("start", "start_velocity", "goal"):
        out[key] = _array(params[key], f"dmp.{key}", (n,))
    if "n_basis" in out:
        nb = _integer(out["n_basis"], "dmp.n_basis", minimum=1)
        if nb != b:
            raise PrimitiveError(f"field 'dmp.n_basis': is {nb} but dmp.basis_centers has {b} entries")
        out["n_basis"] = nb
    return out
