"""Table-1 metrics, the smoothness frontier, and joint-limit checks.

Definitions (t in seconds, q in radians, all norms Frobenius over the N × n
window of samples):

* **parameters** (:func:`n_parameters`) — non-zero parameters as the paper
  counts them: LSDP ``k × n`` (k non-zero rows of θ; intercepts not counted),
  cLSDP ``k`` (non-zero rows of θ, independent of the DoF), l2-regularised
  regression ``(k + 1) × n`` (features plus the intercept) and DMP
  ``(n_basis + 1) × n`` (weights plus the goal), which is the paper's "11 × 7"
  for both baselines. :func:`parameter_label` gives the "k × n" text.
* **velocity norm** ‖q̂̇‖_F = ‖Ψ̇θ‖_F and **acceleration norm** ‖q̂̈‖_F = ‖Ψ̈θ‖_F
  at the sample times: analytic (``Primitive.evaluate(derivative=1, 2)``) for
  the RBF models; for a DMP by second-order finite differences of the rollout
  positions at the sample times (``numpy.gradient``, edge order 2) — the
  paper's convention for DMPs (its rollouts' accelerations are measured, not
  modelled). ``derivative_method`` in :func:`table1` says which was used.
* **residual norm** ‖q − q̂‖_F.
* **frontier** — for a demonstration and a residual norm r, the least
  acceleration norm any trajectory within r of the data has. A cubic smoothing
  spline per joint with one common λ (:func:`scipy.interpolate.make_smoothing_spline`)
  is Pareto-optimal for ``‖q − g‖² + λ ∫ ‖g̈‖²``, so a sweep of λ traces it
  (:func:`frontier_curve`); :func:`frontier` finds, for each requested r, the
  λ whose residual equals r (bracketing, then regula falsi on log λ) and returns that spline's
  acceleration norm at the sample times. :func:`frontier_ratio` is a method's
  acceleration norm over the frontier at the method's own residual (1 = on the
  frontier; < 1 is possible only because the spline optimises the integral,
  not the sampled sum).
* **peaks** — max |q̇| and |q̈| per joint; :func:`check_limits` checks a
  primitive or arrays against position / velocity / acceleration limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import make_smoothing_spline

from app.core.model.primitive import Primitive
from app.core.model.validation import check_trajectory

__all__ = [
    "n_parameters",
    "parameter_label",
    "trajectory",
    "velocity_norm",
    "acceleration_norm",
    "residual_norm",
    "peak_velocity",
    "peak_acceleration",
    "table1",
    "FrontierCurve",
    "frontier_curve",
    "frontier",
    "frontier_ratio",
    "smoothing_spline_at",
    "LimitViolation",
    "LimitReport",
    "check_limits",
    "MAX_CHECK_SAMPLES",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- parameter counts


def _nonzero_rows(theta: FloatArray) -> int:
    if theta.size == 0:
        return 0
    return int(np.count_nonzero(np.any(theta != 0, axis=1)))


def n_parameters(primitive: Primitive) -> int:
    """Number of non-zero parameters as counted in the paper's Table 1 (see module doc)."""
    n = primitive.n_joints
    if primitive.method == "dmp":
        return (primitive.n_features + 1) * n
    k = _nonzero_rows(primitive.theta)
    if primitive.method == "clsdp":
        return k
    if primitive.method == "ridge":
        return (k + 1) * n
    return k * n


def parameter_label(primitive: Primitive) -> str:
    """The count as the paper prints it: ``"k × n"`` or ``"p"`` for cLSDP."""
    n = primitive.n_joints
    if primitive.method == "clsdp":
        return str(n_parameters(primitive))
    return f"{n_parameters(primitive) // n} × {n}"


# --------------------------------------------------------------------------- trajectory metrics


def _times(t: ArrayLike, min_samples: int = 3) -> FloatArray:
    tt = np.asarray(t, dtype=np.float64)
    if tt.ndim != 1 or tt.shape[0] < min_samples:
        raise ValueError(f"t: expected a 1-D array of at least {min_samples} times, got shape {tt.shape}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise ValueError("t: times must be finite and strictly increasing")
    return tt


def _primitive_times(primitive: Primitive, t: ArrayLike) -> FloatArray:
    """``t`` checked for ``primitive``: N ≥ 3 for a DMP (second-order finite differences), else N ≥ 2."""
    return _times(t, 3 if primitive.method == "dmp" else 2)


def trajectory(primitive: Primitive, t: ArrayLike, demo: int = 0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(q̂, q̇, q̈)`` at the sample times ``t`` as the metrics use them, each (N, n).

    ``t`` (N,) [s], strictly increasing, N ≥ 3 for a DMP (N ≥ 2 otherwise);
    ``demo`` selects a cLSDP primitive's demonstration. Units rad, rad/s,
    rad/s². Analytic for RBF models; finite differences of the rollout for a DMP.
    """
    tt = _primitive_times(primitive, t)
    qh = primitive.evaluate(tt, 0, demo)
    if primitive.method == "dmp":
        qd = np.gradient(qh, tt, axis=0, edge_order=2)
        qdd = np.gradient(qd, tt, axis=0, edge_order=2)
    else:
        qd = primitive.evaluate(tt, 1, demo)
        qdd = primitive.evaluate(tt, 2, demo)
    return qh, qd, qdd


def velocity_norm(primitive: Primitive, t: ArrayLike, demo: int = 0) -> float:
    """‖q̂̇‖_F at the sample times [rad/s] (analytic; finite differences for a DMP)."""
    return float(np.linalg.norm(trajectory(primitive, t, demo)[1]))


def acceleration_norm(primitive: Primitive, t: ArrayLike, demo: int = 0) -> float:
    """‖q̂̈‖_F at the sample times [rad/s²] (analytic; finite differences for a DMP)."""
    return float(np.linalg.norm(trajectory(primitive, t, demo)[2]))


def residual_norm(primitive: Primitive, t: ArrayLike, q: ArrayLike, demo: int = 0) -> float:
    """‖q − q̂‖_F [rad] over the samples ``q (N, n)`` at ``t (N,)``."""
    tt = _primitive_times(primitive, t)
    qq = np.asarray(q, dtype=np.float64)
    if qq.shape != (tt.shape[0], primitive.n_joints):
        raise ValueError(f"q: expected shape ({tt.shape[0]}, {primitive.n_joints}), got {qq.shape}")
    return float(np.linalg.norm(qq - primitive.evaluate(tt, 0, demo)))


def peak_velocity(primitive: Primitive, t: ArrayLike, demo: int = 0) -> FloatArray:
    """max_t |q̂̇_i(t)| per joint [rad/s], shape (n,)."""
    return np.max(np.abs(trajectory(primitive, t, demo)[1]), axis=0)


def peak_acceleration(primitive: Primitive, t: ArrayLike, demo: int = 0) -> FloatArray:
    """max_t |q̂̈_i(t)| per joint [rad/s²], shape (n,)."""
    return np.max(np.abs(trajectory(primitive, t, demo)[2]), axis=0)


def table1(primitive: Primitive, t: ArrayLike, q: ArrayLike, demo: int = 0) -> dict[str, Any]:
    """All Table-1 metrics of one primitive on one demonstration.

    Returns
    -------
    dict
        ``n_parameters`` (int), ``parameters`` (label), ``residual_norm``,
        ``velocity_norm``, ``acceleration_norm``, ``peak_velocity`` (n floats),
        ``peak_acceleration`` (n floats), ``derivative_method``
        ("analytic" or "finite differences").
    """
    qq = np.asarray(q, dtype=np.float64)
    qh, qd, qdd = trajectory(primitive, t, demo)
    if qq.shape != qh.shape:
        raise ValueError(f"q: expected shape {qh.shape}, got {qq.shape}")
    return {
        "n_parameters": n_parameters(primitive),
        "parameters": parameter_label(primitive),
        "residual_norm": float(np.linalg.norm(qq - qh)),
        "velocity_norm": float(np.linalg.norm(qd)),
        "acceleration_norm": float(np.linalg.norm(qdd)),
        "peak_velocity": np.max(np.abs(qd), axis=0).tolist(),
        "peak_acceleration": np.max(np.abs(qdd), axis=0).tolist(),
        "derivative_method": "finite differences" if primitive.method == "dmp" else "analytic",
    }


# --------------------------------------------------------------------------- the frontier


@dataclass(frozen=True)
class FrontierCurve:
    """A λ sweep of the common-λ cubic smoothing spline.

    Attributes
    ----------
    lam : ndarray, shape (L,)
        Smoothing parameters (increasing) [rad²/(rad²/s⁴·s) = s³].
    residual : ndarray, shape (L,)
        ‖q − g‖_F [rad] (non-decreasing in λ).
    acceleration : ndarray, shape (L,)
        ‖g̈‖_F at the sample times [rad/s²] (non-increasing in λ).
    velocity : ndarray, shape (L,)
        ‖ġ‖_F at the sample times [rad/s].
    """

    lam: FloatArray
    residual: FloatArray
    acceleration: FloatArray
    velocity: FloatArray


def _spline_norms(t: FloatArray, q: FloatArray, lam: float, spl: Any = None) -> tuple[float, float, float]:
    """(residual, acceleration, velocity) norms of the smoothing spline at ``lam`` (``spl`` if already fitted)."""
    if spl is None:
        spl = make_smoothing_spline(t, q, lam=lam)
    res = float(np.linalg.norm(q - spl(t)))
    vel = float(np.linalg.norm(spl(t, 1)))
    acc = float(np.linalg.norm(spl(t, 2)))
    return res, acc, vel


def frontier_curve(
    t: ArrayLike, q: ArrayLike, lams: ArrayLike | None = None, *, n_lams: int = 49,
    between: Callable[[], Any] | None = None,
) -> FrontierCurve:
    """Sweep the common smoothing λ and trace (residual, acceleration) of the spline.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    q : array_like, shape (N, n)
        Demonstration [rad].
    lams : array_like, optional
        λ values; default ``2e-6 · N · T³ · logspace(-6, 5, n_lams)`` (T the
        duration): the data term grows with N and λ carries units of s³, and
        on a 1 s, 500-sample serve this spans residuals from ~0 to beyond the
        straight line's (λ ≈ 1e-3 gives a residual of about 0.6 rad).
    n_lams : int
        Grid size when ``lams`` is not given.
    between : callable, optional
        Called before each λ's spline (~20 ms each on a serve): a caller on a
        background thread lets other work go first there.
    """
    tt, qq = check_trajectory(t, q, min_samples=3)
    if lams is None:
        span = float(tt[-1] - tt[0])
        grid = 2e-6 * tt.shape[0] * span**3 * np.logspace(-6.0, 5.0, n_lams)
    else:
        grid = np.sort(np.asarray(lams, dtype=np.float64))
        if grid.ndim != 1 or grid.size == 0 or np.any(grid <= 0):
            raise ValueError("lams: expected a non-empty 1-D array of positive values")
    rows = []
    for lam in grid:
        if between is not None:
            between()
        rows.append(_spline_norms(tt, qq, float(lam)))
    out = np.array(rows)
    return FrontierCurve(lam=grid, residual=out[:, 0], acceleration=out[:, 1], velocity=out[:, 2])


def _line_fit(t: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least-squares straight line per joint (the λ → ∞ limit of the spline): values, slopes."""
    a = np.column_stack([np.ones_like(t), t - t.mean()])
    coef, *_ = np.linalg.lstsq(a, q, rcond=None)
    return a @ coef, coef[1]


def _illinois(f: Any, a: float, fa: float, b: float, fb: float, *, ftol: float, max_iter: int = 100) -> float:
    """Root of ``f`` in the bracket [a, b] by regula falsi with the Illinois modification."""
    side = 0
    x = a
    for _ in range(max_iter):
        x = (a * fb - b * fa) / (fb - fa)
        fx = f(x)
        if abs(fx) <= ftol:
            return x
        if (fx >= 0) == (fb >= 0):
            b, fb = x, fx
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = x, fx
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(b - a) <= 1e-14 * max(1.0, abs(a)):
            break
    return x


def smoothing_spline_at(t: ArrayLike, q: ArrayLike, residual: float) -> dict[str, float]:
    """The common-λ smoothing spline whose residual norm equals ``residual``.

    The spline's residual grows monotonically with λ: a bracket is found by
    steps of a factor e³ in λ from a scale-aware guess (λ ∝ N T³), then refined
    by regula falsi (Illinois) on log residual vs log λ, which is nearly linear
    (typically 5–10 spline fits; relative residual error < 1e-9).

    Returns
    -------
    dict
        ``lam``, ``residual_norm``, ``acceleration_norm``, ``velocity_norm``.
        If ``residual`` is at or above the residual of the straight-line fit
        (λ → ∞), the straight line is returned (``lam`` = inf, acceleration 0).
        If it is below what λ = 1e-16·T³ reaches, that spline is returned.
    """
    tt, qq = check_trajectory(t, q, min_samples=3)
    r = float(residual)
    if not np.isfinite(r) or r < 0:
        raise ValueError(f"residual: expected a finite number >= 0, got {residual!r}")
    line, slopes = _line_fit(tt, qq)
    res_line = float(np.linalg.norm(qq - line))
    if r >= res_line:
        return {"lam": float("inf"), "residual_norm": res_line, "acceleration_norm": 0.0,
                "velocity_norm": float(np.linalg.norm(slopes) * math.sqrt(tt.shape[0]))}

    span = float(tt[-1] - tt[0])
    x_min, x_max = math.log(1e-16 * span**3), math.log(1e8 * span**3)

    fitted: dict[float, Any] = {}  # the last spline fitted (log λ -> spline): the answer is not fitted twice

    def gap(x: float) -> float:  # log residual mismatch, nearly linear in log λ
        fitted.clear()
        spl = fitted[x] = make_smoothing_spline(tt, qq, lam=math.exp(x))
        return math.log(max(float(np.linalg.norm(qq - spl(tt))), 1e-300)) - math.log(max(r, 1e-300))

    x = min(max(math.log(2e-6 * tt.shape[0] * span**3), x_min), x_max)
    fx = gap(x)
    step = 3.0 if fx < 0 else -3.0
    while True:
        x_next = min(max(x + step, x_min), x_max)
        f_next = gap(x_next)
        if (f_next >= 0) != (fx >= 0) or x_next in (x_min, x_max):
            break
        x, fx = x_next, f_next
    if (f_next >= 0) == (fx >= 0):  # ran into the end of the λ range
        x_best = x_next
    else:
        x_best = _illinois(gap, x, fx, x_next, f_next, ftol=1e-9)
    lam = math.exp(x_best)
    res, acc, vel = _spline_norms(tt, qq, lam, fitted.get(x_best))
    return {"lam": lam, "residual_norm": res, "acceleration_norm": acc, "velocity_norm": vel}


def frontier(t: ArrayLike, q: ArrayLike, residuals: ArrayLike | float) -> FloatArray | float:
    """The least acceleration norm [rad/s²] at each residual norm [rad].

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], strictly increasing, N ≥ 3.
    q : array_like, shape (N, n)
        Demonstration [rad].
    residuals : float or array_like, shape (R,)
        Residual norms ‖q − g‖_F [rad] at which to read the frontier.

    Returns
    -------
    float or ndarray, shape (R,)
        The frontier's acceleration norm at each residual (0 once the residual
        reaches the straight-line fit's).
    """
    r = np.asarray(residuals, dtype=np.float64)
    vals = np.array([smoothing_spline_at(t, q, float(x))["acceleration_norm"] for x in r.ravel()])
    if r.ndim == 0:
        return float(vals[0])
    return vals.reshape(r.shape)


def frontier_ratio(t: ArrayLike, q: ArrayLike, residual: float, acc: float) -> float:
    """``acc`` over the frontier's acceleration norm at ``residual`` (inf if the frontier is 0)."""
    best = float(frontier(t, q, residual))  # type: ignore[arg-type]
    if best <= 0:
        return float("inf") if acc > 0 else 1.0
    return float(acc) / best


# --------------------------------------------------------------------------- limit checks


#: Most time samples :func:`check_limits` evaluates (each costs q, q̇, q̈ for every joint).
MAX_CHECK_SAMPLES = 100_000


@dataclass(frozen=True)
class LimitViolation:
    """One joint exceeding one limit, or a non-finite value in one quantity of one joint.

    Attributes
    ----------
    joint : str
    quantity : {"position", "velocity", "acceleration"}
    side : {"lower", "upper", "non-finite"}
        "upper" for |q̇|, |q̈| limits; "non-finite" when the quantity is NaN
        or infinite somewhere (a failure whatever the limits).
    value : float
        The worst value reached (signed position; |q̇| or |q̈| for the others);
        for "non-finite" the first non-finite value (nan, inf or -inf).
    limit : float
        The limit (inf when the quantity has none; for "non-finite" the limit
        of that quantity on that joint, or inf).
    time : float
        First time the limit is exceeded (or the value is non-finite) [s].
    time_of_worst : float
        When ``value`` is reached [s].
    """

    joint: str
    quantity: str
    side: str
    value: float
    limit: float
    time: float
    time_of_worst: float

    def __str__(self) -> str:
        units = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s²"}[self.quantity]
        if self.side == "non-finite":
            return (f"{self.joint}: {self.quantity} is {self.value} (not a finite number) "
                    f"from t = {self.time:.3f} s; the primitive cannot be executed")
        rel = "below" if self.side == "lower" else "above"
        return (f"{self.joint}: {self.quantity} {self.value:.4g} {units} {rel} the limit "
                f"{self.limit:.4g} {units} (first at t = {self.time:.3f} s)")


@dataclass(frozen=True)
class LimitReport:
    """Result of :func:`check_limits`: ``ok`` and the violations (empty if ok)."""

    ok: bool
    violations: list[LimitViolation] = field(default_factory=list)
    checked: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return self.ok

    def summary(self) -> str:
        """One line per violation, or a pass message."""
        if self.ok:
            return "within limits (" + ", ".join(self.checked) + ")" if self.checked else "no limits given"
        return "\n".join(str(v) for v in self.violations)


def _limit_vector(value: Any, n: int, name: str) -> FloatArray | None:
    if value is None:
        return None
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number or {n} numbers ({exc})") from None
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name}: contains NaN")
    return arr


def check_limits(
    source: Primitive | ArrayLike | Sequence[ArrayLike],
    t: ArrayLike | None = None,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    vel_limits: ArrayLike | None = None,
    acc_limits: ArrayLike | None = None,
    *,
    joint_names: Sequence[str] | None = None,
    demo: int = 0,
    n_samples: int = 1001,
) -> LimitReport:
    """Check positions, velocities and accelerations against limits.

    A non-finite value (NaN or ±inf) anywhere in q, q̇ or q̈ is a failure
    (side "non-finite"), whether or not that quantity has a limit; every
    comparison is written as "not within the limit", so NaN can never pass.

    Parameters
    ----------
    source : Primitive, ndarray (N, n), or tuple (q, q̇, q̈)
        A primitive (evaluated analytically at ``t``), a position array
        (velocities and accelerations by finite differences), or the three
        arrays.
    t : array_like, shape (N,), optional
        Times [s]; required for arrays; for a primitive defaults to
        ``n_samples`` points over ``[t_start, t_end]``. At most
        :data:`MAX_CHECK_SAMPLES` (100 000) times, all finite.
    lower, upper : array_like (n,) or float, optional
        Position limits [rad].
    vel_limits, acc_limits : array_like (n,) or float, optional
        Limits on |q̇| [rad/s] and |q̈| [rad/s²]. ``None`` skips a check;
        ``inf`` entries skip a joint.
    joint_names : sequence of str, optional
        Names for the report (default the primitive's or "q1"...).
    demo : int
        Demonstration index of a cLSDP primitive.
    n_samples : int, default 1001
        Time samples over ``[t_start, t_end]`` when ``source`` is a primitive
        and ``t`` is None (2 … :data:`MAX_CHECK_SAMPLES`).

    Returns
    -------
    LimitReport
        ``ok`` and one :class:`LimitViolation` per (joint, quantity, side)
        exceeded, ordered by first time.
    """
    if isinstance(source, Primitive):
        if t is None:
            if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or not (
                2 <= n_samples <= MAX_CHECK_SAMPLES
            ):
                raise ValueError(f"n_samples: expected an integer in 2 … {MAX_CHECK_SAMPLES:,}, got {n_samples!r}")
            tt = np.linspace(source.t_start, source.t_end, int(n_samples))
        else:
            tt = _check_times(t)
        with np.errstate(all="ignore"):  # overflow / NaN are reported as "non-finite" below
            q = source.evaluate(tt, 0, demo)
            qd = source.evaluate(tt, 1, demo)
            qdd = source.evaluate(tt, 2, demo)
        names = tuple(joint_names) if joint_names is not None else source.joint_names
    else:
        if t is None:
            raise ValueError("t: required when checking arrays")
        tt = _check_times(t)
        if isinstance(source, (tuple, list)) and len(source) == 3:
            q, qd, qdd = (np.asarray(a, dtype=np.float64) for a in source)
        else:
            q = np.asarray(source, dtype=np.float64)
            tt = _times(tt)
            if q.ndim != 2 or q.shape[0] != tt.shape[0]:
                raise ValueError(f"q: expected shape ({tt.shape[0]}, n), got {q.shape}")
            with np.errstate(all="ignore"):  # non-finite positions are reported below
                qd = np.gradient(q, tt, axis=0, edge_order=2)
                qdd = np.gradient(qd, tt, axis=0, edge_order=2)
        for name, arr in (("q", q), ("qd", qd), ("qdd", qdd)):
            if arr.ndim != 2 or arr.shape[0] != tt.shape[0]:
                raise ValueError(f"{name}: expected shape ({tt.shape[0]}, n), got {arr.shape}")
        if not (q.shape == qd.shape == qdd.shape):
            raise ValueError(f"q, qd, qdd: shapes differ ({q.shape}, {qd.shape}, {qdd.shape})")
        names = (tuple(joint_names) if joint_names is not None
                 else tuple(f"q{i + 1}" for i in range(q.shape[1])))
    n = q.shape[1]
    if len(names) != n:
        raise ValueError(f"joint_names: got {len(names)} names for {n} joints")

    lim_lower = _limit_vector(lower, n, "lower")
    lim_upper = _limit_vector(upper, n, "upper")
    lim_vel = _limit_vector(vel_limits, n, "vel_limits")
    lim_acc = _limit_vector(acc_limits, n, "acc_limits")
    with np.errstate(invalid="ignore"):
        abs_qd, abs_qdd = np.abs(qd), np.abs(qdd)
    # (quantity, side, values, limit, within) — `within` is True only where the value is
    # provably inside the limit: any comparison with NaN is False, so NaN fails.
    checks: list[tuple[str, str, FloatArray, FloatArray | None, Any]] = [
        ("position", "lower", q, lim_lower, lambda v, lim: v >= lim),
        ("position", "upper", q, lim_upper, lambda v, lim: v <= lim),
        ("velocity", "upper", abs_qd, lim_vel, lambda v, lim: v <= lim),
        ("acceleration", "upper", abs_qdd, lim_acc, lambda v, lim: v <= lim),
    ]
    violations: list[LimitViolation] = []
    checked: list[str] = []
    finite = {"position": np.isfinite(q), "velocity": np.isfinite(qd), "acceleration": np.isfinite(qdd)}
    raw = {"position": q, "velocity": qd, "acceleration": qdd}
    for quantity, side, values, limit, within in checks:
        if limit is None:
            continue
        checked.append(f"{quantity} {side}" if quantity == "position" else quantity)
        with np.errstate(invalid="ignore"):
            over = ~within(values, limit) & finite[quantity]  # (N, n); non-finite values: below
        sign = -1.0 if side == "lower" else 1.0
        for j in np.flatnonzero(over.any(axis=0)):
            first = int(np.argmax(over[:, j]))
            worst = int(np.argmax(np.where(finite[quantity][:, j], values[:, j] * sign, -np.inf)))
            violations.append(LimitViolation(
                joint=names[j], quantity=quantity, side=side, value=float(values[worst, j]),
                limit=float(limit[j]), time=float(tt[first]), time_of_worst=float(tt[worst]),
            ))
    given = {"position": lim_upper if lim_upper is not None else lim_lower,
             "velocity": lim_vel, "acceleration": lim_acc}
    for quantity, ok_mask in finite.items():
        bad = ~ok_mask
        for j in np.flatnonzero(bad.any(axis=0)):
            first = int(np.argmax(bad[:, j]))
            lim = given[quantity]
            violations.append(LimitViolation(
                joint=names[j], quantity=quantity, side="non-finite", value=float(raw[quantity][first, j]),
                limit=float(lim[j]) if lim is not None else math.inf, time=float(tt[first]),
                time_of_worst=float(tt[first]),
            ))
    violations.sort(key=lambda v: v.time)
    return LimitReport(ok=not violations, violations=violations, checked=tuple(dict.fromkeys(checked)))


def _check_times(t: ArrayLike) -> FloatArray:
    """``t`` as a 1-D float array of at most MAX_CHECK_SAMPLES finite times."""
    tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if tt.ndim != 1:
        raise ValueError(f"t: expected a 1-D array of times, got shape {tt.shape}")
    if tt.shape[0] > MAX_CHECK_SAMPLES:
        raise ValueError(f"t: {tt.shape[0]:,} times, at most {MAX_CHECK_SAMPLES:,} are checked")
    if not np.all(np.isfinite(tt)):
        raise ValueError("t: contains NaN or infinity; expected finite times [s]")
    return tt
