"""LSDP / CoupledLSDP: gradients, recovery, callbacks, warm starts, input checks, real serves."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.fit.basis import rbf_design
from app.core.lsdp import LSDP, CoupledLSDP, _grads_beta
from app.core.model.primitive import Primitive


def _fd_check(B: int, seed: int, center: bool = True) -> None:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 80)
    k, m = 4, 3
    C = rng.uniform(0.1, 0.9, (B, k))
    S = rng.uniform(0.005, 0.03, (B, k))
    theta = rng.normal(size=(k, m))
    Yb = rng.normal(size=(B, t.size, m))
    Yb -= Yb.mean(axis=1, keepdims=True)  # the fit always works on centred data
    lam1, lam2 = 0.3, 1e-5

    def f(C_, S_, th_=theta):
        return _grads_beta(t, Yb, C_, S_, lam1, lam2, lambda p, d: th_, center)[0]

    _, gC, gS, gT = _grads_beta(t, Yb, C, S, lam1, lam2, lambda p, d: theta, center)
    gS_raw = gS / S  # the returned gradient is w.r.t. log σ²
    hC = 1e-6
    fdC = np.zeros_like(C)
    fdS = np.zeros_like(S)
    for idx in np.ndindex(C.shape):
        e = np.zeros_like(C)
        e[idx] = hC
        fdC[idx] = (f(C + e, S) - f(C - e, S)) / (2 * hC)
        e = np.zeros_like(S)
        e[idx] = 1e-5 * S[idx]
        fdS[idx] = (f(C, S + e) - f(C, S - e)) / (2 * e[idx])
    assert np.max(np.abs(gC - fdC)) / np.max(np.abs(fdC)) < 1e-6
    assert np.max(np.abs(gS_raw - fdS)) / np.max(np.abs(fdS)) < 1e-6
    fdT = np.zeros_like(theta)
    for idx in np.ndindex(theta.shape):
        e = np.zeros_like(theta)
        e[idx] = 1e-6
        fdT[idx] = (f(C, S, theta + e) - f(C, S, theta - e)) / 2e-6
    assert np.max(np.abs(gT - fdT)) / np.max(np.abs(fdT)) < 1e-6


@pytest.mark.parametrize("center", [True, False])
def test_cost_gradient_lsdp_matches_finite_differences(center: bool) -> None:
    _fd_check(B=1, seed=0, center=center)


@pytest.mark.parametrize("center", [True, False])
def test_cost_gradient_clsdp_blocks_match_finite_differences(center: bool) -> None:
    _fd_check(B=3, seed=1, center=center)


@pytest.mark.parametrize("mode", ["joint", "fixed", "varpro"])
@pytest.mark.parametrize("center", [True, False])
def test_feature_step_objective_matches_finite_differences(mode: str, center: bool) -> None:
    """The quasi-Newton objective of every theta_step mode (varpro: the envelope gradient at θ*)."""
    from app.core.fit.engine import _objective
    from app.core.fit.lm import OFF_CENTRE

    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, 60)
    B, k, m = 2, 3, 2
    C = rng.uniform(0.2, 0.8, (B, k))
    C[1, 0] = OFF_CENTRE                          # a switched-off pair: exactly zero, no NaN
    logS = np.log(rng.uniform(0.005, 0.03, (B, k)))
    theta = rng.normal(size=(k, m))
    Yb = rng.normal(size=(B, t.size, m))
    Yb -= Yb.mean(axis=1, keepdims=True)
    fun, _ = _objective(t, Yb, 0.05, 1e-5, B, k, m, mode, theta, center)
    x = np.concatenate([C.ravel(), logS.ravel()] + ([theta.ravel()] if mode == "joint" else []))
    with np.errstate(over="raise", invalid="raise", divide="raise"):   # underflow is exp's zero
        f0, g = fun(x)
    assert np.isfinite(f0) and np.all(np.isfinite(g))
    assert g[k] == 0.0 and g[B * k + k] == 0.0   # (μ, log σ²) of the off pair C[1, 0]
    fd = np.zeros_like(x)
    for i in range(x.size):
        if i in (k, B * k + k):
            continue                              # the off pair's variables
        e = np.zeros_like(x)
        e[i] = 1e-6
        fd[i] = (fun(x + e)[0] - fun(x - e)[0]) / 2e-6
    on = np.ones(x.size, bool)
    on[[k, B * k + k]] = False
    assert np.max(np.abs(g[on] - fd[on])) / np.max(np.abs(fd[on])) < 1e-5


def _sparse_signal(seed: int = 0, noise: float = 0.005):
    rng = np.random.default_rng(seed)
    t = 0.004 * np.arange(250)
    c = np.array([0.2, 0.5, 0.8])
    s = np.array([0.01, 0.015, 0.008])
    theta = np.array([[0.8, -0.4], [-0.6, 0.9], [0.5, 0.3]])
    clean = rbf_design(t, c, s) @ theta + np.array([0.1, -0.2])
    return t, clean + noise * rng.normal(size=clean.shape), clean


def test_recovers_known_sparse_signal() -> None:
    noise = 0.005
    t, q, clean = _sparse_signal(noise=noise)
    model = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8).fit(t, q)
    assert 3 <= model.n_features_ <= 5
    res = np.linalg.norm(q - model.predict(t))
    noise_norm = noise * np.sqrt(q.size)
    assert res < 1.3 * noise_norm
    assert np.linalg.norm(clean - model.predict(t)) < 0.5 * noise_norm
    # with fixed penalties eq. (1) never rises by more than tol over its lowest value (a
    # removal of a weak feature may cost up to that, issue 24 #10), and ends at its lowest
    costs = [h["cost"] for h in model.history_]
    assert all(b <= min(costs[:i + 1]) * (1 + model.tol) for i, b in enumerate(costs[1:]))
    assert costs[-1] <= min(costs) * (1 + model.tol)
    assert set(model.history_[0]) == {"iteration", "cost", "residual", "relative_residual",
                                      "n_features", "seconds", "lambda1", "lambda2", "stop", "samples",
                                      "steps"}
    assert all(h["samples"] == t.size for h in model.history_)
    assert model.history_[-1]["stop"] == model.stop_reason_ == "converged"


def _truth_start():
    """The true features of :func:`_sparse_signal` as a warm start (centres, widths, θ)."""
    return _start([0.2, 0.5, 0.8], [0.01, 0.015, 0.008], [[0.8, -0.4], [-0.6, 0.9], [0.5, 0.3]])


def _start(centers, widths, theta):
    """A warm start of a two-joint LSDP model (what ``warm_start_from`` reads of a Primitive)."""
    from types import SimpleNamespace

    return SimpleNamespace(centers=np.tile(centers, (2, 1)), widths=np.tile(widths, (2, 1)),
                           theta=np.asarray(theta, float))


def test_sparse_recovery_does_not_flip_with_rounding_noise_or_the_noise_draw() -> None:
    """Issue 24 #10: the fit of a 3-feature truth is the same for 1e-12 jitters of the data
    (it flipped between 3 and 5–6 features), finds the three features for other noise draws,
    ends no worse in eq. (1) than a fit started from the truth, and no removal of one of its
    features lowers eq. (1). A wider sweep: tests/benchmarks/bench_flips.py."""
    opts = {"penalty": "raw", "lambda1": 0.05, "lambda2": 1e-8}
    t, q, _ = _sparse_signal(seed=0)
    rng = np.random.default_rng(12)
    fits = [LSDP(**opts).fit(t, q)] + [LSDP(**opts).fit(t, q + 1e-12 * rng.normal(size=q.shape))
                                       for _ in range(4)]
    assert len({m.n_features_ for m in fits}) == 1
    costs = np.array([m.primitive_.metrics["cost"] for m in fits])
    assert np.ptp(costs) <= 1e-4 * costs.min()
    model = fits[0]
    f = model.primitive_.metrics["cost"]
    for j in range(model.n_features_):       # no single removal (the rest re-fitted) is cheaper
        keep = np.arange(model.n_features_) != j
        start = _start(model.centers_[keep], model.widths_[keep], model.theta_[keep])
        assert LSDP(**opts).fit(t, q, warm_start_from=start).primitive_.metrics["cost"] >= f * (1 - model.tol)
    for seed in (1, 2, 3):
        t, q, _ = _sparse_signal(seed=seed)
        model = LSDP(**opts).fit(t, q)
        truth = LSDP(**opts).fit(t, q, warm_start_from=_truth_start())
        assert model.primitive_.metrics["cost"] <= truth.primitive_.metrics["cost"] * (1 + model.tol)
        norms = np.linalg.norm(model.theta_, axis=1)
        strong = norms > 0.1 * norms.max()
        assert strong.sum() == 3 and model.n_features_ <= 5
        np.testing.assert_allclose(np.sort(model.centers_[strong]), [0.2, 0.5, 0.8], atol=0.005)


def test_predict_matches_primitive_and_json_roundtrip() -> None:
    t, q, _ = _sparse_signal()
    model = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8).fit(t, q)
    prim = model.primitive_
    assert prim.method == "lsdp" and prim.coupling == "joint"
    assert prim.ranking is not None and sorted(prim.ranking["order"]) == list(range(model.n_features_))
    tt = np.linspace(0, t[-1], 77)
    back = Primitive.from_json(prim.to_json())
    for d in (0, 1, 2):
        np.testing.assert_allclose(back.evaluate(tt, derivative=d), model.predict(tt, derivative=d),
                                   rtol=1e-10, atol=1e-10)
    # analytic derivatives of the prediction
    h = 1e-5
    fd = (model.predict(tt + h) - model.predict(tt - h)) / (2 * h)
    np.testing.assert_allclose(model.predict(tt, derivative=1), fd, rtol=1e-6, atol=1e-6)


def test_callback_false_stops_with_usable_model() -> None:
    t, q, _ = _sparse_signal()
    seen = []

    def cb(info):
        seen.append(info)
        return False

    model = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, tol=1e-12).fit(t, q, callback=cb)
    assert len(seen) == 1 and len(model.history_) == 1
    assert model.predict(t).shape == q.shape
    assert np.isfinite(model.predict(t)).all()
    assert model.primitive_.n_features == model.n_features_


def test_warm_start_refit() -> None:
    t, q, _ = _sparse_signal()
    base = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8).fit(t, q)
    cold = LSDP(penalty="raw", lambda1=0.1, lambda2=1e-8).fit(t, q)
    warm = LSDP(penalty="raw", lambda1=0.1, lambda2=1e-8).fit(t, q, warm_start_from=base)
    warm2 = LSDP(penalty="raw", lambda1=0.1, lambda2=1e-8).fit(t, q, warm_start_from=base.primitive_)
    c_cold = cold.primitive_.metrics["cost"]
    assert warm.primitive_.metrics["cost"] <= c_cold * 1.05
    assert warm2.primitive_.metrics["cost"] == pytest.approx(warm.primitive_.metrics["cost"], rel=1e-9)
    assert warm.n_features_ <= base.n_features_


@pytest.mark.parametrize(
    "t, q, kwargs, match",
    [
        (np.linspace(0, 1, 5), np.array([[0.0], [1.0], [np.nan], [0.0], [1.0]]), {}, "non-finite"),
        (np.array([0.0]), np.zeros((1, 2)), {}, "at least 2 samples"),
        (np.linspace(0, 1, 5), np.zeros((6, 2)), {}, "do not match"),
        (np.linspace(0, 1, 5), np.zeros((5, 2)), {"lambda1": -1.0}, "lambda1"),
        (np.linspace(0, 1, 5), np.zeros((5, 2)), {"lambda2": -1e-6}, "lambda2"),
        (np.array([0.0, 0.2, 0.1, 0.3]), np.zeros((4, 2)), {}, "increasing"),
    ],
)
def test_bad_input_raises_value_error(t, q, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        LSDP(**kwargs).fit(t, q)


@pytest.mark.parametrize(
    "t, q, message",
    [
        (np.linspace(0, 1, 6), np.array([[0.0], [1.0], [np.inf], [0.0], [1.0], [0.5]]),
         "{q}: contains NaN or infinity (a non-finite value at row 2, joint 0)"),
        (np.array([0.0, 0.2, 0.2, 0.3, 0.4, 0.5]), np.zeros((6, 2)),
         "{t}: times must be strictly increasing; they are not at row 2"),
        (np.linspace(0, 1, 6), np.zeros((5, 2)), "{t} and {q} do not match: {t} has 6 samples, {q} has 5 rows"),
    ],
)
def test_all_estimators_reject_bad_input_with_the_same_message(t, q, message) -> None:
    from app.core.baselines import DMP, RidgeRBF

    for est in (LSDP(), DMP(), RidgeRBF()):
        with pytest.raises(ValueError) as info:
            est.fit(t, q)
        assert str(info.value) == message.format(t="t", q="q"), type(est).__name__
    with pytest.raises(ValueError) as info:  # per-demonstration arrays are named by their index
        CoupledLSDP().fit([t, t], [q, q])
    assert str(info.value) == message.format(t="t[0]", q="q[0]")


def test_clsdp_bad_input() -> None:
    t = np.linspace(0, 1, 20)
    with pytest.raises(ValueError, match="joints"):
        CoupledLSDP().fit(t, [np.zeros((20, 2)), np.zeros((20, 3))])
    with pytest.raises(ValueError, match=r"q\[1\]"):
        CoupledLSDP().fit(t, [np.zeros((20, 2)), np.full((20, 2), np.nan)])
    with pytest.raises(ValueError, match="list of demonstrations"):
        CoupledLSDP().fit(t, np.zeros((20, 2)))


def _demos(n_joints: int, d: int = 3, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = 0.004 * np.arange(200)
    c = np.array([0.2, 0.45, 0.7])
    qs = []
    for j in range(d):
        amp = rng.normal(size=(3, 1))
        cols = [rbf_design(t, c + 0.02 * i, np.full(3, 0.01)) @ amp for i in range(n_joints)]
        qs.append(np.hstack(cols) + 0.002 * rng.normal(size=(t.size, n_joints)))
    return t, qs


def test_clsdp_parameter_count_independent_of_joints() -> None:
    t, qs2 = _demos(2)
    m2 = CoupledLSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, n_init=12).fit(t, qs2)
    # the same demonstrations with every joint duplicated: eq. (1) doubles
    # exactly when λ1 doubles, so the optimum has the same p (up to the
    # optimiser's roundoff-level path differences); twice the joints do not
    # mean twice the parameters
    qs4 = [np.hstack([q, q]) for q in qs2]
    m4 = CoupledLSDP(penalty="raw", lambda1=0.1, lambda2=1e-8, n_init=12).fit(t, qs4)
    assert abs(m4.n_features_ - m2.n_features_) <= 1
    assert m4.theta_.shape == (m4.n_features_, 3)
    assert m2.theta_.shape == (m2.n_features_, 3)
    assert m4.primitive_.metrics["n_parameters"] == m4.n_features_
    assert m4.centers_.shape == (4, m4.n_features_)
    # four joints with their own shapes (not duplicates) still share p rows
    t4, qs_4 = _demos(4)
    m4b = CoupledLSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, n_init=12).fit(t4, qs_4)
    assert m4b.n_features_ <= m2.n_features_ + 2
    assert m4b.primitive_.metrics["n_parameters"] == m4b.n_features_
    for j in range(3):
        pred = m2.predict(t, demo=j)
        assert np.linalg.norm(pred - qs2[j]) < 0.1
        np.testing.assert_allclose(m2.primitive_.evaluate(t, demo=j), pred, atol=1e-10)


def test_clsdp_resamples_different_lengths() -> None:
    t, qs = _demos(2)
    t_short = t[:150] * (t[-1] / t[149])
    qs_in = [qs[0], np.column_stack([np.interp(t_short, t, qs[1][:, i]) for i in range(2)])[:150]]
    model = CoupledLSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, n_init=12).fit([t, t_short], qs_in)
    assert model.resampled_
    assert any("resampled" in note for note in model.primitive_.notes)
    assert model.primitive_.coupling == "demo" and model.primitive_.method == "clsdp"
    assert model.predict(t, demo=1).shape == (t.size, 2)


def test_real_serve_reaches_targets(serves) -> None:
    """Default λ's on a real serve: residual ≤ 0.6 with at most 10 features."""
    t, q = serves[0]
    model = LSDP().fit(t, q)
    m = model.primitive_.metrics
    assert m["residual_norm"] <= 0.6
    assert model.n_features_ <= 10
    assert m["n_parameters"] == 7 * model.n_features_


def test_everything_pruned_gives_constant_model() -> None:
    t, q, _ = _sparse_signal()
    seen = []
    model = LSDP(penalty="raw", lambda1=1e6).fit(t, q, callback=seen.append)
    assert model.n_features_ == 0 and len(seen) == 1 and seen[0]["n_features"] == 0
    np.testing.assert_allclose(model.predict(t), np.broadcast_to(q.mean(0), q.shape))
    assert Primitive.from_json(model.primitive_.to_json()).evaluate(t).shape == q.shape


def test_random_state_makes_jittered_start_reproducible() -> None:
    t, q, _ = _sparse_signal()
    a = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, init_jitter=0.3, random_state=7).fit(t, q)
    b = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, init_jitter=0.3, random_state=7).fit(t, q)
    np.testing.assert_array_equal(a.centers_, b.centers_)
    np.testing.assert_array_equal(a.theta_, b.theta_)
    # ... and the seed is used at all: another seed starts (and ends) elsewhere
    c = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8, init_jitter=0.3, random_state=8).fit(t, q)
    assert a.centers_.shape != c.centers_.shape or not np.array_equal(a.centers_, c.centers_)


def test_warm_start_from_an_empty_model_starts_cold() -> None:
    """Issue 24 #6: λ1 at the top (every feature pruned), then a re-fit warm-started from it."""
    t, q, _ = _sparse_signal()
    with pytest.warns(UserWarning, match="every feature was pruned"):
        empty = LSDP(lambda1=1.0).fit(t, q)
    assert empty.n_features_ == 0
    cold = LSDP(lambda1=1e-3).fit(t, q)
    for src in (empty, empty.primitive_, Primitive.from_json(empty.primitive_.to_json())):
        again = LSDP(lambda1=1e-3).fit(t, q, warm_start_from=src)
        assert not again.warm_started_
        assert again.n_features_ == cold.n_features_ > 0
        np.testing.assert_allclose(again.theta_, cold.theta_)
    # an empty model of other data is still refused (its joints do not match)
    with pytest.raises(ValueError, match="joints"):
        LSDP(lambda1=1e-3).fit(t, q[:, :1], warm_start_from=empty)


def test_clsdp_warm_start_from_an_empty_model_starts_cold() -> None:
    t, q, _ = _sparse_signal()
    qs = [q, 1.2 * q + 0.05]
    with pytest.warns(UserWarning, match="every feature was pruned"):
        empty = CoupledLSDP(lambda1=1.0).fit(t, qs)
    assert empty.n_features_ == 0
    again = CoupledLSDP(lambda1=2e-3).fit(t, qs, warm_start_from=empty.primitive_)
    assert not again.warm_started_ and again.n_features_ > 0
