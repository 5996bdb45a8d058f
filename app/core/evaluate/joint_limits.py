"""Joint-limit checks: :func:`check_limits` checks a primitive or arrays against position / velocity / acceleration limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.model.metrics import _times
from app.core.model.primitive import Primitive

__all__ = [
    "LimitViolation",
    "LimitReport",
    "check_limits",
    "check_times",
    "CHECK_RATE_HZ",
    "MAX_CHECK_SAMPLES",
    "MAX_GRID_SAMPLES",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- limit checks


#: Most time samples :func:`check_limits` evaluates (each costs q, q̇, q̈ for every joint).
MAX_CHECK_SAMPLES = 100_000

#: Rate of the limit check's default time grid [Hz]: twice the WAM's 500 Hz control loop, so a
#: movement is checked at least at every instant the controller plays it, whatever its duration.
CHECK_RATE_HZ = 1000.0

#: Most samples of that default grid (a primitive longer than 20 s is checked more coarsely).
MAX_GRID_SAMPLES = 20_000


def check_times(t_start: float, t_end: float) -> FloatArray:
    """The limit check's default time grid over ``[t_start, t_end]`` [s]: uniform at
    :data:`CHECK_RATE_HZ` (``ceil((t_end - t_start) · rate) + 1`` samples, both ends
    included; 2 … :data:`MAX_GRID_SAMPLES`). The dashboard's Safety tab and ``lsdp export``
    both check on it, so they report the same sample count."""
    t0, t1 = float(t_start), float(t_end)
    n = int(max(2, min(MAX_GRID_SAMPLES, math.ceil((t1 - t0) * CHECK_RATE_HZ) + 1)))
    return np.linspace(t0, t1, n)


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
    #: Time samples checked.
    n_samples: int = 0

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
    n_samples: int | None = None,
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
        :func:`check_times` (or ``n_samples`` points) over ``[t_start, t_end]``. At most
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
    n_samples : int, optional
        Time samples over ``[t_start, t_end]`` when ``source`` is a primitive
        and ``t`` is None (2 … :data:`MAX_CHECK_SAMPLES`); default: the
        :data:`CHECK_RATE_HZ` grid of :func:`check_times`.

    Returns
    -------
    LimitReport
        ``ok`` and one :class:`LimitViolation` per (joint, quantity, side)
        exceeded, ordered by first time.
    """
    if isinstance(source, Primitive):
        if t is None and n_samples is None:
            tt = check_times(source.t_start, source.t_end)
        elif t is None:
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
    return LimitReport(ok=not violations, violations=violations, checked=tuple(dict.fromkeys(checked)),
                       n_samples=int(tt.shape[0]))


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
