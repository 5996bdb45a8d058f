"""check_limits cannot pass NaN: any non-finite value in q, q̇ or q̈ is a failure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.core.evaluate import joint_limits
from app.core.model.primitive import Primitive


def _tiny_widths_primitive() -> Primitive:
    # the case: widths of 1e-300 give NaN accelerations (inf · 0) at every sample
    n, k = 2, 3
    return Primitive(method="lsdp", joint_names=("a", "b"), t_start=0.0, t_end=1.0, lambda1=0.0, lambda2=0.0,
                     centers=np.tile([0.2, 0.5, 0.8], (n, 1)), widths=np.full((n, k), 1e-300),
                     theta=np.full((k, n), 0.1), intercepts=np.zeros((n, 1)), coupling="joint")


def test_nan_velocities_fail_the_check_whatever_the_limits() -> None:
    prim = _tiny_widths_primitive()
    report = joint_limits.check_limits(prim, lower=-3.0, upper=3.0, vel_limits=10.0, acc_limits=100.0)
    assert not report.ok and not bool(report)
    bad = [v for v in report.violations if v.side == "non-finite"]
    assert "acceleration" in {v.quantity for v in bad}
    assert {v.joint for v in bad} == {"a", "b"}
    assert "not a finite number" in report.summary()
    # no limits at all: still a failure
    assert not joint_limits.check_limits(prim).ok
    # the model file round trip keeps the failure (what `lsdp export` and the dashboard load)
    assert not joint_limits.check_limits(Primitive.from_json(prim.to_json()), vel_limits=10.0).ok


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("which", [0, 1, 2])
def test_a_single_non_finite_sample_in_any_array_fails(bad: float, which: int) -> None:
    t = np.linspace(0, 1, 50)
    arrays = [np.zeros((50, 3)) for _ in range(3)]
    arrays[which][17, 1] = bad
    report = joint_limits.check_limits(tuple(arrays), t, lower=-1, upper=1, vel_limits=1, acc_limits=1)
    assert not report.ok
    (v,) = [v for v in report.violations if v.side == "non-finite"]
    assert v.joint == "q2" and v.time == pytest.approx(t[17])
    assert v.quantity == ("position", "velocity", "acceleration")[which]


def test_nan_fails_even_where_the_joint_has_an_infinite_limit() -> None:
    t = np.linspace(0, 1, 20)
    q = np.zeros((20, 2))
    q[5, 0] = np.nan
    report = joint_limits.check_limits(q, t, upper=[np.inf, np.inf])
    assert not report.ok
    assert report.violations[0].joint == "q1"


def test_finite_violations_are_still_reported_beside_the_non_finite_ones() -> None:
    t = np.linspace(0, 1, 30)
    q = np.zeros((30, 2))
    q[3, 0] = 5.0
    q[20, 1] = np.nan
    report = joint_limits.check_limits((q, np.zeros_like(q), np.zeros_like(q)), t, upper=1.0)
    kinds = {(v.joint, v.side) for v in report.violations}
    assert kinds == {("q1", "upper"), ("q2", "non-finite")}
    upper = next(v for v in report.violations if v.side == "upper")
    assert upper.value == 5.0 and upper.time == pytest.approx(t[3])


def test_a_clean_primitive_still_passes_and_limits_of_nan_are_an_error() -> None:
    t = np.linspace(0, 1, 101)
    q = np.column_stack([0.1 * np.sin(t), 0.2 * t])
    assert joint_limits.check_limits(q, t, lower=-1, upper=1, vel_limits=5, acc_limits=50).ok
    with pytest.raises(ValueError, match="vel_limits: contains NaN"):
        joint_limits.check_limits(q, t, vel_limits=[np.nan, 1.0])


def test_sample_counts_and_times_are_bounded() -> None:
    prim = _tiny_widths_primitive()
    with pytest.raises(ValueError, match="n_samples"):
        joint_limits.check_limits(prim, n_samples=10**9)
    with pytest.raises(ValueError, match="t: contains NaN"):
        joint_limits.check_limits(prim, [0.0, np.nan])
    json.dumps(joint_limits.MAX_CHECK_SAMPLES)
