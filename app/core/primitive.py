"""The learned movement primitive and its versioned JSON model file.

A :class:`Primitive` is what every estimator in :mod:`app.core` produces
(``model.primitive_``), independent of the estimator that made it. It
evaluates joint positions q, velocities q̇ and accelerations q̈ at any time t
(also between the training samples) and serialises to one JSON document that
the dashboard, the CLI and a robot controller load.

Model
-----
For the RBF methods (``"lsdp"``, ``"clsdp"``, ``"ridge"``) with squared
exponential features ψ(t; μ, σ²) = exp(−(t − μ)² / (2σ²)):

* coupling ``"joint"`` (LSDP, ridge; θ column i is joint i)::

      q_i(t) = intercepts[i, 0] + Σ_k theta[k, i] · ψ(t; centers[i, k], widths[i, k])

* coupling ``"demo"`` (cLSDP; θ column j is demonstration j, shared by all joints)::

      q_i(t) = intercepts[i, j] + Σ_k theta[k, j] · ψ(t; centers[i, k], widths[i, k])

Derivatives are analytic (the intercept drops out). For ``"dmp"`` the
trajectory is the open-loop rollout of the DMP stored under ``"dmp"``
(see :func:`app.core.baselines.dmp_rollout`); q, q̇, q̈ come from the rollout
on its internal grid, interpolated to the requested times.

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
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.basis import rbf_design

__all__ = ["Primitive", "PrimitiveError", "SCHEMA_VERSION", "FORMAT", "BASIS", "METHODS"]

FloatArray = NDArray[np.float64]

SCHEMA_VERSION = 1
FORMAT = "lsdp-studio/primitive"
BASIS = "squared exponential"
METHODS = ("lsdp", "clsdp", "ridge", "dmp")
COUPLINGS = ("joint", "demo")

_REQUIRED = (
    "method",
    "joint_names",
    "t_start",
    "t_end",
    "lambda1",
    "lambda2",
    "centers",
    "widths",
    "theta",
    "intercepts",
    "coupling",
    "ranking",
    "metrics",
    "demonstrations",
    "dmp",
    "notes",
)

_DMP_ARRAYS = ("basis_centers", "basis_widths", "weights", "start", "start_velocity", "goal")
_DMP_SCALARS = ("tau", "alpha_z", "beta_z", "alpha_x", "dt", "t_start")


class PrimitiveError(ValueError):
    """A primitive (or its JSON model file) is malformed; the message names the field."""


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
    """Raise if any number inside a nested JSON-like value is NaN or infinite."""
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite_tree(v, f"{where}.{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_finite_tree(v, f"{where}[{i}]")
    elif isinstance(value, np.ndarray):
        if value.dtype.kind in "fc" and not np.all(np.isfinite(value)):
            raise PrimitiveError(f"{where}: contains a non-finite value (NaN or infinity)")
    elif isinstance(value, (float, np.floating)) and not math.isfinite(float(value)):
        raise PrimitiveError(f"{where}: is {value}, expected a finite number")


def _scalar(value: Any, name: str, *, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PrimitiveError(f"field '{name}': expected a number, got {type(value).__name__}")
    out = float(value)
    if not math.isfinite(out):
        raise PrimitiveError(f"field '{name}': is {out}, expected a finite number")
    if minimum is not None and out < minimum:
        raise PrimitiveError(f"field '{name}': is {out}, expected >= {minimum}")
    return out


def _integer(value: Any, name: str, *, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise PrimitiveError(f"field '{name}': expected an integer, got {value!r}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise PrimitiveError(f"field '{name}': is {out}, expected >= {minimum}")
    return out


def _array(value: Any, name: str, shape: tuple[int | None, ...]) -> FloatArray:
    """Parse ``value`` as a float array of ``shape`` (None = any length)."""
    try:
        arr = np.array(value, dtype=np.float64, order="C")
    except (TypeError, ValueError) as exc:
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


# --------------------------------------------------------------------------- the type


@dataclass(eq=False)
class Primitive:
    """A learned movement primitive: evaluate q, q̇, q̈ at any t; to/from JSON.

    Attributes
    ----------
    method : {"lsdp", "clsdp", "ridge", "dmp"}
        The estimator that produced it.
    joint_names : tuple of str, length n
        Joint names in column order.
    t_start, t_end : float
        The time domain it was trained on [s].
    lambda1, lambda2 : float
        Penalties of eq. (1) on the scale of eq. (1) (0 where not applicable).
    centers : ndarray, shape (n, k)
        Feature centres μ per joint [s] (LSDP/ridge: all rows equal).
    widths : ndarray, shape (n, k)
        Feature widths σ² per joint [s²].
    theta : ndarray, shape (k, m)
        Coefficients; m = n for coupling "joint", m = d for coupling "demo".
    intercepts : ndarray, shape (n, d)
        Offsets per joint (and per demonstration for cLSDP) [rad].
    coupling : {"joint", "demo"}
        How the columns of ``theta`` map (see the module docstring).
    ranking : dict or None
        ``{"order": [...], "entry_lambda1": [...], "source": "..."}``.
    metrics : dict
        Table-1 metrics and anything else numeric worth keeping.
    demonstrations : list of dict
        Provenance of the training data.
    dmp : dict or None
        DMP parameters when ``method == "dmp"``.
    notes : list of str
        Free-text remarks (resampling, clipping, ...).
    schema_version : int
        Always :data:`SCHEMA_VERSION` for objects built here.

    The constructor validates and converts the arrays to float64; a malformed
    primitive raises :class:`PrimitiveError` naming the field.
    """

    method: str
    joint_names: tuple[str, ...]
    t_start: float
    t_end: float
    lambda1: float
    lambda2: float
    centers: FloatArray
    widths: FloatArray
    theta: FloatArray
    intercepts: FloatArray
    coupling: str
    ranking: dict | None = None
    metrics: dict = field(default_factory=dict)
    demonstrations: list[dict] = field(default_factory=list)
    dmp: dict | None = None
    notes: list[str] = field(default_factory=list)
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        self._validate()

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise PrimitiveError(f"field 'method': unknown method {self.method!r}, expected one of {METHODS}")
        if not isinstance(self.coupling, str) or self.coupling not in COUPLINGS:
            raise PrimitiveError(f"field 'coupling': unknown coupling {self.coupling!r}, expected one of {COUPLINGS}")
        expected_coupling = "demo" if self.method == "clsdp" else "joint"
        if self.coupling != expected_coupling:
            raise PrimitiveError(f"field 'coupling': method {self.method!r} needs coupling "
                                 f"{expected_coupling!r}, got {self.coupling!r}")
        if self.schema_version != SCHEMA_VERSION:
            raise PrimitiveError(f"field 'schema_version': {self.schema_version!r} is not supported "
                                 f"(this version reads {SCHEMA_VERSION})")

        names = self.joint_names
        if isinstance(names, str) or not isinstance(names, (list, tuple)) or len(names) == 0:
            raise PrimitiveError("field 'joint_names': expected a non-empty list of strings")
        if not all(isinstance(s, str) for s in names):
            raise PrimitiveError("field 'joint_names': every joint name must be a string")
        if len(set(names)) != len(names):
            raise PrimitiveError(f"field 'joint_names': names must be distinct, got {list(names)}")
        self.joint_names = tuple(names)
        n = len(names)

        self.t_start = _scalar(self.t_start, "t_start")
        self.t_end = _scalar(self.t_end, "t_end")
        if not self.t_end > self.t_start:
            raise PrimitiveError(f"field 't_end': {self.t_end} must be greater than t_start {self.t_start}")
        self.lambda1 = _scalar(self.lambda1, "lambda1", minimum=0.0)
        self.lambda2 = _scalar(self.lambda2, "lambda2", minimum=0.0)

        centers = _array(self.centers, "centers", (n, None))
        k = centers.shape[1]
        self.centers = centers
        self.widths = _array(self.widths, "widths", (n, k))
        if np.any(self.widths <= 0):
            raise PrimitiveError("field 'widths': every width σ² must be > 0")
        intercepts = _array(self.intercepts, "intercepts", (n, None))
        d = intercepts.shape[1]
        if d < 1:
            raise PrimitiveError(f"field 'intercepts': has shape {intercepts.shape}, expected ({n}, d) with d >= 1")
        if self.coupling == "joint" and d != 1:
            raise PrimitiveError(f"field 'intercepts': has shape {intercepts.shape}, expected ({n}, 1) "
                                 "for coupling 'joint'")
        self.intercepts = intercepts
        m = n if self.coupling == "joint" else d
        self.theta = _array(self.theta, "theta", (k, m))

        if self.ranking is not None:
            self._validate_ranking(k)
        if not isinstance(self.metrics, dict):
            raise PrimitiveError("field 'metrics': expected an object (dict)")
        _check_finite_tree(self.metrics, "field 'metrics'")
        if not isinstance(self.demonstrations, (list, tuple)) or not all(
            isinstance(x, dict) for x in self.demonstrations
        ):
            raise PrimitiveError("field 'demonstrations': expected a list of objects (dicts)")
        self.demonstrations = list(self.demonstrations)
        for i, demo in enumerate(self.demonstrations):
            for key in ("start", "stop", "n_samples"):
                if key in demo and demo[key] is not None:
                    _integer(demo[key], f"demonstrations[{i}].{key}", minimum=0)
        if isinstance(self.notes, str) or not isinstance(self.notes, (list, tuple)) or not all(
            isinstance(x, str) for x in self.notes
        ):
            raise PrimitiveError("field 'notes': expected a list of strings")
        self.notes = list(self.notes)

        if self.method == "dmp":
            if self.dmp is None:
                raise PrimitiveError("field 'dmp': method 'dmp' needs the DMP parameters, got null")
            self.dmp = self._validate_dmp(self.dmp, n)
        elif self.dmp is not None:
            raise PrimitiveError(f"field 'dmp': must be null for method {self.method!r}")

    def _validate_ranking(self, k: int) -> None:
        r = self.ranking
        if not isinstance(r, dict):
            raise PrimitiveError("field 'ranking': expected an object (dict) or null")
        for key in ("order", "entry_lambda1"):
            if key not in r:
                raise PrimitiveError(f"field 'ranking.{key}': missing")
        order = r["order"]
        if not isinstance(order, (list, tuple, np.ndarray)):
            raise PrimitiveError("field 'ranking.order': expected a list of feature indices")
        order_list = [_integer(v, f"ranking.order[{i}]", minimum=0) for i, v in enumerate(order)]
        if any(v >= k for v in order_list):
            raise PrimitiveError(f"field 'ranking.order': feature index out of range (k = {k})")
        entry = r["entry_lambda1"]
        if not isinstance(entry, (list, tuple, np.ndarray)) or len(entry) != len(order_list):
            raise PrimitiveError(f"field 'ranking.entry_lambda1': expected {len(order_list)} numbers "
                                 "(one per entry of ranking.order)")
        entries = [_scalar(v, f"ranking.entry_lambda1[{i}]", minimum=0.0) for i, v in enumerate(entry)]
        _check_finite_tree(r, "field 'ranking'")
        from app.core.ranking import validate_provenance  # rank's hook: order kind, stability, kept

        try:
            r = validate_provenance(r, k)
        except ValueError as exc:
            raise PrimitiveError(str(exc)) from None
        self.ranking = {**r, "order": order_list, "entry_lambda1": entries}

    @staticmethod
    def _validate_dmp(params: Any, n: int) -> dict:
        if not isinstance(params, dict):
            raise PrimitiveError("field 'dmp': expected an object (dict)")
        for key in (*_DMP_SCALARS, *_DMP_ARRAYS, "substeps"):
            if key not in params:
                raise PrimitiveError(f"field 'dmp.{key}': missing")
        out = dict(params)
        for key in _DMP_SCALARS:
            out[key] = _scalar(params[key], f"dmp.{key}")
        for key in ("tau", "alpha_z", "alpha_x", "dt"):
            if out[key] <= 0:
                raise PrimitiveError(f"field 'dmp.{key}': is {out[key]}, expected > 0")
        out["substeps"] = _integer(params["substeps"], "dmp.substeps", minimum=1)
        c = _array(params["basis_centers"], "dmp.basis_centers", (None,))
        b = c.shape[0]
        if b < 1:
            raise PrimitiveError("field 'dmp.basis_centers': needs at least one basis function")
        out["basis_centers"] = c
        out["basis_widths"] = _array(params["basis_widths"], "dmp.basis_widths", (b,))
        if np.any(out["basis_widths"] <= 0):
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

    # ------------------------------------------------------------------ sizes
    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return len(self.joint_names)

    @property
    def n_features(self) -> int:
        """Number of features k (for a DMP: basis functions per joint)."""
        if self.method == "dmp" and self.dmp is not None:
            return int(np.asarray(self.dmp["basis_centers"]).shape[0])
        return int(self.centers.shape[1])

    @property
    def n_demos(self) -> int:
        """Number of demonstrations d the primitive encodes (1 unless cLSDP)."""
        return int(self.intercepts.shape[1])

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: Any, derivative: int = 0, demo: int = 0) -> FloatArray:
        """Joint positions (or their time derivatives) at times ``t``.

        Parameters
        ----------
        t : array_like, shape (N,) or scalar
            Times in seconds; any values (also between samples, also outside
            ``[t_start, t_end]``, where the RBF model extrapolates and a DMP
            holds its start state before ``t_start``).
        derivative : {0, 1, 2}
            0 → q [rad], 1 → q̇ [rad/s], 2 → q̈ [rad/s²].
        demo : int
            Which demonstration's primitive (cLSDP only; 0 otherwise).

        Returns
        -------
        ndarray, shape (N, n)
        """
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if tt.ndim != 1:
            raise ValueError(f"t: expected a 1-D array of times, got shape {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise ValueError("t: contains a non-finite value")
        if derivative not in (0, 1, 2):
            raise ValueError(f"derivative: expected 0, 1 or 2, got {derivative!r}")
        if isinstance(demo, bool) or not isinstance(demo, (int, np.integer)) or not 0 <= demo < self.n_demos:
            raise ValueError(f"demo: expected an integer in [0, {self.n_demos}), got {demo!r}")
        n = self.n_joints
        if self.method == "dmp":
            from app.core.baselines import dmp_rollout  # lazy: baselines imports this module

            return dmp_rollout(self.dmp, tt, derivative=derivative)  # type: ignore[arg-type]
        k = self.centers.shape[1]
        out = np.zeros((tt.shape[0], n))
        if k:
            psi = rbf_design(tt, self.centers.ravel(), self.widths.ravel(), derivative=derivative)
            psi = psi.reshape(tt.shape[0], n, k)
            if self.coupling == "joint":
                out = np.einsum("Nik,ki->Ni", psi, self.theta)
            else:
                out = psi @ self.theta[:, demo]
        if derivative == 0:
            out = out + self.intercepts[:, demo if self.coupling == "demo" else 0]
        return out

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """The model file as a plain JSON-ready dict (see the module docstring)."""
        return {
            "format": FORMAT,
            "schema_version": int(self.schema_version),
            "basis": BASIS,
            "method": self.method,
            "coupling": self.coupling,
            "joint_names": list(self.joint_names),
            "t_start": float(self.t_start),
            "t_end": float(self.t_end),
            "lambda1": float(self.lambda1),
            "lambda2": float(self.lambda2),
            "centers": self.centers.tolist(),
            "widths": self.widths.tolist(),
            "theta": self.theta.tolist(),
            "intercepts": self.intercepts.tolist(),
            "ranking": _jsonable(self.ranking, "ranking"),
            "metrics": _jsonable(self.metrics, "metrics"),
            "demonstrations": _jsonable(self.demonstrations, "demonstrations"),
            "dmp": _jsonable(self.dmp, "dmp"),
            "notes": list(self.notes),
        }

    def to_json(self, indent: int | None = None) -> str:
        """Serialise to the JSON model file (exact float round trip)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: Any) -> Primitive:
        """Build from a model-file dict, validating it (:class:`PrimitiveError` naming the field)."""
        if not isinstance(data, dict):
            raise PrimitiveError(f"primitive: expected a JSON object, got {type(data).__name__}")
        if "format" not in data:
            raise PrimitiveError("field 'format': missing")
        if data["format"] != FORMAT:
            raise PrimitiveError(f"field 'format': is {data['format']!r}, expected {FORMAT!r}")
        if "schema_version" not in data:
            raise PrimitiveError("field 'schema_version': missing")
        version = data["schema_version"]
        if isinstance(version, bool) or not isinstance(version, int):
            raise PrimitiveError(f"field 'schema_version': expected an integer, got {version!r}")
        if version > SCHEMA_VERSION:
            raise PrimitiveError(f"field 'schema_version': {version} is newer than this version of "
                                 f"lsdp-studio reads ({SCHEMA_VERSION}); upgrade lsdp-studio")
        if version != SCHEMA_VERSION:
            raise PrimitiveError(f"field 'schema_version': {version} is not supported (expected {SCHEMA_VERSION})")
        if "basis" not in data:
            raise PrimitiveError("field 'basis': missing")
        if data["basis"] != BASIS:
            raise PrimitiveError(f"field 'basis': is {data['basis']!r}, expected {BASIS!r}")
        for key in _REQUIRED:
            if key not in data:
                raise PrimitiveError(f"field '{key}': missing")
        joint_names = data["joint_names"]
        if isinstance(joint_names, str) or not isinstance(joint_names, (list, tuple)):
            raise PrimitiveError("field 'joint_names': expected a list of strings")
        return cls(
            method=data["method"],
            joint_names=tuple(joint_names),
            t_start=data["t_start"],
            t_end=data["t_end"],
            lambda1=data["lambda1"],
            lambda2=data["lambda2"],
            centers=data["centers"],
            widths=data["widths"],
            theta=data["theta"],
            intercepts=data["intercepts"],
            coupling=data["coupling"],
            ranking=dict(data["ranking"]) if isinstance(data["ranking"], dict) else data["ranking"],
            metrics=data["metrics"] if not isinstance(data["metrics"], dict) else dict(data["metrics"]),
            demonstrations=data["demonstrations"],
            dmp=data["dmp"],
            notes=data["notes"],
            schema_version=version,
        )

    @classmethod
    def from_json(cls, text: str | bytes) -> Primitive:
        """Parse and validate a JSON model file (:class:`PrimitiveError` naming the field)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise PrimitiveError(f"primitive: not valid JSON ({exc})") from None
        return cls.from_dict(data)

    # ------------------------------------------------------------------ comparison
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Primitive):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
