"""Scale-free penalties (issue 11): exact conversion, invariance to units / duration / joints, no silent failure."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from app.core.lsdp import LSDP, CoupledLSDP, FitWarning
from app.core.fit.scaling import lambda1_max, to_raw, to_relative

# fits are slow-ish: few examples, no shrinking (a failure prints its example as it is)
SETTINGS = settings(max_examples=6, deadline=None, derandomize=True, phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=[HealthCheck.too_slow])


def movement(seed: int, n_joints: int = 3, n: int = 160, duration: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth movement that is not a serve: random bumps plus a slow swing per joint, a little noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n)
    u = t / duration
    q = np.zeros((n, n_joints))
    for j in range(n_joints):
        for _ in range(rng.integers(2, 5)):
            c, w, a = rng.uniform(0.1, 0.9), rng.uniform(0.05, 0.2), rng.normal()
            q[:, j] += a * np.exp(-0.5 * ((u - c) / w) ** 2)
        q[:, j] += rng.normal() * np.sin(np.pi * u * rng.uniform(0.5, 2.0))
    return t, q + 0.003 * rng.normal(size=q.shape)


def _rel(model: LSDP | CoupledLSDP) -> float:
    return float(model.primitive_.metrics["relative_residual"])


@SETTINGS
@given(seed=st.integers(0, 10_000), l1=st.floats(1e-4, 0.5), l2=st.floats(1e-8, 1e-3),
       a=st.floats(1e-3, 1e3), b=st.floats(1e-2, 1e2))
def test_relative_and_raw_penalties_convert_exactly(seed: int, l1: float, l2: float, a: float, b: float) -> None:
    t, q = movement(seed)
    raw = to_raw(t, q, l1, l2)
    back = to_relative(t, q, *raw)
    assert back == pytest.approx((l1, l2), rel=1e-12)
    # λ1_max scales with the units of q, λ2's conversion with T⁴
    assert lambda1_max(t, a * q) == pytest.approx(a * lambda1_max(t, q), rel=1e-9)
    raw_b = to_raw(b * t, q, l1, l2)
    assert raw_b[0] == pytest.approx(raw[0], rel=1e-9) and raw_b[1] == pytest.approx(raw[1] * b ** 4, rel=1e-9)
    # a fit given raw λ's reports the same relative ones, and vice versa
    fit = LSDP(lambda1=raw[0], lambda2=raw[1], penalty="raw", max_iter=1, compute_ranking=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        fit.fit(t, q)
    assert (fit.lambda1_relative_, fit.lambda2_relative_) == pytest.approx((l1, l2), rel=1e-12)
    assert fit.primitive_.penalties["mode"] == "raw"
    assert fit.primitive_.lambda1 == pytest.approx(raw[0], rel=1e-12)


@SETTINGS
@given(seed=st.integers(0, 10_000), a=st.floats(1e-3, 1e3), b=st.floats(1e-2, 1e2))
def test_lsdp_is_invariant_to_units_and_duration(seed: int, a: float, b: float) -> None:
    t, q = movement(seed)
    base = LSDP(compute_ranking=False).fit(t, q)
    for tt, qq in ((t, a * q), (b * t, q), (b * t + 3.0, a * q - 7.0)):
        other = LSDP(compute_ranking=False).fit(tt, qq)
        assert other.n_features_ == base.n_features_
        assert _rel(other) == pytest.approx(_rel(base), rel=0.01)


@SETTINGS
@given(seed=st.integers(0, 10_000), perm_seed=st.integers(0, 100))
def test_lsdp_sign_flip_and_permutation_change_nothing(seed: int, perm_seed: int) -> None:
    t, q = movement(seed, n_joints=4)
    rng = np.random.default_rng(perm_seed)
    perm = rng.permutation(4)
    signs = rng.choice([-1.0, 1.0], size=4)
    base = LSDP(compute_ranking=False).fit(t, q)
    other = LSDP(compute_ranking=False).fit(t, q[:, perm] * signs)
    assert other.n_features_ == base.n_features_
    assert _rel(other) == pytest.approx(_rel(base), rel=1e-6)
    np.testing.assert_allclose(other.predict(t), base.predict(t)[:, perm] * signs, atol=1e-6 * np.abs(q).max())


def _demos(seed: int, d: int = 3, n_joints: int = 3, n: int = 120):
    rng = np.random.default_rng(seed)
    t, base = movement(seed, n_joints, n)
    return t, [base * rng.uniform(0.8, 1.2) + 0.05 * rng.normal(size=(1, n_joints)) for _ in range(d)]


@settings(max_examples=3, deadline=None, derandomize=True, phases=[Phase.explicit, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), a=st.floats(1e-2, 1e2), b=st.floats(1e-1, 1e1),
       n=st.sampled_from([120, 400]))
@example(seed=7, a=25.0, b=3.0, n=400)
def test_clsdp_is_invariant_to_units_duration_and_joint_order(seed: int, a: float, b: float, n: int) -> None:
    """Also for a multi-resolution fit (n = 400: a coarse phase runs first)."""
    t, qs = _demos(seed, n=n)
    base = CoupledLSDP(compute_ranking=False).fit(t, qs)
    assert any(h["samples"] < n for h in base.history_) == (n == 400)
    scaled = CoupledLSDP(compute_ranking=False).fit(b * t, [a * q for q in qs])
    assert scaled.n_features_ == base.n_features_
    assert _rel(scaled) == pytest.approx(_rel(base), rel=0.01)
    perm = [2, 0, 1]
    permuted = CoupledLSDP(compute_ranking=False).fit(t, [q[:, perm] for q in qs])
    assert permuted.n_features_ == base.n_features_
    assert _rel(permuted) == pytest.approx(_rel(base), rel=1e-6)


@settings(max_examples=4, deadline=None, derandomize=True, phases=[Phase.explicit, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), flip_seed=st.integers(0, 100), n=st.sampled_from([120, 400]))
@example(seed=3, flip_seed=1, n=400)
def test_clsdp_sign_flip_changes_nothing(seed: int, flip_seed: int, n: int) -> None:
    """Flipping any joints' signs (also together with a permutation) gives the same fit: the
    canonical signs align the data identically, so features, residual and the movement agree."""
    t, qs = _demos(seed, n=n)
    rng = np.random.default_rng(flip_seed)
    signs = rng.choice([-1.0, 1.0], size=3)
    signs[rng.integers(3)] *= -1.0                   # at least one joint flips … not all unflipped
    base = CoupledLSDP(compute_ranking=False).fit(t, qs)
    for perm in ([0, 1, 2], [2, 0, 1]):
        other = CoupledLSDP(compute_ranking=False).fit(t, [q[:, perm] * signs for q in qs])
        assert other.n_features_ == base.n_features_
        assert _rel(other) == pytest.approx(_rel(base), rel=1e-6)
        assert np.all(other.signs_ * signs == base.signs_[perm]) or np.all(other.signs_ * signs == -base.signs_[perm])
        for j in range(len(qs)):
            np.testing.assert_allclose(other.predict(t, demo=j), base.predict(t, demo=j)[:, perm] * signs,
                                       atol=1e-6 * max(np.abs(q).max() for q in qs))


def test_clsdp_without_sign_alignment_is_the_papers_model() -> None:
    """``align_signs=False``: every sign +1 and no ``signs`` in the model file; a flipped joint then
    changes the fit (θ is shared by the joints), which alignment removes."""
    t, qs = _demos(11, n=120)
    flipped = [q * np.array([1.0, -1.0, 1.0]) for q in qs]
    plain = CoupledLSDP(compute_ranking=False, align_signs=False).fit(t, qs)
    assert np.all(plain.signs_ == 1.0) and plain.primitive_.signs is None
    assert "signs" not in plain.primitive_.to_dict()
    other = CoupledLSDP(compute_ranking=False, align_signs=False).fit(t, flipped)
    a = CoupledLSDP(compute_ranking=False).fit(t, qs)
    b = CoupledLSDP(compute_ranking=False).fit(t, flipped)
    assert a.primitive_.to_dict()["signs"] == a.signs_.tolist()
    assert _rel(b) == pytest.approx(_rel(a), rel=1e-9)
    assert abs(_rel(other) - _rel(plain)) > 1e-6 * _rel(plain) or other.n_features_ != plain.n_features_


def test_clsdp_mirrored_joints_are_fitted() -> None:
    """Issue 11: q2 = −q1 made every joint-average feature vanish (0 features, residual 1.0)."""
    t, qs = _demos(5, n_joints=1)
    mirrored = [np.hstack([q, -q]) for q in qs]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitWarning)
        model = CoupledLSDP().fit(t, mirrored)
    assert model.n_features_ >= 1
    assert _rel(model) < 0.1
    for j, q in enumerate(mirrored):
        assert np.linalg.norm(model.predict(t, demo=j) - q) < 0.1 * np.linalg.norm(q - q.mean(0))


def test_no_floating_point_warnings_leak() -> None:
    """Overflow-safe Gaussians and derivatives: no RuntimeWarning from a fit (also λ2 = 0, 2-D, cLSDP)."""
    t, q = movement(3, n_joints=2)
    slow = (5.0 * t, q)   # time ×5: widths used to run into their bound
    with warnings.catch_warnings(), np.errstate(over="raise", invalid="raise", divide="raise"):
        warnings.simplefilter("error")
        LSDP().fit(t, q)
        LSDP(lambda2=0.0).fit(t, q)
        LSDP(lambda1=0.0).fit(*slow)
        CoupledLSDP().fit(t, [q, 0.9 * q + 0.01])
        CoupledLSDP(lambda2=0.0).fit(*slow[:1], [slow[1], 1.1 * slow[1]])


def test_constant_data_says_so() -> None:
    t = np.linspace(0, 2, 50)
    q = np.tile([0.3, -1.2], (50, 1))
    with pytest.warns(FitWarning, match="constant"):
        model = LSDP().fit(t, q)
    assert model.n_features_ == 0 and model.stop_reason_ == "constant data"
    np.testing.assert_allclose(model.predict(t), q)


def test_zero_features_only_when_asked_and_said() -> None:
    t, q = movement(11)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitWarning)
        assert LSDP(lambda1=0.999).fit(t, q).n_features_ >= 1   # relative λ1 < 1 keeps a feature
    with pytest.warns(FitWarning, match="every feature was pruned"):
        model = LSDP(lambda1=1.0).fit(t, q)
    assert model.n_features_ == 0 and model.history_[-1]["stop"] == "all features pruned"


def test_iteration_cap_is_recorded_and_warned() -> None:
    t, q = movement(2)
    with pytest.warns(FitWarning, match="max_iter=1 before converging"):
        model = LSDP(max_iter=1, tol=1e-12).fit(t, q)
    assert model.stop_reason_ == "max_iter" and model.history_[-1]["stop"] == "max_iter"
    assert "fit ended: max_iter" in model.primitive_.notes


def test_defaults_converge() -> None:
    t, qs = _demos(8)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitWarning)
        c = CoupledLSDP().fit(t, qs)
        s = LSDP().fit(t, qs[0])
    assert c.stop_reason_ == "converged" and s.stop_reason_ == "converged"


def test_start_grows_with_the_movement() -> None:
    """As many features as the movement needs: a busier movement gets a bigger start and more features."""
    t = np.linspace(0, 1, 400)
    calm = np.column_stack([np.sin(np.pi * t), np.cos(np.pi * t)])
    busy = np.column_stack([np.sin(9 * np.pi * t), np.cos(7 * np.pi * t)])
    a = LSDP(lambda2=1e-9).fit(t, calm)
    b = LSDP(lambda2=1e-9).fit(t, busy)
    assert b.n_init_ > a.n_init_ and b.n_init_ > 11
    assert b.n_features_ > 11
    assert b.primitive_.metrics["relative_residual"] < 0.02
