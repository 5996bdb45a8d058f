"""The model file's optional ``lineage``: where an improved primitive came from.

A primitive made from another one by policy search (``lsdp improve``, the
dashboard's Improve tab) records its parent and how it was made here, in the
model file's own place for it — not in ``metrics`` (numbers about the model)
nor ``demonstrations`` (the data it was fitted to, which it shares with its
parent). Absent or ``null`` in every other file (older files load unchanged).

``lineage`` (an object; every key below is checked on load, an unknown key is
refused)
    ``parent``   object with at least one of ``path`` (text), ``sha256`` (64 hex
                 digits: the parent file's bytes), ``run_id`` / ``primitive_id``
                 (integers ≥ 0: the parent in the session store); optional
                 ``cost`` (number or null: the parent's task cost)
    ``task``     object, the task file as checked (``kind`` a text), at most
                 :data:`MAX_TASK_CHARS` characters of JSON
    ``subset``   ``params`` (text, e.g. ``"top:5"``), ``order`` (``"entry"`` |
                 ``"contribution"``), ``features`` (distinct feature indices of
                 this primitive), ``with_basis`` (bool)
    ``method``   text (``"cma"`` | ``"pibb"`` for ``lsdp improve``)
    ``seed``     integer ≥ 0
    optional: ``solver`` (text), ``rollouts`` (integer ≥ 0), ``backend`` (text),
    ``accepted`` (object: ``run_id`` integer ≥ 0, ``time`` Unix seconds ≥ 0,
    written when the improvement is accepted in the dashboard)

Texts are at most :data:`MAX_TEXT` characters.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from app.core.model.limits import PrimitiveError, _short

__all__ = ["LINEAGE_KEYS", "MAX_TASK_CHARS", "MAX_TEXT", "validate_lineage"]

#: Keys a ``lineage`` object may have (the first five are required).
LINEAGE_KEYS = ("parent", "task", "subset", "method", "seed", "solver", "rollouts", "backend", "accepted")
MAX_TASK_CHARS = 65_536
MAX_TEXT = 4_096
_REQUIRED = LINEAGE_KEYS[:5]
_ORDERS = ("entry", "contribution")
_SHA = re.compile(r"[0-9a-f]{64}")


def _err(key: str, what: str) -> PrimitiveError:
    return PrimitiveError(f"field 'lineage{'.' + key if key else ''}': {what}")


def _text(value: Any, key: str) -> str:
    if not isinstance(value, str) or not value or len(value) > MAX_TEXT:
        raise _err(key, f"expected a non-empty text of at most {MAX_TEXT} characters, got {_short(value)}")
    return value


def _count(value: Any, key: str, upper: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0 or (upper is not None and value >= upper):
        bound = f" below {upper}" if upper is not None else ""
        raise _err(key, f"expected a whole number >= 0{bound}, got {_short(value)}")
    return int(value)


def _object(value: Any, key: str, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _err(key, f"expected an object{' or null' if not key else ''}, got {_short(value)}")
    unknown = sorted(str(k) for k in value if k not in allowed)
    if unknown:
        raise _err(key, f"unknown key(s) {unknown} (accepted: {', '.join(allowed)})")
    return dict(value)


def validate_lineage(value: Any, k: int) -> dict[str, Any] | None:
    """Check a model file's ``lineage`` (module docstring); return it as a new dict, or None.

    Parameters
    ----------
    value : dict or None
    k : int
        The primitive's number of features (``subset.features`` index them).

    Raises
    ------
    PrimitiveError
        Naming the field (``lineage.subset.features`` …) and what was expected.
    """
    if value is None:
        return None
    out = _object(value, "", LINEAGE_KEYS)
    for key in _REQUIRED:
        if key not in out:
            raise _err(key, "missing")
    parent = _object(out["parent"], "parent", ("path", "sha256", "run_id", "primitive_id", "cost"))
    if not any(key in parent for key in ("path", "sha256", "run_id", "primitive_id")):
        raise _err("parent", "names no parent (expected at least one of path, sha256, run_id, primitive_id)")
    if "path" in parent:
        _text(parent["path"], "parent.path")
    if "sha256" in parent and not (isinstance(parent["sha256"], str) and _SHA.fullmatch(parent["sha256"])):
        raise _err("parent.sha256", f"expected 64 lowercase hex digits, got {_short(parent['sha256'])}")
    for key in ("run_id", "primitive_id"):
        if key in parent:
            _count(parent[key], f"parent.{key}")
    cost = parent.get("cost")
    if cost is not None and (isinstance(cost, bool) or not isinstance(cost, (int, float)) or not math.isfinite(cost)):
        raise _err("parent.cost", f"expected a finite number or null, got {_short(cost)}")
    task = out["task"]
    if not isinstance(task, dict) or not isinstance(task.get("kind"), str):
        raise _err("task", f"expected the task file's object (with a text 'kind'), got {_short(task)}")
    try:
        size = len(json.dumps(task, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise _err("task", f"not plain finite JSON ({exc})") from None
    if size > MAX_TASK_CHARS:
        raise _err("task", f"{size:,} characters of JSON, more than the {MAX_TASK_CHARS:,} allowed")
    subset = _object(out["subset"], "subset", ("params", "order", "features", "with_basis"))
    for key in ("params", "order", "features", "with_basis"):
        if key not in subset:
            raise _err(f"subset.{key}", "missing")
    _text(subset["params"], "subset.params")
    if subset["order"] not in _ORDERS:
        raise _err("subset.order", f"is {_short(subset['order'])}, expected one of {_ORDERS}")
    feats = subset["features"]
    if not isinstance(feats, list) or len(feats) > k:
        raise _err("subset.features", f"expected a list of at most {k} feature indices, got {_short(feats)}")
    subset["features"] = [_count(f, f"subset.features[{i}]", k) for i, f in enumerate(feats)]
    if len(set(subset["features"])) != len(feats):
        raise _err("subset.features", f"repeats a feature: {_short(feats)}")
    if not isinstance(subset["with_basis"], bool):
        raise _err("subset.with_basis", f"expected true or false, got {_short(subset['with_basis'])}")
    _text(out["method"], "method")
    _count(out["seed"], "seed")
    for key in ("solver", "backend"):
        if key in out:
            _text(out[key], key)
    if "rollouts" in out:
        _count(out["rollouts"], "rollouts")
    if "accepted" in out:
        acc = _object(out["accepted"], "accepted", ("run_id", "time"))
        if "run_id" in acc:
            _count(acc["run_id"], "accepted.run_id")
        when = acc.get("time")
        if when is not None and (isinstance(when, bool) or not isinstance(when, (int, float))
                                 or not math.isfinite(when) or when < 0):
            raise _err("accepted.time", f"expected Unix seconds >= 0, got {_short(when)}")
        out["accepted"] = acc
    out["parent"], out["subset"], out["task"] = parent, subset, json.loads(json.dumps(task))
    return out
