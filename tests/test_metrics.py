"""Table-1 metrics on analytic cases, the frontier, and limit checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from app.core.model import metrics
from app.core.evaluate import frontier
from app.core.evaluate import joint_limits
from app.core.baselines import DMP, RidgeRBF
from app.core.model.primitive import Primitive


def _single_gaussian(a: float = 0.8, s: float = 0.004, n_joints: int = 1) -> Primitive:
    return Primitive(
        method="lsdp", joint_names=tuple(f"j{i}" for i in range(n_joints)), t_start=0.0, t_end=1.0,
        lambda1=0.0, lambda2=0.0, centers=np.full((n_joints, 1), 0.5), widths=np.full((n_joints, 1), s),
        theta=np.full((1, n_joints), a), intercepts=np.full((n_joints, 1), 0.25), coupling="joint",
    )


def test_norms_of_a_single_gaussian() -> None:
    # ψ = exp(-d²/2s): ∫ψ² = √(πs), ∫ψ̇² = (√π/2) s^-1/2, ∫ψ̈² = (3√π/4) s^-3/2, the sampled
    # sums of these smooth, fast-decaying integrands equal the integrals / dt to rounding
    a, s = 0.8, 0.004
    dt = 1e-3
    t = dt * np.arange(1001)
    prim = _single_gaussian(a, s)
    vel = a * math.sqrt(math.sqrt(math.pi) / 2 * s**-0.5 / dt)
    acc = a * math.sqrt(3 * math.sqrt(math.pi) / 4 * s**-1.5 / dt)
    assert metrics.velocity_norm(prim, t) == pytest.approx(vel, rel=1e-9)
    assert metrics.acceleration_norm(prim, t) == pytest.approx(acc, rel=1e-9)
    # residual against the feature itself plus a known offset
    q = prim.evaluate(t) + 0.01
    assert metrics.residual_norm(prim, t, q) == pytest.approx(0.01 * math.sqrt(t.size), rel=1e-9)
    # peaks: |ψ̇| peaks at d = ±√s with value e^-1/2/√s; |ψ̈| at d = 0 with value 1/s
    assert metrics.peak_velocity(prim, t)[0] == pytest.approx(a * math.exp(-0.5) / math.sqrt(s), rel=1e-3)
    assert metrics.peak_acceleration(prim, t)[0] == pytest.approx(a / s, rel=1e-9)
    row = metrics.table1(prim, t, q)
    assert row["derivative_method"] == "analytic" and row["n_parameters"] == 1
    assert row["acceleration_norm"] == pytest.approx(acc, rel=1e-9)


def test_parameter_counts_follow_the_paper() -> None:
    t = np.linspace(0, 1, 200)
    q = np.column_stack([np.sin(3 * t), t, t**2])
    lsdp = _single_gaussian(n_joints=3)
    lsdp.theta = np.vstack([lsdp.theta, np.zeros((1, 3)), np.ones((1, 3))])
    lsdp.centers = np.tile([0.5, 0.6, 0.7], (3, 1))
    lsdp.widths = np.full((3, 3), 0.01)
    assert metrics.n_parameters(lsdp) == 2 * 3  # zero rows of θ are not parameters
    assert metrics.parameter_label(lsdp) == "2 × 3"
    ridge = RidgeRBF().fit(t, q).primitive_
    assert metrics.n_parameters(ridge) == 11 * 3 and metrics.parameter_label(ridge) == "11 × 3"
    dmp = DMP().fit(t, q).primitive_
    assert metrics.n_parameters(dmp) == 11 * 3
    clsdp = Primitive(method="clsdp", joint_names=("a", "b", "c"), t_start=0, t_end=1, lambda1=1,
                      lambda2=0, centers=np.zeros((3, 4)), widths=np.ones((3, 4)),
                      theta=np.array([[1.0, 0], [0, 0], [0, 2], [3, 3]]), intercepts=np.zeros((3, 2)),
                      coupling="demo")
    assert metrics.n_parameters(clsdp) == 3 and metrics.parameter_label(clsdp) == "3"


def test_dmp_metrics_use_finite_differences() -> None:
    t = np.linspace(0, 1, 300)
    q = np.column_stack([np.sin(3 * t), t**2])
    prim = DMP().fit(t, q).primitive_
    _, qd, qdd = metrics.trajectory(prim, t)
    qh = prim.evaluate(t)
    np.testing.assert_array_equal(qd, np.gradient(qh, t, axis=0, edge_order=2))
    np.testing.assert_array_equal(qdd, np.gradient(qd, t, axis=0, edge_order=2))
    assert metrics.table1(prim, t, q)["derivative_method"] == "finite differences"


def _wiggle() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    t = 0.002 * np.arange(500)
    q = np.column_stack([np.sin(5 * t), 0.3 * np.cos(9 * t) + t]) + 0.003 * rng.normal(size=(500, 2))
    return t, q


def test_frontier_is_monotone_and_splines_sit_on_it() -> None:
    t, q = _wiggle()
    curve = frontier.frontier_curve(t, q)
    assert np.all(np.diff(curve.residual) >= -1e-9)
    assert np.all(np.diff(curve.acceleration) <= 1e-9)
    r = np.array([0.05, 0.1, 0.3, 0.6])
    acc = frontier.frontier(t, q, r)
    assert np.all(np.diff(acc) < 0)
    # any common-λ smoothing spline lies on the frontier
    spl = make_smoothing_spline(t, q, lam=1e-7)
    res_s = np.linalg.norm(q - spl(t))
    acc_s = np.linalg.norm(spl(t, 2))
    assert frontier.frontier(t, q, res_s) == pytest.approx(acc_s, rel=1e-6)
    assert frontier.frontier_ratio(t, q, res_s, acc_s) == pytest.approx(1.0, rel=1e-6)
    # a per-joint different smoothing (not common λ) is not better than the frontier
    other = np.column_stack([make_smoothing_spline(t, q[:, 0], lam=1e-8)(t, 2),
                             make_smoothing_spline(t, q[:, 1], lam=1e-6)(t, 2)])
    res_o = np.linalg.norm(q - np.column_stack([make_smoothing_spline(t, q[:, 0], lam=1e-8)(t),
                                                make_smoothing_spline(t, q[:, 1], lam=1e-6)(t)]))
    assert frontier.frontier_ratio(t, q, res_o, np.linalg.norm(other)) >= 0.999
    # beyond the straight-line fit the frontier is 0
    assert frontier.frontier(t, q, 1e3) == pytest.approx(0.0, abs=1e-6)
    at = frontier.smoothing_spline_at(t, q, 0.1)
    assert at["residual_norm"] == pytest.approx(0.1, rel=1e-8)


def test_frontier_on_serves_matches_the_issue(serves) -> None:
    at06 = [frontier.frontier(t, q, 0.6) for t, q in serves]
    at10 = [frontier.frontier(t, q, 1.0) for t, q in serves]
    # issue 2: res <= 0.6 -> acc >= 451 ± 122; res <= 1.0 -> acc >= 377 ± 108
    assert abs(np.mean(at06) - 451) < 20 and abs(np.std(at06) - 122) < 15
    assert abs(np.mean(at10) - 377) < 20 and abs(np.std(at10) - 108) < 15
    # l2 regression with λ = 1e-4 sits on the frontier
    t, q = serves[0]
    m = RidgeRBF().fit(t, q).primitive_.metrics
    assert frontier.frontier_ratio(t, q, m["residual_norm"], m["acceleration_norm"]) == pytest.approx(1.0, abs=0.02)


def _bump_trajectory() -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 1, 1001)
    q = np.zeros((1001, 3))
    q[:, 0] = 0.1 * t
    q[:, 1] = 2.0 * np.exp(-((t - 0.6) ** 2) / (2 * 0.05**2))  # fast bump on joint 2
    q[:, 2] = -0.5 * t**2
    return t, q


def test_check_limits_flags_the_right_joint_and_time() -> None:
    t, q = _bump_trajectory()
    names = ("base", "shoulder", "elbow")
    qd = np.gradient(q, t, axis=0)
    # |q̇| of the bump peaks at 2 e^-1/2 / 0.05 ≈ 24.3 rad/s at t = 0.55 and 0.65
    report = joint_limits.check_limits(q, t, lower=-1.0, upper=[1.0, 1.5, 1.0], vel_limits=20.0,
                                  joint_names=names)
    assert not report.ok and not bool(report)
    kinds = {(v.joint, v.quantity, v.side) for v in report.violations}
    assert kinds == {("shoulder", "position", "upper"), ("shoulder", "velocity", "upper")}
    pos = next(v for v in report.violations if v.quantity == "position")
    first = t[np.argmax(q[:, 1] > 1.5)]
    assert pos.time == first and pos.limit == 1.5 and pos.value == pytest.approx(2.0, rel=1e-6)
    assert pos.time_of_worst == pytest.approx(0.6)
    vel = next(v for v in report.violations if v.quantity == "velocity")
    assert vel.time == t[np.argmax(np.abs(qd[:, 1]) > 20.0)]
    assert 0.5 < vel.time < 0.56 and vel.value > 20
    assert "shoulder" in report.summary() and "velocity" in report.summary()
    # the same with exact derivatives given as a tuple, and acceleration limits
    d = t - 0.6
    bump = 2.0 * np.exp(-(d**2) / (2 * 0.05**2))
    qd_exact = np.column_stack([np.full_like(t, 0.1), -d / 0.05**2 * bump, -t])
    qdd_exact = np.column_stack([np.zeros_like(t), (d**2 / 0.05**4 - 1 / 0.05**2) * bump, -np.ones_like(t)])
    rep2 = joint_limits.check_limits((q, qd_exact, qdd_exact), t, acc_limits=[1.0, 1e4, 0.5], joint_names=names)
    assert [(v.joint, v.quantity) for v in rep2.violations] == [("elbow", "acceleration")]
    assert rep2.violations[0].time == 0.0 and rep2.violations[0].value == pytest.approx(1.0, rel=1e-6)


def test_check_limits_passes_and_works_on_primitives() -> None:
    prim = _single_gaussian(a=0.8, s=0.004)
    ok = joint_limits.check_limits(prim, lower=-1, upper=2, vel_limits=100, acc_limits=1e3)
    assert ok.ok and ok.violations == [] and "within limits" in ok.summary()
    bad = joint_limits.check_limits(prim, np.linspace(0, 1, 2001), upper=1.0, acc_limits=150.0)
    assert {v.quantity for v in bad.violations} == {"position", "acceleration"}
    acc = next(v for v in bad.violations if v.quantity == "acceleration")
    assert acc.joint == "j0" and acc.value == pytest.approx(0.8 / 0.004, rel=1e-9)
    assert acc.time_of_worst == pytest.approx(0.5)
    with pytest.raises(ValueError, match="t"):
        joint_limits.check_limits(np.zeros((5, 2)))
