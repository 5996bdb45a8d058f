"""Reading the versioned JSON model file of a :class:`~app.core.model.primitive.Primitive`.

:meth:`Primitive.from_json` bounds and parses the text here (:func:`parse_json`),
checks the document's header here (:func:`check_header`), and then builds the
primitive, whose constructor validates the fields.

The model file (schema version 1)
---------------------------------
One JSON object; all times in seconds, angles in radians, widths σ² in s².
Floats are written with Python's shortest round-trip ``repr``, so
``Primitive.from_json(p.to_json())`` reproduces every number bit for bit.
NaN and infinity are never written (a metric that has no finite value is
written as ``null``).

====================  ==========================================================
key                   value
====================  ==========================================================
``format``            ``"lsdp-studio/primitive"``
``schema_version``    ``1`` (a file with a newer version is refused)
``basis``             ``"squared exponential"``: ψ(t) = exp(−(t − μ)²/(2σ²))
``method``            ``"lsdp"`` | ``"clsdp"`` | ``"ridge"`` | ``"dmp"``
``coupling``          ``"joint"`` (lsdp, ridge, dmp) or ``"demo"`` (clsdp)
``joint_names``       list of n distinct strings, in column order
``t_start, t_end``    training domain [s], ``t_end > t_start``
``lambda1, lambda2``  penalties of eq. (1), ``>= 0`` (0 where not applicable)
``centers``           n × k nested list, μ per joint and feature [s]
``widths``            n × k nested list, σ² per joint and feature [s²], ``> 0``
``theta``             k × m nested list; m = n (coupling joint) or d (coupling demo)
``intercepts``        n × d nested list [rad]; d = 1 unless coupling demo
``ranking``           ``null`` or ``{"order": [feature index, ...],
                      "entry_lambda1": [λ1 at which each enters, ...],
                      "source": "..."}`` (extra keys are kept)
``metrics``           object of numbers / lists / strings, e.g. ``n_parameters``,
                      ``residual_norm``, ``velocity_norm``, ``acceleration_norm``
``demonstrations``    list of provenance objects: ``source``, ``recording_id``,
                      ``start``, ``stop`` (sample indices), ``n_samples``
``dmp``               ``null``, or for ``"dmp"`` the DMP parameters (below)
``notes``             list of strings (e.g. "demonstrations resampled to 500 samples")
``penalties``         optional (absent or ``null`` in older files): which λ's the
                      user gave, ``{"mode": "relative"|"raw", "lambda1_relative",
                      "lambda2_relative", "lambda1_max", "time_scale"}``;
                      ``lambda1``/``lambda2`` above are always eq. (1)'s raw
                      values, ``lambda1 = lambda1_relative · lambda1_max`` and
                      ``lambda2 = lambda2_relative · time_scale⁴`` (see
                      :mod:`app.core.fit.scaling`)
``signs``             optional, coupling ``"demo"`` only (absent or ``null``: all
                      +1): n values, each +1 or −1, joint i's sign in the model
                      above (cLSDP's canonical joint signs, which make the fit
                      invariant to flipping a joint; see ``CoupledLSDP``)
``lineage``           optional (absent in files not made by policy search): the
                      parent, task, subset, method and seed of an improved
                      primitive, validated on load (:mod:`app.core.model.lineage`)
====================  ==========================================================

For ``"dmp"`` the RBF arrays are empty (k = 0: ``centers`` and ``widths`` are
n empty lists, ``theta`` is ``[]``, ``intercepts`` is n × 1 zeros) and ``dmp``
holds the discrete (Ijspeert-style) DMP::

    τ² ÿ = α_z (β_z (g − y) − τ ẏ) + f(x),    τ ẋ = −α_x x,  x(t_start) = 1,
    f(x) = x · Σ_b w_b φ_b(x) / Σ_b φ_b(x),     φ_b(x) = exp(−h_b (x − c_b)²)

with keys ``tau`` [s], ``alpha_z``, ``beta_z``, ``alpha_x`` (dimensionless),
``basis_centers`` c (b,), ``basis_widths`` h (b,) (phase units, ``> 0``),
``weights`` w (b × n, rad), ``start`` y(t_start) (n,), ``start_velocity``
ẏ(t_start) (n,) [rad/s], ``goal`` g (n,), ``dt`` (> 0, the sample step of the
rollout grid [s]), ``substeps`` (integer ≥ 1, integration steps per ``dt``),
``t_start`` [s] (the time at which x = 1) and ``n_basis`` (= b).

Loading validates everything above and raises :class:`PrimitiveError` (a
``ValueError``) naming the offending field: wrong format or basis, a wrong or
newer schema version, a missing field, a wrong shape, a non-finite value, an
unknown method or coupling.

"""

from __future__ import annotations

import json
from typing import Any

from app.core.model.limits import (MAX_CONTAINERS, MAX_DEPTH, MAX_MODEL_BYTES, MAX_VALUES, PrimitiveError,
                                   _check_document, _precheck_sizes, _short)

__all__ = ["SCHEMA_VERSION", "FORMAT", "BASIS", "REQUIRED", "parse_json", "check_header"]

SCHEMA_VERSION = 1
FORMAT = "lsdp-studio/primitive"
BASIS = "squared exponential"

#: Keys every model file has (besides ``format``, ``schema_version``, ``basis``).
REQUIRED = ("method", "joint_names", "t_start", "t_end", "lambda1", "lambda2", "centers", "widths", "theta",
            "intercepts", "coupling", "ranking", "metrics", "demonstrations", "dmp", "notes")


def parse_json(text: Any) -> Any:
    """The JSON document of a model file, bounded before it is parsed.

    Size, number of arrays / objects and of values are checked on the text
    (see "Bounds" in :mod:`app.core.model.primitive`), so any input costs bounded
    memory and time; anything that is not such a document is a
    :class:`PrimitiveError`.
    """
    if not isinstance(text, (str, bytes, bytearray)):
        raise PrimitiveError(f"primitive: expected JSON text, got {type(text).__name__}")
    if len(text) > MAX_MODEL_BYTES:
        raise PrimitiveError(f"primitive: {len(text) / 2**20:.1f} MiB is larger than the "
                             f"{MAX_MODEL_BYTES / 2**20:.0f} MiB limit for a model file")
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise PrimitiveError(f"primitive: not UTF-8 text (byte {exc.start}); expected a JSON model file") from None
    containers = text.count("[") + text.count("{")
    if containers > MAX_CONTAINERS:
        raise PrimitiveError(f"primitive: {containers:,} arrays/objects, more than the {MAX_CONTAINERS:,} "
                             "a model file can have")
    if text.count(",") >= MAX_VALUES:
        raise PrimitiveError(f"primitive: more than {MAX_VALUES:,} values; not a model file "
                             "(or one far larger than any primitive)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise PrimitiveError(f"primitive: not valid JSON ({exc})") from None
    except RecursionError:
        raise PrimitiveError(f"primitive: arrays/objects nested too deeply (more than {MAX_DEPTH} "
                             "levels); not a model file") from None
    except ValueError as exc:  # e.g. an integer literal of more than 4300 digits
        raise PrimitiveError(f"primitive: not valid JSON ({_short(str(exc), 120)})") from None


def check_header(data: Any) -> int:
    """Check a model-file dict before its fields are read; returns its schema version.

    The cheap size bounds first (a huge array is refused before it is
    walked), then the document's shape, ``format``, ``schema_version``,
    ``basis``, the required keys and that ``joint_names`` is a list.
    """
    if not isinstance(data, dict):
        raise PrimitiveError(f"primitive: expected a JSON object, got {type(data).__name__}")
    _precheck_sizes(data)
    _check_document(data)
    if "format" not in data:
        raise PrimitiveError("field 'format': missing")
    if data["format"] != FORMAT:
        raise PrimitiveError(f"field 'format': is {_short(data['format'])}, expected {FORMAT!r}")
    if "schema_version" not in data:
        raise PrimitiveError("field 'schema_version': missing")
    version = data["schema_version"]
    if isinstance(version, bool) or not isinstance(version, int):
        raise PrimitiveError(f"field 'schema_version': expected an integer, got {_short(version)}")
    if version > SCHEMA_VERSION:
        raise PrimitiveError(f"field 'schema_version': {_short(version)} is newer than this version of "
                             f"lsdp-studio reads ({SCHEMA_VERSION}); upgrade lsdp-studio")
    if version != SCHEMA_VERSION:
        raise PrimitiveError(f"field 'schema_version': {version} is not supported (expected {SCHEMA_VERSION})")
    if "basis" not in data:
        raise PrimitiveError("field 'basis': missing")
    if data["basis"] != BASIS:
        raise PrimitiveError(f"field 'basis': is {_short(data['basis'])}, expected {BASIS!r}")
    for key in REQUIRED:
        if key not in data:
            raise PrimitiveError(f"field '{key}': missing")
    names = data["joint_names"]
    if isinstance(names, str) or not isinstance(names, (list, tuple)):
        raise PrimitiveError("field 'joint_names': expected a list of strings")
    return version
