"""The policy file: one versioned JSON document, validated and bounded on load like the model file.

=================  ==============================================================
key                value
=================  ==============================================================
``format``         ``"lsdp-studio/policy"``
``schema_version`` ``1`` (a newer version is refused: upgrade lsdp-studio)
``robot``          the robot the demonstrations were recorded on, or ``null``
``condition``      ``{"kind": "start"|"end"|"frame"|"values", "frame", "time"
                   [s], "labels": [m names], "units"}``
``features``       the cLSDP model file of the d demonstrations (shared features,
                   signs, θ with one column per demonstration, intercepts n × d;
                   see :mod:`app.core.model.file`), validated as a model file
``conditions``     d × m: each demonstration's condition (θ's column order)
``regression``     the fitted regression's parameters
                   (:meth:`~app.policy.regression.ConditionRegressor.to_dict`:
                   estimator, input/target standardisation; ridge: α, coef
                   P × m, intercept, noise_std, precision m × m; GP: amplitude,
                   length_scale, noise_level, X d × m, Y d × P), never a pickle
``selection``      which estimator and why: ``estimator``, ``picked_by``
                   (``auto``/``given``), ``lodo`` (leave-one-demonstration-out
                   relative residual per estimator tried)
``correction``     posture conditions: the metric of the exact-posture correction
                   (``parameters``, ``movement`` or ``demonstrations``,
                   :mod:`app.policy.correction`); ``null`` otherwise
``notes``          list of strings
=================  ==============================================================

Bounds (checked before any work): ≤ :data:`MAX_POLICY_BYTES` of text, the
model file's bounds on ``features`` (≤ 64 joints, ≤ 10 000 features, ≤ 1 000
demonstrations), ≤ 64 condition dimensions. Every error is a
:class:`~app.policy.validate.PolicyError` naming the field.
"""

from __future__ import annotations

import json
from typing import Any

from app.core import Primitive
from app.core.model.limits import MAX_CONTAINERS, MAX_VALUES, PrimitiveError, _check_finite_tree, _short
from app.policy.conditions import KINDS, MAX_CONDITION_DIMS, Condition, ConditionError
from app.policy.correction import METRICS
from app.policy.policy import Policy
from app.policy.regression import ConditionRegressor
from app.policy.validate import PolicyError, array, number, require

__all__ = ["FORMAT", "SCHEMA_VERSION", "MAX_POLICY_BYTES", "policy_to_dict", "policy_to_json",
           "policy_from_dict", "policy_from_json"]

FORMAT = "lsdp-studio/policy"
SCHEMA_VERSION = 1
#: Largest policy file read: the model file's 8 MiB for the features, as much again for the regression.
MAX_POLICY_BYTES = 24 * 2**20


def policy_to_dict(policy: Policy) -> dict[str, Any]:
    """The policy file as a JSON-ready dict."""
    return {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "robot": policy.robot,
        "condition": policy.condition.to_dict(),
        "features": policy.base.to_dict(),
        "conditions": policy.conditions.tolist(),
        "regression": policy.regressor.to_dict(),
        "selection": policy.selection,
        "correction": policy.correction,
        "notes": list(policy.notes),
    }


def policy_to_json(policy: Policy, indent: int | None = None) -> str:
    """Serialise (exact float round trip; never NaN)."""
    return json.dumps(policy_to_dict(policy), indent=indent, allow_nan=False)


def _parse(text: Any) -> Any:
    if not isinstance(text, (str, bytes, bytearray)):
        raise PolicyError(f"policy: expected JSON text, got {type(text).__name__}")
    if len(text) > MAX_POLICY_BYTES:
        raise PolicyError(f"policy: {len(text) / 2**20:.1f} MiB is larger than the "
                          f"{MAX_POLICY_BYTES / 2**20:.0f} MiB limit for a policy file")
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise PolicyError(f"policy: not UTF-8 text (byte {exc.start}); expected a JSON policy file") from None
    if text.count("[") + text.count("{") > 2 * MAX_CONTAINERS or text.count(",") >= 2 * MAX_VALUES:
        raise PolicyError("policy: more arrays or values than any policy file has")
    try:
        return json.loads(text)
    except RecursionError:
        raise PolicyError("policy: arrays/objects nested too deeply; not a policy file") from None
    except ValueError as exc:
        raise PolicyError(f"policy: not valid JSON ({_short(str(exc), 120)})") from None


def _condition(data: Any) -> Condition:
    if not isinstance(data, dict):
        raise PolicyError("field 'condition': expected an object")
    kind = require(data, "kind", "condition")
    if kind not in KINDS:
        raise PolicyError(f"field 'condition.kind': {_short(kind)}, expected one of {KINDS}")
    labels = require(data, "labels", "condition")
    if not isinstance(labels, list) or not all(isinstance(x, str) and len(x) <= 256 for x in labels):
        raise PolicyError("field 'condition.labels': expected a list of short strings")
    if not 1 <= len(labels) <= MAX_CONDITION_DIMS:
        raise PolicyError(f"field 'condition.labels': {len(labels)} dimensions, expected 1 … {MAX_CONDITION_DIMS}")
    frame, time = data.get("frame"), data.get("time")
    if frame is not None and (not isinstance(frame, str) or len(frame) > 256):
        raise PolicyError("field 'condition.frame': expected a frame name or null")
    if time is not None:
        time = number(time, "condition.time", minimum=0.0)
    units = data.get("units", "")
    if not isinstance(units, str) or len(units) > 32:
        raise PolicyError("field 'condition.units': expected a short string")
    try:
        return Condition(kind, frame=frame, time=time, labels=tuple(labels), units=units)
    except ConditionError as exc:
        raise PolicyError(f"field 'condition': {exc}") from None


def policy_from_dict(data: Any) -> Policy:
    """Build and validate a policy from its file's dict (PolicyError naming the field)."""
    if not isinstance(data, dict):
        raise PolicyError(f"policy: expected a JSON object, got {type(data).__name__}")
    fmt = require(data, "format")
    if fmt != FORMAT:
        hint = " (a model file: give it to lsdp export / check, or fit a policy with lsdp policy fit)" \
            if fmt == "lsdp-studio/primitive" else ""
        raise PolicyError(f"field 'format': is {_short(fmt)}, expected {FORMAT!r}{hint}")
    version = require(data, "schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise PolicyError(f"field 'schema_version': expected an integer, got {_short(version)}")
    if version > SCHEMA_VERSION:
        raise PolicyError(f"field 'schema_version': {version} is newer than this version of lsdp-studio "
                          f"reads ({SCHEMA_VERSION}); upgrade lsdp-studio")
    if version != SCHEMA_VERSION:
        raise PolicyError(f"field 'schema_version': {version} is not supported (expected {SCHEMA_VERSION})")
    robot = require(data, "robot")
    if robot is not None and (not isinstance(robot, str) or not robot or len(robot) > 256):
        raise PolicyError("field 'robot': expected a robot name or null")
    condition = _condition(require(data, "condition"))
    try:
        base = Primitive.from_dict(require(data, "features"))
    except PrimitiveError as exc:
        raise PolicyError(f"field 'features' (a cLSDP model file): {exc}") from None
    if base.method != "clsdp":
        raise PolicyError(f"field 'features': method {base.method!r}, a policy needs a cLSDP model")
    d, m = base.n_demos, len(condition.labels)
    if d < 2:
        raise PolicyError(f"field 'features': {d} demonstration(s), a policy needs at least 2")
    if condition.is_posture and m != base.n_joints:
        raise PolicyError(f"field 'condition.labels': a {condition.kind} posture has {base.n_joints} values, "
                          f"got {m}")
    C = array(require(data, "conditions"), "conditions", (d, m))
    reg_data = require(data, "regression")
    if not isinstance(reg_data, dict):
        raise PolicyError("field 'regression': expected an object")
    regressor = ConditionRegressor.from_dict(reg_data, m, base.n_features + base.n_joints, d)
    if regressor.estimator == "gp":
        try:  # its factorisation now: a file whose kernel cannot be factorised is refused on load
            regressor._gp()  # noqa: SLF001
        except (ValueError, ArithmeticError) as exc:  # numpy's LinAlgError is a ValueError
            raise PolicyError(f"field 'regression.params': the GP cannot be rebuilt from these "
                              f"hyper-parameters ({_short(str(exc), 80)})") from None
    selection = data.get("selection") or {}
    if not isinstance(selection, dict):
        raise PolicyError("field 'selection': expected an object")
    try:
        _check_finite_tree(selection, "field 'selection'")
    except PrimitiveError as exc:
        raise PolicyError(str(exc)) from None
    notes = data.get("notes") or []
    if not isinstance(notes, list) or not all(isinstance(x, str) for x in notes):
        raise PolicyError("field 'notes': expected a list of strings")
    correction = data.get("correction", "parameters" if condition.is_posture else None)
    if condition.is_posture and correction not in METRICS:
        raise PolicyError(f"field 'correction': {_short(correction)}, expected one of {METRICS}")
    if not condition.is_posture and correction is not None:
        raise PolicyError("field 'correction': only a start or end posture condition has one (expected null)")
    return Policy(base=base, condition=condition, conditions=C, regressor=regressor, selection=dict(selection),
                  robot=robot, notes=list(notes), correction=correction)


def policy_from_json(text: str | bytes) -> Policy:
    """Parse and validate a policy file (bounded before it is parsed; PolicyError naming the field)."""
    return policy_from_dict(_parse(text))
