"""Keep top k: subset re-fits, the residual-against-k curve, the two orders, provenance."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from app.core.fit.basis import rbf_design
from app.core.model.primitive import Primitive, PrimitiveError
from app.core.rank.topk import (
    best_subset,
    contribution_order,
    feature_order,
    keep_top_k,
    order_report,
    refit_subset,
    residual_curve,
    subset_problem,
)
from tests.rank_helpers import STRONG, T, ranked_primitive, signal


def _brute_refit(p: Primitive, t, qs, features, lambda2):
    """θ of J_S by lstsq on the augmented matrix [Ψ_c; √λ2 Ψ̈] (an independent implementation)."""
    S = list(features)
    out_r = []
    qs = [qs] if p.coupling == "joint" else qs
    for j, q in enumerate(qs):
        for i in range(p.n_joints):
            psi = rbf_design(t, p.centers[i, S], p.widths[i, S])
            pdd = rbf_design(t, p.centers[i, S], p.widths[i, S], 2)
            out_r.append((psi - psi.mean(0), pdd, q[:, i] - q[:, i].mean()))
    if p.coupling == "joint":
        res2 = acc2 = 0.0
        for psi, pdd, y in out_r:
            A = np.vstack([psi, np.sqrt(lambda2) * pdd])
            th = np.linalg.lstsq(A, np.concatenate([y, np.zeros_like(y)]), rcond=None)[0]
            res2 += np.sum((y - psi @ th) ** 2)
            acc2 += np.sum((pdd @ th) ** 2)
        return np.sqrt(res2), np.sqrt(acc2)
    n = p.n_joints
    res, acc = [], []
    for j in range(len(qs)):
        blocks = out_r[j * n:(j + 1) * n]
        psi = np.vstack([b[0] for b in blocks])
        pdd = np.vstack([b[1] for b in blocks])
        y = np.concatenate([b[2] for b in blocks])
        A = np.vstack([psi, np.sqrt(lambda2) * pdd])
        th = np.linalg.lstsq(A, np.concatenate([y, np.zeros_like(y)]), rcond=None)[0]
        res.append(np.linalg.norm(y - psi @ th))
        acc.append(np.linalg.norm(pdd @ th))
    return float(np.mean(res)), float(np.mean(acc))


@pytest.fixture(scope="module")
def lsdp_case():
    rng = np.random.default_rng(1)
    q = signal(rng)
    return ranked_primitive(T, q), q


@pytest.fixture(scope="module")
def clsdp_case():
    rng = np.random.default_rng(2)
    qs = [signal(rng, n=2) for _ in range(3)]
    # per-joint features differ (joint 1 shifted), as cLSDP's do
    p = ranked_primitive(T, qs, coupling="demo")
    C = p.centers.copy()
    C[1] += 0.01
    from dataclasses import replace
    return replace(p, centers=C), qs


@pytest.mark.parametrize("case", ["lsdp_case", "clsdp_case"])
def test_curve_matches_every_refit_and_an_independent_lstsq(case, request) -> None:
    p, q = request.getfixturevalue(case)
    pr = subset_problem(p, T, q)
    order = p.ranking["order"]
    curve = residual_curve(pr, order, "entry")
    assert curve.k.tolist() == list(range(len(order) + 1))
    for j in range(1, len(order) + 1):
        fit = refit_subset(pr, order[:j])
        assert fit.residual_norm == pytest.approx(curve.residual[j], rel=1e-7, abs=1e-10)
        assert fit.acceleration_norm == pytest.approx(curve.acceleration[j], rel=1e-6)
    for j in (1, 3, len(order)):
        res, acc = _brute_refit(p, T, q, order[:j], p.lambda2)
        assert curve.residual[j] == pytest.approx(res, rel=1e-6, abs=1e-9)
        assert curve.acceleration[j] == pytest.approx(acc, rel=1e-5)
    assert curve.share.sum() == pytest.approx(1.0)


def test_per_joint_features_are_separate_blocks() -> None:
    """A joint-coupled primitive whose joints have different features re-fits each joint alone."""
    from dataclasses import replace
    rng = np.random.default_rng(3)
    q = signal(rng)
    p = ranked_primitive(T, q)
    C = p.centers.copy()
    C[2] += 0.02
    p2 = replace(p, centers=C)
    pr = subset_problem(p2, T, q)
    assert pr.G0.shape[0] == 3
    for S in ([0], [1, 4, 6], list(range(8))):
        res, acc = _brute_refit(p2, T, q, S, p2.lambda2)
        fit = refit_subset(pr, S)
        assert fit.residual_norm == pytest.approx(res, rel=1e-6)
        assert fit.acceleration_norm == pytest.approx(acc, rel=1e-5)
    curve = residual_curve(pr, contribution_order(pr))
    assert curve.residual[-1] == pytest.approx(refit_subset(pr, range(8)).residual_norm, rel=1e-7)


def test_true_features_rank_first_in_both_orders_and_match_the_exhaustive_best(lsdp_case) -> None:
    p, q = lsdp_case
    pr = subset_problem(p, T, q)
    assert set(feature_order(pr, "entry")[:3]) == set(STRONG)
    contrib = contribution_order(pr)
    assert sorted(contrib) == list(range(8))
    assert set(contrib[:3]) == set(STRONG)
    best = best_subset(pr, 3)
    assert best is not None and set(best.features.tolist()) == set(STRONG)
    rep = order_report(pr, 3)
    assert rep["best"]["residual_norm"] <= rep["entry"]["top"]["residual_norm"] + 1e-12
    assert rep["entry"]["top"]["residual_norm"] < rep["entry"]["last"]["residual_norm"]


def test_backward_elimination_drops_the_least_harmful_feature_each_step() -> None:
    rng = np.random.default_rng(4)
    q = rng.normal(size=(T.size, 2)).cumsum(axis=0) * 0.01   # no true sparsity
    p = ranked_primitive(T, q)
    pr = subset_problem(p, T, q)
    order = contribution_order(pr)
    active = list(range(8))
    for dropped in order[:0:-1]:                                  # removals, first to last
        scores = {r: refit_subset(pr, [f for f in active if f != r]).residual_norm for r in active}
        assert scores[dropped] == pytest.approx(min(scores.values()), rel=1e-9)
        active.remove(dropped)
    assert active == [order[0]]


def test_best_subset_is_the_brute_force_minimum() -> None:
    rng = np.random.default_rng(5)
    q = rng.normal(size=(T.size, 2)).cumsum(axis=0) * 0.01
    p = ranked_primitive(T, q)
    pr = subset_problem(p, T, q)
    for size in (1, 2, 3):
        fits = [refit_subset(pr, c) for c in itertools.combinations(range(8), size)]
        best = best_subset(pr, size)
        assert best.residual_norm == pytest.approx(min(f.residual_norm for f in fits), rel=1e-9)
    assert best_subset(pr, 4, max_subsets=10) is None


def test_keep_top_k_writes_a_valid_model_file(lsdp_case) -> None:
    p, q = lsdp_case
    pr = subset_problem(p, T, q)
    for kind in ("entry", "contribution"):
        kept = keep_top_k(pr, 3, kind)
        assert kept.n_features == 3
        again = Primitive.from_json(kept.to_json())
        assert again == kept
        assert again.ranking["kept"]["features"] == feature_order(pr, kind)[:3]
        assert again.ranking["kept"]["order_kind"] == kind
        assert again.ranking["kept"]["target"] == "demonstrations"
        # the stored norms are those of the model evaluated on the demonstration
        assert again.metrics["residual_norm"] == pytest.approx(np.linalg.norm(q - again.evaluate(T)), rel=1e-9)
        assert again.metrics["n_parameters"] == 3 * 3
        fast = keep_top_k(pr, 3, kind, metrics=False, path=False)
        assert fast.metrics["residual_norm"] == pytest.approx(kept.metrics["residual_norm"], rel=1e-9)
        assert np.allclose(fast.evaluate(T), kept.evaluate(T))


@pytest.mark.parametrize("case", ["lsdp_case", "clsdp_case"])
def test_keeping_all_features_of_the_primitive_itself_reproduces_it(case, request) -> None:
    """Target = the primitive's own trajectory: with λ2 = 0 all K features reproduce it exactly."""
    p, _ = request.getfixturevalue(case)
    pr = subset_problem(p, lambda2=0.0)
    assert pr.target == "primitive"
    kept = keep_top_k(pr, p.n_features, "entry", metrics=False)
    for j in range(p.n_demos):
        assert np.allclose(kept.evaluate(pr.t, demo=j), p.evaluate(pr.t, demo=j), atol=1e-8)
    curve = residual_curve(pr, feature_order(pr, "entry"))
    assert curve.residual[-1] < 1e-6 and curve.residual[0] > 0.1


def test_bad_inputs_are_named(lsdp_case) -> None:
    p, q = lsdp_case
    with pytest.raises(ValueError, match="expected shape"):
        subset_problem(p, T, q[:, :2])
    pr = subset_problem(p, T, q)
    with pytest.raises(ValueError, match="k: expected"):
        keep_top_k(pr, 0)
    with pytest.raises(ValueError, match="order"):
        feature_order(pr, "alphabetical")
    with pytest.raises(ValueError, match="repeated"):
        refit_subset(pr, [1, 1])


def test_provenance_is_validated_on_load(lsdp_case) -> None:
    p, q = lsdp_case
    kept = keep_top_k(subset_problem(p, T, q), 3, "contribution")
    d = kept.to_dict()
    bad = {**d, "ranking": {**d["ranking"], "order_kind": "alphabetical"}}
    with pytest.raises(PrimitiveError, match="ranking.order_kind"):
        Primitive.from_dict(bad)
    bad = {**d, "ranking": {**d["ranking"], "kept": {**d["ranking"]["kept"], "features": [0, 0, 1]}}}
    with pytest.raises(PrimitiveError, match="ranking.kept.features"):
        Primitive.from_dict(bad)
    bad = {**d, "ranking": {**d["ranking"], "contribution_order": [0, 1]}}
    with pytest.raises(PrimitiveError, match="ranking.contribution_order"):
        Primitive.from_dict(bad)


def test_clsdp_joint_signs_enter_the_subset_problem(clsdp_case) -> None:
    """A cLSDP primitive whose joint 1 has sign −1, on data with joint 1 flipped, is the same subset
    problem as the unsigned one on the original data: the same curve, the same kept movement."""
    from dataclasses import replace

    p, qs = clsdp_case
    flip = np.array([1.0, -1.0])
    # the same movement around flipped means: q_1 → −q_1, so intercept_1 → −intercept_1
    signed = replace(p, signs=flip, intercepts=p.intercepts * flip[:, None])
    flipped = [q * flip for q in qs]
    np.testing.assert_allclose(signed.evaluate(T, 0, 1), p.evaluate(T, 0, 1) * flip, atol=1e-12)
    order = p.ranking["order"]
    a = residual_curve(subset_problem(p, T, qs), order, "entry")
    b = residual_curve(subset_problem(signed, T, flipped), order, "entry")
    np.testing.assert_allclose(b.residual, a.residual, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.acceleration, a.acceleration, rtol=1e-9, atol=1e-12)
    ka = keep_top_k(subset_problem(p, T, qs), 3)
    kb = keep_top_k(subset_problem(signed, T, flipped), 3)
    assert kb.signs.tolist() == flip.tolist()
    for j in range(len(qs)):
        np.testing.assert_allclose(kb.evaluate(T, 0, j), ka.evaluate(T, 0, j) * flip, atol=1e-9)
