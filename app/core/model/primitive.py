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

      q_i(t) = intercepts[i, j] + signs[i] · Σ_k theta[k, j] · ψ(t; centers[i, k], widths[i, k])

  with ``signs[i]`` = ±1 (all +1 when the file has no ``signs``: the paper's model).

Derivatives are analytic (the intercept drops out). For ``"dmp"`` the
trajectory is the open-loop rollout of the DMP stored under ``"dmp"``
(see :func:`app.core.model.rollout.dmp_rollout`); q, q̇, q̈ come from the rollout
on its internal grid, interpolated to the requested times.

The model file (its keys, the DMP's parameters, what loading checks) is
described in :mod:`app.core.model.file`, which reads it.

Bounds and the cost budget
--------------------------
Every number that sets an amount of work is checked against a bound *before*
any work is done (construction and loading alike), so a small file can never
make a reader or the dashboard hang or grow without limit:

=========================  ==================================================
what                       bound
=========================  ==================================================
model file (``from_json``) ≤ :data:`MAX_MODEL_BYTES` (8 MiB), ≤ 100 000 arrays
                           and objects, ≤ 2 000 000 values, nesting depth
                           ≤ :data:`MAX_DEPTH` (16)
joints n                   1 … :data:`MAX_JOINTS` (64); names ≤ 256 characters
features k                 0 … :data:`MAX_FEATURES` (10 000) per joint
demonstrations d           1 … :data:`MAX_DEMOS` (1 000)
``t_start``, ``t_end``     |t| ≤ :data:`MAX_ABS_TIME` (1e10 s), duration
                           ≤ :data:`MAX_DURATION` (86 400 s, a day)
``dmp.tau``                1e-3 s … :data:`MAX_DURATION`
``dmp.dt``                 :data:`MIN_DT` (1e-6 s) … 10 s
``dmp.substeps``           1 … :data:`MAX_SUBSTEPS` (1 000)
``dmp.n_basis`` (b)        1 … :data:`MAX_DMP_BASIS` (1 000)
``dmp.alpha_z, beta_z,     |value| ≤ 1e6
alpha_x``
=========================  ==================================================

On top of the bounds, :meth:`Primitive.evaluation_cost` estimates from the
shapes what evaluating q, q̇ and q̈ at 1 kHz over ``[t_start, t_end]`` costs
(:attr:`Primitive.reference_samples`: at least 1001, at most 20 001 times;
what the dashboard's limit check does), and a primitive
whose estimate exceeds :data:`COST_BUDGET_SECONDS` (2 s) or
:data:`COST_BUDGET_BYTES` (256 MB) is refused with a message naming the
fields that drive it. The estimate is a model, not a measurement (so the
refusal does not depend on the machine's load):

* RBF methods: 25 ns per basis-function value (samples × n × k per
  derivative, times d for a cLSDP primitive, whose d movements are each
  checked); evaluation runs in chunks of samples, so memory stays below
  ~100 MB whatever the shapes.
* DMP: the rollout grid has M = ⌈(max(t_end, t_0 + τ) − t_0) / dt⌉ steps of
  S sub-steps; 5 µs per step plus 40 ns per sub-step and feature
  (M · S · (b + n)), and 16 B per sub-step and feature plus 80 B per step and
  joint of memory. :meth:`Primitive.evaluate` refuses a time far beyond the
  domain whose rollout would exceed the same budget (naming ``t``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.fit.basis import rbf_design
from app.core.model.file import BASIS, FORMAT, SCHEMA_VERSION, check_header, parse_json
from app.core.model.ranking_file import validate_provenance  # rank's hook: order kind, stability, kept
from app.core.model.rollout import dmp_rollout

__all__ = [
    "Primitive",
    "PrimitiveError",
    "EvaluationCost",
    "SCHEMA_VERSION",
    "FORMAT",
    "BASIS",
    "METHODS",
    "MAX_MODEL_BYTES",
    "MAX_DEPTH",
    "MAX_JOINTS",
    "MAX_FEATURES",
    "MAX_DEMOS",
    "MAX_DURATION",
    "MAX_ABS_TIME",
    "MIN_DT",
    "MAX_SUBSTEPS",
    "MAX_DMP_BASIS",
    "REFERENCE_SAMPLES",
    "COST_BUDGET_SECONDS",
    "COST_BUDGET_BYTES",
]

FloatArray = NDArray[np.float64]

METHODS = ("lsdp", "clsdp", "ridge", "dmp")
COUPLINGS = ("joint", "demo")

from app.core.model.limits import (  # noqa: F401 (the bounds are part of this module's API)
    MAX_MODEL_BYTES, MAX_CONTAINERS, MAX_VALUES, MAX_DEPTH, MAX_JOINTS, MAX_NAME_CHARS, MAX_FEATURES,
    MAX_DEMOS, MAX_DURATION, MAX_ABS_TIME, MIN_DT, MAX_DT, MIN_TAU, MAX_SUBSTEPS, MAX_DMP_BASIS,
    MAX_DMP_GAIN, REFERENCE_RATE, REFERENCE_SAMPLES, MAX_REFERENCE_SAMPLES, COST_BUDGET_SECONDS,
    COST_BUDGET_BYTES, _RBF_SECONDS_PER_VALUE, _DMP_SECONDS_PER_STEP, _DMP_SECONDS_PER_FEATURE,
    _DMP_BYTES_PER_FEATURE, _DMP_BYTES_PER_STEP_JOINT, _CHUNK_VALUES, PrimitiveError, _validate_penalties,
    EvaluationCost, _BUDGET_TEXT, _jsonable, _check_finite_tree, _scalar, _integer, _short, _array,
    validate_dmp,
)
from app.core.model.lineage import validate_lineage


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
    penalties : dict or None
        How the λ's were given (relative or raw) and the scales that convert
        them exactly (:mod:`app.core.fit.scaling`); None when not recorded.
    signs : ndarray, shape (n,), or None
        Coupling "demo" only: each joint's sign (+1 or −1) in the model; None
        means all +1 (see :attr:`joint_signs`).
    lineage : dict or None
        Where an improved primitive came from (:mod:`app.core.model.lineage`).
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
    penalties: dict | None = None
    signs: FloatArray | None = None
    lineage: dict | None = None

    def __post_init__(self) -> None:
        self._validate()

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise PrimitiveError(f"field 'method': unknown method {_short(self.method)}, expected one of {METHODS}")
        if not isinstance(self.coupling, str) or self.coupling not in COUPLINGS:
            raise PrimitiveError(f"field 'coupling': unknown coupling {_short(self.coupling)}, expected one of {COUPLINGS}")
        expected_coupling = "demo" if self.method == "clsdp" else "joint"
        if self.coupling != expected_coupling:
            raise PrimitiveError(f"field 'coupling': method {self.method!r} needs coupling "
                                 f"{expected_coupling!r}, got {self.coupling!r}")
        if self.schema_version != SCHEMA_VERSION:
            raise PrimitiveError(f"field 'schema_version': {_short(self.schema_version)} is not supported "
                                 f"(this version reads {SCHEMA_VERSION})")

        names = self.joint_names
        if isinstance(names, str) or not isinstance(names, (list, tuple)) or len(names) == 0:
            raise PrimitiveError("field 'joint_names': expected a non-empty list of strings")
        if len(names) > MAX_JOINTS:
            raise PrimitiveError(f"field 'joint_names': {len(names)} joints, at most {MAX_JOINTS} are supported")
        if not all(isinstance(s, str) for s in names):
            raise PrimitiveError("field 'joint_names': every joint name must be a string")
        if any(len(s) > MAX_NAME_CHARS for s in names):
            raise PrimitiveError(f"field 'joint_names': a name is longer than {MAX_NAME_CHARS} characters")
        if len(set(names)) != len(names):
            raise PrimitiveError(f"field 'joint_names': names must be distinct, got {list(names)}")
        self.joint_names = tuple(names)
        n = len(names)

        self.t_start = _scalar(self.t_start, "t_start", minimum=-MAX_ABS_TIME, maximum=MAX_ABS_TIME)
        self.t_end = _scalar(self.t_end, "t_end", minimum=-MAX_ABS_TIME, maximum=MAX_ABS_TIME)
        if not self.t_end > self.t_start:
            raise PrimitiveError(f"field 't_end': {self.t_end} must be greater than t_start {self.t_start}")
        if not self.t_end - self.t_start <= MAX_DURATION:
            raise PrimitiveError(f"field 't_end': the time domain t_end - t_start = {self.t_end - self.t_start:g} s "
                                 f"is longer than a day ({MAX_DURATION:g} s)")
        self.lambda1 = _scalar(self.lambda1, "lambda1", minimum=0.0)
        self.lambda2 = _scalar(self.lambda2, "lambda2", minimum=0.0)

        centers = _array(self.centers, "centers", (n, None))
        k = centers.shape[1]
        if k > MAX_FEATURES:
            raise PrimitiveError(f"field 'centers': {k:,} features per joint, at most {MAX_FEATURES:,} are supported")
        self.centers = centers
        self.widths = _array(self.widths, "widths", (n, k))
        if not np.all(self.widths > 0):
            raise PrimitiveError("field 'widths': every width σ² must be > 0")
        intercepts = _array(self.intercepts, "intercepts", (n, None))
        d = intercepts.shape[1]
        if d < 1:
            raise PrimitiveError(f"field 'intercepts': has shape {intercepts.shape}, expected ({n}, d) with d >= 1")
        if d > MAX_DEMOS:
            raise PrimitiveError(f"field 'intercepts': {d:,} demonstrations, at most {MAX_DEMOS:,} are supported")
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
        self.penalties = _validate_penalties(self.penalties)
        self.lineage = validate_lineage(self.lineage, k)
        if self.signs is not None:
            if self.coupling != "demo":
                raise PrimitiveError(f"field 'signs': only coupling 'demo' has joint signs, "
                                     f"this primitive has coupling {self.coupling!r}")
            signs = _array(self.signs, "signs", (n,))
            if not np.all(np.abs(signs) == 1.0):
                raise PrimitiveError(f"field 'signs': expected {n} values, each +1 or -1, got "
                                     f"{_short(signs.tolist())}")
            self.signs = signs

        if self.method == "dmp":
            if self.dmp is None:
                raise PrimitiveError("field 'dmp': method 'dmp' needs the DMP parameters, got null")
            self.dmp = validate_dmp(self.dmp, n)
        elif self.dmp is not None:
            raise PrimitiveError(f"field 'dmp': must be null for method {self.method!r}")
        self._check_budget()

    def _check_budget(self) -> None:
        """Refuse a primitive whose reference evaluation is estimated over the budget."""
        cost = self.evaluation_cost()
        if cost.within_budget():
            return
        if self.method != "dmp":
            n, k = self.centers.shape
            d = f" × {self.n_demos} demonstrations" if self.coupling == "demo" and self.n_demos > 1 else ""
            raise PrimitiveError(
                f"field 'centers': {n} joints × {k:,} features{d} cost {cost.describe()} to evaluate "
                f"q, q̇, q̈ at {self.reference_samples:,} samples (1 kHz over t_start–t_end), over {_BUDGET_TEXT}")
        p = self.dmp or {}
        raise PrimitiveError(
            f"field '{self._dmp_cost_driver()}': this DMP's rollout needs {cost.steps:,} steps of "
            f"{p.get('substeps')} sub-steps (dmp.dt = {p.get('dt'):g} s, dmp.tau = {p.get('tau'):g} s, "
            f"t_end - t_start = {self.t_end - self.t_start:g} s, dmp.substeps = {p.get('substeps')}), "
            f"{cost.describe()}, over {_BUDGET_TEXT}")

    def _dmp_cost_driver(self) -> str:
        """The DMP field most responsible for a large cost (relative to typical values)."""
        p = self.dmp or {}
        span = max(self.t_end - self.t_start, float(p["tau"]))
        factors = {
            "dmp.substeps": int(p["substeps"]) / 10.0,
            "dmp.dt": 2e-3 / float(p["dt"]),
            "dmp.tau" if float(p["tau"]) >= self.t_end - self.t_start else "t_end": span / 10.0,
            "dmp.n_basis": (int(np.asarray(p["basis_centers"]).shape[0]) + self.n_joints) / 20.0,
        }
        return max(factors, key=lambda key: factors[key])

    # ------------------------------------------------------------------ cost
    @property
    def reference_samples(self) -> int:
        """Samples of the reference evaluation: the limit check's 1 kHz grid over the domain.

        ``ceil(1000 · (t_end − t_start)) + 1``, at least :data:`REFERENCE_SAMPLES`
        (1001), at most 20 001.
        """
        span = (self.t_end - self.t_start) * REFERENCE_RATE
        return int(min(MAX_REFERENCE_SAMPLES, max(REFERENCE_SAMPLES, math.ceil(span) + 1)))

    def evaluation_cost(self, n_samples: int | None = None, t_max: float | None = None) -> EvaluationCost:
        """Estimated cost of evaluating q, q̇ and q̈ at ``n_samples`` times.

        Parameters
        ----------
        n_samples : int, optional
            Number of evaluation times N (default :attr:`reference_samples`).
        t_max : float, optional
            Latest time asked for [s] (default ``t_end``); it sets the length
            of a DMP's rollout.

        Returns
        -------
        EvaluationCost
            From the shapes alone, by the cost model of the module docstring.
        """
        n = self.n_joints
        if n_samples is None:
            n_samples = self.reference_samples
        if self.method != "dmp":
            # every movement is checked: a cLSDP primitive evaluates its basis once per demonstration
            movements = self.n_demos if self.coupling == "demo" else 1
            values = 3 * int(n_samples) * n * int(self.centers.shape[1]) * movements
            chunk = min(int(n_samples), max(1, _CHUNK_VALUES // max(1, n * self.centers.shape[1])))
            memory = 6 * 8 * chunk * n * max(1, self.centers.shape[1]) + 3 * 8 * int(n_samples) * n
            return EvaluationCost(seconds=values * _RBF_SECONDS_PER_VALUE, bytes=int(memory))
        p = self.dmp or {}
        t0, tau, dt = float(p["t_start"]), float(p["tau"]), float(p["dt"])
        sub, b = int(p["substeps"]), int(np.asarray(p["basis_centers"]).shape[0])
        t_hi = self.t_end if t_max is None else max(float(t_max), self.t_end)
        span = max(t_hi - t0, tau)
        steps = max(int(math.ceil(span / dt - 1e-9)), 1) if math.isfinite(span / dt) else 2**62
        features = float(steps) * sub * (b + n)
        seconds = 3 * (steps * _DMP_SECONDS_PER_STEP + features * _DMP_SECONDS_PER_FEATURE)
        memory = (features * _DMP_BYTES_PER_FEATURE + float(steps) * n * _DMP_BYTES_PER_STEP_JOINT
                  + 3 * 8 * 20 * float(n_samples) * n)
        return EvaluationCost(seconds=seconds, bytes=int(min(memory, 2.0**62)), steps=steps)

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
        try:
            r = validate_provenance(r, k)
        except ValueError as exc:
            raise PrimitiveError(str(exc)) from None
        self.ranking = {**r, "order": order_list, "entry_lambda1": entries}

    # ------------------------------------------------------------------ sizes
    @property
    def joint_signs(self) -> FloatArray:
        """Joint i's sign in the model (n,): ``signs``, or all +1 when there are none."""
        return np.ones(self.n_joints) if self.signs is None else self.signs.copy()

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
    def design(self, t: Any, derivative: int = 0) -> FloatArray:
        """Each joint's features at times ``t`` [s], times the joint's sign: (n, N, k).

        ``design(t, d)[i] @ theta[:, c]`` is joint i's d-th derivative without
        the intercept (c as in the model above), for re-fitting θ on these
        features. The whole (n, N, k) array is built (unlike :meth:`evaluate`).
        """
        blocks = rbf_design(np.asarray(t, dtype=float), self.centers, self.widths, derivative)
        if self.signs is not None:
            blocks *= self.signs[:, None, None]
        return blocks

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
            if tt.size and float(tt.max()) > self.t_end:
                cost = self.evaluation_cost(tt.shape[0], t_max=float(tt.max()))
                if not cost.within_budget():
                    raise PrimitiveError(
                        f"t: evaluating this DMP up to t = {float(tt.max()):g} s needs a rollout of "
                        f"{cost.steps:,} steps ({cost.describe()}), over {_BUDGET_TEXT}")
            return dmp_rollout(self.dmp, tt, derivative=derivative)  # type: ignore[arg-type]
        k = self.centers.shape[1]
        out = np.zeros((tt.shape[0], n))
        if k:
            chunk = max(1, _CHUNK_VALUES // (n * k))  # samples per block: bounded memory for any N
            centers, widths = self.centers.ravel(), self.widths.ravel()
            for lo in range(0, tt.shape[0], chunk):
                block = tt[lo:lo + chunk]
                psi = rbf_design(block, centers, widths, derivative=derivative).reshape(block.shape[0], n, k)
                if self.coupling == "joint":
                    out[lo:lo + chunk] = np.einsum("Nik,ki->Ni", psi, self.theta)
                else:
                    out[lo:lo + chunk] = psi @ self.theta[:, demo]
                    if self.signs is not None:
                        out[lo:lo + chunk] *= self.signs
        if derivative == 0:
            out = out + self.intercepts[:, demo if self.coupling == "demo" else 0]
        return out

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """The model file as a plain JSON-ready dict (see :mod:`app.core.model.file`)."""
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
            "penalties": None if self.penalties is None else dict(self.penalties),
            **({} if self.signs is None else {"signs": self.signs.tolist()}),
            **({} if self.lineage is None else {"lineage": _jsonable(self.lineage, "lineage")}),
        }

    def to_json(self, indent: int | None = None) -> str:
        """Serialise to the JSON model file (exact float round trip)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: Any) -> Primitive:
        """Build from a model-file dict, validating it (:class:`PrimitiveError` naming the field)."""
        version = check_header(data)
        return cls(
            method=data["method"],
            joint_names=tuple(data["joint_names"]),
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
            penalties=data.get("penalties"),
            signs=data.get("signs"),
            lineage=data.get("lineage"),
        )

    @classmethod
    def from_json(cls, text: str | bytes) -> Primitive:
        """Parse and validate a JSON model file (:class:`PrimitiveError` naming the field).

        The text is bounded before it is parsed (:func:`app.core.model.file.parse_json`),
        so any input costs bounded memory and time and ends either in a
        primitive or in a :class:`PrimitiveError`.
        """
        return cls.from_dict(parse_json(text))

    # ------------------------------------------------------------------ comparison
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Primitive):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
