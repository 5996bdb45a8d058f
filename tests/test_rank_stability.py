"""Ranking stability under resampling, θ's spread and the perturbation family."""

from __future__ import annotations

import numpy as np
import pytest

from app.core import LSDP, CoupledLSDP, Primitive
from app.core.evaluate.perturb import perturb_family, theta_std
from app.core.evaluate.resample import block_indices, block_length
from app.core.evaluate.stability import match_features, ranking_stability
from tests.rank_helpers import STRONG, T, coupled_signals, ranked_primitive, signal


def test_block_length_follows_the_residual_correlation() -> None:
    rng = np.random.default_rng(0)
    white = rng.normal(size=(1000, 3))
    assert block_length(white) == 10                       # ⌈1000^(1/3)⌉
    ar = np.zeros((1000, 3))
    e = rng.normal(size=(1000, 3))
    for i in range(1, 1000):                               # AR(1), ρ = 0.98: correlation time ~50
        ar[i] = 0.98 * ar[i - 1] + e[i]
    assert 15 <= block_length(ar) <= 250               # the sample ACF is biased low
    idx = block_indices(rng, 100, 7, 4)
    assert idx.shape == (4, 100) and idx.min() >= 0 and idx.max() < 100
    # blocks are runs of consecutive (circular) samples
    steps = np.diff(idx, axis=1) % 100
    assert np.mean(steps == 1) >= 6 / 7 - 1e-9


def test_known_features_rank_first_and_stably() -> None:
    rng = np.random.default_rng(1)
    q = signal(rng, noise=0.003)
    p = ranked_primitive(T, q)
    assert set(p.ranking["order"][:3]) == set(STRONG)
    for order in ("entry", "contribution"):
        st = ranking_stability(p, T, q, n_resamples=30, mode="fixed", order=order, seed=1)
        assert set(st.reference[:3]) == set(STRONG)
        assert st.set_agreement[2] >= 0.95
        assert np.all(st.top_k_frequency[list(STRONG)] >= 0.95)
        assert st.verdict.startswith("top 3 stable in")
        assert st.scheme == "residual-blocks" and st.block_length >= 7


def test_pure_noise_is_reported_unstable() -> None:
    rng = np.random.default_rng(2)
    q = rng.normal(size=(T.size, 3)) * 0.01
    p = ranked_primitive(T, q)
    st = ranking_stability(p, T, q, n_resamples=20, mode="fixed", seed=2)
    assert st.set_agreement[2] < 0.5
    assert st.verdict.startswith("order not determined by these demonstrations: record more")


def test_demonstration_bootstrap_for_clsdp() -> None:
    rng = np.random.default_rng(3)
    good = coupled_signals(rng)
    p = ranked_primitive(T, good, coupling="demo")
    st = ranking_stability(p, T, good, n_resamples=20, mode="fixed", seed=3)
    assert st.scheme == "demonstrations" and st.block_length is None
    assert set(st.reference[:3]) == set(STRONG) and st.set_agreement[2] >= 0.95
    assert st.verdict.startswith("top 3 stable")
    # demonstrations that disagree on what matters: each has other strong features
    wild = [coupled_signals(np.random.default_rng(10 + s), d=1, strong=tuple(rng.choice(8, 3, replace=False)))[0]
            for s in range(5)]
    p2 = ranked_primitive(T, wild, coupling="demo")
    st2 = ranking_stability(p2, T, wild, n_resamples=20, mode="fixed", seed=3)
    assert st2.set_agreement[2] < 0.5
    assert st2.verdict.startswith("order not determined")
    few = ranking_stability(ranked_primitive(T, good[:2], coupling="demo"), T, good[:2],
                            n_resamples=5, mode="fixed")
    assert "too few" in few.verdict


def test_refit_mode_with_progress_and_cancel() -> None:
    t = np.linspace(0.0, 1.0, 120)
    q = np.column_stack([np.sin(2 * np.pi * t), np.cos(3 * t) * 0.5, t ** 2])
    q = q + 0.002 * np.random.default_rng(4).normal(size=q.shape)
    p = LSDP(lambda1=0.01).fit(t, q).primitive_
    seen: list[tuple[int, int]] = []
    st = ranking_stability(p, t, q, n_resamples=4, callback=lambda d, n: seen.append((d, n)))
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert st.mode == "refit" and st.ranks.shape == (4, p.n_features) and not st.cancelled
    stop = ranking_stability(p, t, q, n_resamples=4, callback=lambda d, n: d < 2)
    assert stop.cancelled and stop.n_resamples == 2
    # the figures go into the model file and are validated on load
    ranking = {**p.ranking, "stability": st.to_dict()}
    from dataclasses import replace
    p2 = Primitive.from_json(replace(p, ranking=ranking).to_json())
    assert p2.ranking["stability"]["verdict"] == st.verdict
    bad = p2.to_dict()
    bad["ranking"]["stability"]["set_agreement"] = [2.0] * p.n_features
    with pytest.raises(ValueError, match=r"ranking.stability.set_agreement\[0\]"):
        Primitive.from_dict(bad)


def test_refit_mode_for_clsdp_resamples_demonstrations() -> None:
    t = np.linspace(0.0, 1.0, 80)
    rng = np.random.default_rng(5)
    qs = [np.column_stack([np.sin(2 * np.pi * t + 0.1 * j), 0.5 * t]) + 0.003 * rng.normal(size=(80, 2))
          for j in range(4)]
    p = CoupledLSDP(lambda1=0.05, n_init=12).fit(t, qs).primitive_
    st = ranking_stability(p, t, qs, n_resamples=2, seed=0)
    assert st.scheme == "demonstrations" and st.ranks.shape == (2, p.n_features)


def test_match_features_pairs_moved_features_and_rejects_far_ones() -> None:
    p = ranked_primitive(T, signal(np.random.default_rng(6)))
    from dataclasses import replace
    perm = np.array([3, 0, 1, 2, 5, 4, 7, 6])
    C = p.centers[:, perm] + 0.2 * np.sqrt(p.widths[:, perm])
    moved = replace(p, centers=C, widths=p.widths[:, perm], theta=p.theta[perm])
    assert match_features(p, moved).tolist() == perm.tolist()
    far = replace(moved, centers=moved.centers + 5.0)
    assert np.all(match_features(p, far) == -1)


def test_theta_std_scales_with_the_residuals_and_perturbation_moves_one_row() -> None:
    rng = np.random.default_rng(7)
    q = signal(rng, noise=0.004)
    p = ranked_primitive(T, q)
    fit = np.column_stack([p.evaluate(T)])
    s1 = theta_std(p, T, q, seed=3)
    s2 = theta_std(p, T, fit + 2.0 * (q - fit), seed=3)   # same residual pattern, twice as large
    assert np.allclose(s2.std, 2.0 * s1.std, rtol=1e-6)
    assert "block bootstrap" in s1.source and s1.block_length >= 7
    none = theta_std(p, None, None)
    assert np.allclose(none.std, 0.1 * np.abs(p.theta)) and "no demonstration" in none.source
    j = p.ranking["order"][0]
    fam = perturb_family(p, j, s1, n_std=2.0, steps=5)
    assert fam.scales.tolist() == [-2.0, -1.0, 0.0, 1.0, 2.0]
    assert np.allclose(fam.primitives[2].evaluate(T), p.evaluate(T))
    for s, m in zip(fam.scales, fam.primitives):
        diff = m.theta - p.theta
        assert np.allclose(np.delete(diff, j, axis=0), 0.0)
        assert np.allclose(diff[j], s * s1.std[j])
    assert fam.reports == [None] * 5
    # a loose limit passes; a velocity limit below the movement's own fails every member
    peak = np.abs(p.evaluate(np.linspace(T[0], T[-1], 501), derivative=1)).max()
    ok = perturb_family(p, j, s1, limits={"vel_limits": 10 * peak})
    assert ok.all_ok
    tight = perturb_family(p, j, s1, limits={"vel_limits": 0.5 * peak})
    assert not tight.all_ok and all(not r.ok for r in tight.reports)
    with pytest.raises(ValueError, match="feature"):
        perturb_family(p, 99, s1)


def test_verdict_names_a_neighbouring_stable_set() -> None:
    """Two features trading places across the top-3 boundary: the top-4 set is still stable."""
    from app.core.evaluate.stability import Stability, _summarise

    rng = np.random.default_rng(8)
    ranks = np.tile(np.arange(6), (40, 1))
    swap = rng.random(40) < 0.6
    ranks[swap, 2], ranks[swap, 3] = 3, 2                   # features 2 and 3 trade ranks 3 and 4
    freq, agree, order_agree, stable_k = _summarise(ranks, list(range(6)), 3)
    st = Stability("residual-blocks", "fixed", "entry", list(range(6)), ranks, 3, freq, agree, order_agree,
                   stable_k, 40, 10, 0)
    assert agree[2] < 0.5 and agree[3] == 1.0
    assert st.verdict.startswith("top 3 not determined") and "top-4 set is stable in 100 %" in st.verdict
    assert "#2, #3 trade places" in st.verdict
