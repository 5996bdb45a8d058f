"""The exact multi-task Lasso path (app.core.rank.path) against independent references.

References: the exact solver of eq. (1) (:func:`app.core.fit.enet.elastic_net`,
coordinate descent + active-set Newton polish until the optimality
conditions hold) just above and just below each reported entry λ1, and
scikit-learn's ``lasso_path`` at tol 1e-10 for the norm curves on the grid.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import lasso_path

from app.core.fit.basis import rbf_design
from app.core.fit.enet import compress_gram, elastic_net, gram
from app.core.rank.ranking import regularisation_path
from app.core.rank.path import group_lasso_path

REL = 1e-3          # entry λ1 must be within this (relative) of the exact one

PROPS = settings(max_examples=12, deadline=None, database=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _reduced(X, Xdd, Y, lambda2):
    """The k × k problem with the same minimiser of eq. (1) (λ2 folded in)."""
    G, b, _ = gram(X, Xdd, Y, lambda2)
    Xc, Yc = compress_gram(G, b)
    return Xc, Yc


def _active(Xc, Yc, lam):
    """Rows of the exact optimum above 1e-6 of the largest (a row of norm ~1e-7 that sits on its
    optimality boundary over a whole stretch of λ — near-collinear features — is no entry).

    None where the reference itself does not meet the optimality conditions (its polish stops
    short on some near-singular Grams); such a λ says nothing.
    """
    res = elastic_net(Xc, np.zeros_like(Xc), Yc, lam, 0.0)
    if res.kkt > 1e-8:
        return None
    nrm = np.linalg.norm(res.theta, axis=1)
    return nrm > 1e-6 * max(float(nrm.max()), 1e-300)


def _is(flags, j, want):
    return flags is None or bool(flags[j]) == want


def _check_entries(X, Xdd, Y, r, lambda2, rel=REL):
    """Each entered feature is zero in the exact optimum just above its entry and non-zero just below."""
    Xc, Yc = _reduced(X, Xdd, Y, lambda2)
    lam_max = r.lambda1_grid[0]
    for rank, (j, lam) in enumerate(zip(r.order, r.entry_lambda1)):
        if lam <= 0.0:
            # never entered on the grid: zero at its last point
            assert _is(_active(Xc, Yc, r.lambda1_grid[-1] * (1 + rel)), j, False)
            assert np.all(r.curves[j] == 0.0)
            continue
        if lam < lam_max * (1 - 1e-9):
            assert _is(_active(Xc, Yc, lam * (1 + rel)), j, False), f"feature {j} (rank {rank}) active above its entry {lam}"
        if lam * (1 - rel) >= r.lambda1_grid[-1] * (1 - 1e-9):
            assert _is(_active(Xc, Yc, lam * (1 - rel)), j, True), f"feature {j} (rank {rank}) inactive below its entry {lam}"


def _reference_curves(X, Xdd, Y, lambda2, lam, curves=None):
    """‖θ_j‖ on the grid from lasso_path at tol 1e-10; where it disagrees with ``curves`` the
    exact solver decides (coordinate descent stalls on near-singular Grams even at that tol)."""
    Xc, Yc = _reduced(X, Xdd, Y, lambda2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        _, coefs, _ = lasso_path(Xc, Yc, alphas=lam / (2.0 * Xc.shape[0]), max_iter=200000, tol=1e-10)
    ref = np.linalg.norm(np.transpose(coefs, (1, 2, 0)), axis=2)
    if curves is not None:
        bad = np.flatnonzero(np.abs(curves - ref).max(axis=0) > 1e-3 * max(ref.max(), 1e-300))
        for i in bad:
            res = elastic_net(Xc, np.zeros_like(Xc), Yc, lam[i], 0.0)
            if res.kkt <= 1e-8:
                ref[:, i] = np.linalg.norm(res.theta, axis=1)
    return ref


def _order_consistent(r, tol=2 * REL):
    """The order, the entries and the curves agree: entries decrease along the order (ties broken
    by the final norm), and each curve is zero on the grid above its feature's entry (an entry
    within ``tol`` of a grid point may fall on either side of it; a row may leave again below)."""
    e = np.asarray(r.entry_lambda1)
    assert np.all(np.diff(e) <= 0.0)
    assert sorted(r.order) == list(range(len(r.order)))
    for a, b in zip(r.order, r.order[1:]):
        if r.entry_lambda1[r.order.index(a)] == r.entry_lambda1[r.order.index(b)]:
            assert r.curves[a, -1] >= r.curves[b, -1]
    grid = np.asarray(r.lambda1_grid)
    for j, lam in zip(r.order, e):
        c = r.curves[j]
        if lam <= 0.0:
            assert np.all(c == 0.0)
            continue
        assert np.all(c[grid > lam * (1 + tol)] == 0.0)


def _rbf_problem(rng, N, k, m, width, lambda2):
    t = np.linspace(0.0, 1.0, N)
    c = np.sort(rng.uniform(0.0, 1.0, k))
    s = np.full(k, width) * rng.uniform(0.7, 1.4, k)
    X = rbf_design(t, c, s)
    X = X - X.mean(axis=0)
    Xdd = rbf_design(t, c, s, 2)
    theta = rng.normal(size=(k, m)) * rng.uniform(0.05, 1.0, k)[:, None]
    Y = X @ theta + 0.01 * rng.normal(size=(N, m))
    return X, Xdd, Y - Y.mean(axis=0), lambda2


def _gauss_problem(rng, N, k, m, corr):
    Z = rng.normal(size=(N, k))
    X = Z + corr * rng.normal(size=(N, 1))          # correlated columns for corr > 0
    Xdd = rng.normal(size=(N, k))
    theta = rng.normal(size=(k, m)) * (rng.uniform(size=(k, 1)) < 0.6)
    Y = X @ theta + 0.3 * rng.normal(size=(N, m))
    return X, Xdd, Y, 1e-3


@PROPS
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(1, 10), m=st.integers(2, 7),
       kind=st.sampled_from(["gauss", "correlated", "rbf", "rbf-narrow"]),
       rel_l1=st.floats(1e-3, 0.3))
def test_path_matches_the_exact_solver(seed: int, k: int, m: int, kind: str, rel_l1: float) -> None:
    rng = np.random.default_rng(seed)
    if kind == "gauss":
        X, Xdd, Y, l2 = _gauss_problem(rng, 80, k, m, 0.0)
    elif kind == "correlated":
        X, Xdd, Y, l2 = _gauss_problem(rng, 80, k, m, 3.0)
    elif kind == "rbf":
        X, Xdd, Y, l2 = _rbf_problem(rng, 200, k, m, 0.004, 1e-8)
    else:  # heavily overlapping features, tiny smoothing: ill-conditioned Gram
        X, Xdd, Y, l2 = _rbf_problem(rng, 200, k, m, 0.03, 1e-12)
    lam_max = float(np.max(np.linalg.norm(2 * X.T @ Y, axis=1)))
    r = regularisation_path(X, Xdd, Y, lambda1=rel_l1 * lam_max, lambda2=l2)
    assert r.source == "multitask_lasso_path"
    _order_consistent(r)
    _check_entries(X, Xdd, Y, r, l2)
    ref = _reference_curves(X, Xdd, Y, l2, r.lambda1_grid, r.curves)
    assert np.abs(r.curves - ref).max() <= 1e-3 * max(ref.max(), 1e-300)


@pytest.mark.parametrize("n_grid", [3, 6, 60])
def test_several_entries_between_grid_points(n_grid: int) -> None:
    """A coarse grid puts several entries into one interval: each is still exact."""
    rng = np.random.default_rng(7)
    X, Xdd, Y, l2 = _rbf_problem(rng, 300, 10, 5, 0.006, 1e-9)
    lam_max = float(np.max(np.linalg.norm(2 * X.T @ Y, axis=1)))
    r = regularisation_path(X, Xdd, Y, lambda1=0.002 * lam_max, lambda2=l2, n_grid=n_grid)
    assert r.lambda1_grid.size == n_grid
    _order_consistent(r)
    _check_entries(X, Xdd, Y, r, l2)
    fine = regularisation_path(X, Xdd, Y, lambda1=0.002 * lam_max, lambda2=l2, n_grid=200)
    assert r.order == fine.order
    np.testing.assert_allclose(r.entry_lambda1, fine.entry_lambda1, rtol=2e-4)


def test_single_feature_is_closed_form() -> None:
    """k = 1: θ(λ) = b (1 − λ/‖2b‖) / G, entering at λ_max."""
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 1))
    Y = rng.normal(size=(50, 3))
    r = regularisation_path(X, np.zeros_like(X), Y, lambda1=0.05, lambda2=0.0, n_grid=20)
    G = float(X[:, 0] @ X[:, 0])
    bn = float(np.linalg.norm(X[:, 0] @ Y))
    assert r.order == [0]
    assert r.entry_lambda1[0] == pytest.approx(2 * bn, rel=1e-12)
    expect = np.maximum(bn * (1 - r.lambda1_grid / (2 * bn)) / G, 0.0)
    np.testing.assert_allclose(r.curves[0], expect, rtol=0, atol=1e-4 * expect.max())
    assert r.entry_x_norm[0] == pytest.approx(0.0, abs=1e-9)


def test_a_feature_that_never_enters() -> None:
    """A feature orthogonal to the targets and to every other feature stays at zero."""
    rng = np.random.default_rng(2)
    N = 120
    Q, _ = np.linalg.qr(rng.normal(size=(N, 6)))
    X = Q[:, :5] * np.array([3.0, 2.0, 1.5, 1.0, 0.5])
    Y = Q[:, :4] @ rng.normal(size=(4, 3))          # lies in the span of features 0 … 3
    r = regularisation_path(X, np.zeros_like(X), Y, lambda1=1e-3, lambda2=0.0)
    assert r.order[-1] == 4
    assert r.entry_lambda1[-1] == 0.0
    assert np.all(r.curves[4] == 0.0)
    assert r.entry_x_norm[4] == pytest.approx(r.x_norm[-1])   # never entered: the path's end
    _check_entries(X, np.zeros_like(X), Y, r, 0.0)


def test_targets_orthogonal_to_every_feature() -> None:
    X = np.zeros((30, 4))
    X[:15, :] = np.random.default_rng(0).normal(size=(15, 4))
    Y = np.zeros((30, 2))
    Y[15:, :] = 1.0
    r = regularisation_path(X, np.zeros_like(X), Y - 0.0, lambda1=0.1, lambda2=0.0)
    assert r.entry_lambda1 == [0.0] * 4
    assert sorted(r.order) == [0, 1, 2, 3]
    assert np.all(r.curves == 0.0)


@PROPS
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(1e-3, 1e3), m=st.integers(2, 6))
def test_scaling_the_targets_scales_the_path(seed: int, scale: float, m: int) -> None:
    rng = np.random.default_rng(seed)
    X, Xdd, Y, l2 = _rbf_problem(rng, 150, 8, m, 0.005, 1e-8)
    lam_max = float(np.max(np.linalg.norm(2 * X.T @ Y, axis=1)))
    r = regularisation_path(X, Xdd, Y, lambda1=0.01 * lam_max, lambda2=l2)
    s = regularisation_path(X, Xdd, scale * Y, lambda1=0.01 * lam_max * scale, lambda2=l2)
    assert s.order == r.order
    np.testing.assert_allclose(s.entry_lambda1, scale * np.asarray(r.entry_lambda1), rtol=1e-4)
    np.testing.assert_allclose(s.lambda1_grid, scale * r.lambda1_grid, rtol=1e-12)
    # curves to the path's accuracy (solved points ~1e-5, interpolated grid points ~1e-4)
    np.testing.assert_allclose(s.curves, scale * r.curves, rtol=0, atol=3e-4 * scale * r.curves.max())
    np.testing.assert_allclose(s.x_norm, r.x_norm, atol=3e-4)


@PROPS
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(2, 6))
def test_permuting_the_features_permutes_the_order(seed: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    X, Xdd, Y, l2 = _rbf_problem(rng, 150, 9, m, 0.005, 1e-8)
    perm = rng.permutation(9)
    lam_max = float(np.max(np.linalg.norm(2 * X.T @ Y, axis=1)))
    r = regularisation_path(X, Xdd, Y, lambda1=0.01 * lam_max, lambda2=l2)
    p = regularisation_path(X[:, perm], Xdd[:, perm], Y, lambda1=0.01 * lam_max, lambda2=l2)
    e = np.asarray(r.entry_lambda1)
    n_in = int(np.sum(e > 0))          # features that never enter tie (at 0) and keep index order
    # features entering within 1e-6 of each other may swap; elsewhere the order maps exactly
    if np.all(np.abs(np.diff(e[:n_in])) > 1e-6 * e.max()):
        assert [int(perm[j]) for j in p.order[:n_in]] == r.order[:n_in]
    assert sorted(int(perm[j]) for j in p.order[n_in:]) == sorted(r.order[n_in:])
    np.testing.assert_allclose(p.entry_lambda1, r.entry_lambda1, rtol=1e-4)
    np.testing.assert_allclose(p.curves, r.curves[perm], rtol=0, atol=3e-4 * r.curves.max())


def test_one_column_stays_lars() -> None:
    rng = np.random.default_rng(4)
    X, Xdd, Y, l2 = _rbf_problem(rng, 150, 6, 1, 0.005, 1e-8)
    r = regularisation_path(X, Xdd, Y[:, 0], lambda1=1e-3, lambda2=l2)
    assert r.source == "lars_path"
    _order_consistent(r)


def test_group_lasso_path_directly() -> None:
    """The core returns one curve per feature on the grid and entries ≥ the grid's end."""
    rng = np.random.default_rng(5)
    X, Xdd, Y, l2 = _rbf_problem(rng, 150, 7, 3, 0.005, 1e-8)
    G, b, _ = gram(X, Xdd, Y, l2)
    lam_max = float(np.max(np.linalg.norm(2 * b, axis=1)))
    lam = np.geomspace(lam_max, 1e-3 * lam_max, 25)
    norms, entry, n_newton = group_lasso_path(G, b, lam)
    assert norms.shape == (7, 25) and entry.shape == (7,)
    assert n_newton > 0
    assert np.all(norms[:, 0] == 0.0)
    assert np.all((entry == 0.0) | (entry >= lam[-1] * (1 - 1e-9)))
    for j in range(7):   # zero before its entry, non-zero (on the grid) after it
        if entry[j] > 0:
            assert np.all(norms[j, lam > entry[j] * (1 + 1e-9)] == 0.0)


@pytest.mark.parametrize("L", [50, 200, 2000])
def test_a_fine_grid_just_below_lambda_max(L: int) -> None:
    """Four rows whose ‖b_j‖ differ by 3e-5 relative on grids of up to 2000 points within 2e-4 of
    λ_max: several entries fall inside one sub-step of a grid point (this crashed with an
    IndexError for L ≥ 200); the curves match the exact solver and the entries do not depend on L
    beyond the path's accuracy (1e-5 relative)."""
    rng = np.random.default_rng(0)
    k, m = 4, 3
    X = rng.normal(size=(50, k))
    G = X.T @ X
    b = rng.normal(size=(k, m))
    b *= ((1.0 + 3e-5 * np.arange(k)) / np.linalg.norm(b, axis=1))[:, None]
    lam_max = float(2.0 * np.linalg.norm(b, axis=1).max())
    lam = np.geomspace(lam_max, lam_max * (1 - 2e-4), L)
    norms, entry, _ = group_lasso_path(G, b, lam)
    coarse = group_lasso_path(G, b, np.geomspace(lam_max, lam_max * (1 - 2e-4), 10))[1]
    assert np.all(entry > 0) and np.all(coarse > 0)
    np.testing.assert_allclose(entry, coarse, rtol=1e-5)
    Xc, Yc = compress_gram(G, b)
    for i in (L // 3, L - 1):
        res = elastic_net(Xc, np.zeros_like(Xc), Yc, float(lam[i]), 0.0)
        ref = np.linalg.norm(res.theta, axis=1)
        assert np.abs(norms[:, i] - ref).max() <= 1e-3 * ref.max()


def test_serves_match_the_exact_solver(serves) -> None:
    """On the five WAM serves (skipped without the data): entries exact to 1e-3, curves to the reference."""
    from app.core.lsdp import LSDP, FitWarning, _stack

    warnings.simplefilter("ignore", FitWarning)
    for t, q in serves:
        model = LSDP().fit(t, q)
        X, Xdd = _stack(t, model.state_)
        Y = q - q.mean(axis=0)
        r = regularisation_path(X, Xdd, Y, lambda1=model.lambda1_, lambda2=model.lambda2_)
        assert r.order == model.ranking_.order
        _order_consistent(r)
        _check_entries(X, Xdd, Y, r, model.lambda2_)
        ref = _reference_curves(X, Xdd, Y, model.lambda2_, r.lambda1_grid, r.curves)
        assert np.abs(r.curves - ref).max() <= 1e-3 * ref.max()
