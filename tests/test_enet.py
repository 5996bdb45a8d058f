"""Elastic Net of eq. (1): optimality conditions, Lasso transform vs a direct solver."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core.fit.basis import rbf_design
from app.core.fit.enet import STRUCTURED_SIZE, elastic_net, enet_cost, group_newton_solve, kkt_violation, sklearn_alpha


def _problem(k: int = 15, m: int = 3, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 120)
    c = np.linspace(0.0, 1.0, k)
    s = np.full(k, (1.2 / (k - 1)) ** 2)
    Psi = rbf_design(t, c, s)
    Pdd = rbf_design(t, c, s, 2)
    theta_true = np.zeros((k, m))
    theta_true[[1, k // 2, k - 2]] = rng.normal(size=(3, m))
    Y = Psi @ theta_true + 0.01 * rng.normal(size=(t.size, m))
    return Psi, Pdd, Y - Y.mean(0)


def _prox_grad(Psi, Pdd, Y, lambda1, lambda2, iters=200000):
    """Direct solver of eq. (1): accelerated proximal gradient (FISTA), no sklearn."""
    G = Psi.T @ Psi + lambda2 * Pdd.T @ Pdd
    b = Psi.T @ Y
    L = 2.0 * np.linalg.eigvalsh(G).max()
    x = np.zeros_like(b)
    z = x.copy()
    tk = 1.0
    for _ in range(iters):
        g = 2.0 * (G @ z - b)
        v = z - g / L
        nrm = np.linalg.norm(v, axis=1, keepdims=True)
        x_new = np.maximum(0.0, 1.0 - (lambda1 / L) / np.maximum(nrm, 1e-300)) * v
        t_new = (1 + np.sqrt(1 + 4 * tk * tk)) / 2
        z = x_new + ((tk - 1) / t_new) * (x_new - x)
        if np.max(np.abs(x_new - x)) < 1e-14:
            x = x_new
            break
        x, tk = x_new, t_new
    return x


@pytest.mark.parametrize("compress", [True, False])
def test_kkt_conditions_hold(compress: bool) -> None:
    Psi, Pdd, Y = _problem()
    lam1, lam2 = 1.0, 1e-6
    res = elastic_net(Psi, Pdd, Y, lam1, lam2, compress=compress)
    assert res.kkt < 1e-8
    assert kkt_violation(Psi, Pdd, Y, res.theta, lam1, lam2) < 1e-8
    # explicit conditions of eq. (1)
    g = 2.0 * (Psi.T @ (Psi @ res.theta - Y) + lam2 * Pdd.T @ (Pdd @ res.theta))
    nrm = np.linalg.norm(res.theta, axis=1)
    for j in range(res.theta.shape[0]):
        if nrm[j] > 0:
            np.testing.assert_allclose(g[j], -lam1 * res.theta[j] / nrm[j], atol=1e-8 * lam1 + 1e-10)
        else:
            assert np.linalg.norm(g[j]) <= lam1 * (1 + 1e-8)
    assert 1 <= res.n_features < Psi.shape[1]


def test_lasso_transform_equals_direct_solver() -> None:
    Psi, Pdd, Y = _problem(k=10, m=2, seed=1)
    lam1, lam2 = 0.1, 3e-6
    res = elastic_net(Psi, Pdd, Y, lam1, lam2)
    direct = _prox_grad(Psi, Pdd, Y, lam1, lam2)
    assert abs(res.cost - enet_cost(Psi, Pdd, Y, direct, lam1, lam2)) < 1e-9
    np.testing.assert_allclose(res.theta, direct, atol=1e-6)
    assert set(np.flatnonzero(res.active)) == set(np.flatnonzero(np.linalg.norm(direct, axis=1) > 1e-8))


def test_alpha_mapping_matches_sklearn_objective() -> None:
    """Plain sklearn on the augmented data with alpha = λ1/(2·2N) solves eq. (1)."""
    from sklearn.linear_model import MultiTaskLasso

    Psi, Pdd, Y = _problem(k=8, m=2, seed=2)
    lam1, lam2 = 0.2, 1e-6
    X = np.vstack([Psi, np.sqrt(lam2) * Pdd])
    Ya = np.vstack([Y, np.zeros_like(Y)])
    sk = MultiTaskLasso(alpha=sklearn_alpha(lam1, X.shape[0]), fit_intercept=False,
                        tol=1e-12, max_iter=100000).fit(X, Ya)
    res = elastic_net(Psi, Pdd, Y, lam1, lam2)
    np.testing.assert_allclose(sk.coef_.T, res.theta, atol=1e-5)


def test_warm_start_and_weights() -> None:
    Psi, Pdd, Y = _problem()
    lam1, lam2 = 1.0, 1e-6
    cold = elastic_net(Psi, Pdd, Y, lam1, lam2)
    warm = elastic_net(Psi, Pdd, Y, lam1 * 1.1, lam2, theta0=cold.theta)
    assert warm.kkt < 1e-8
    # weights: a heavily weighted feature is switched off
    w = np.ones(Psi.shape[1])
    j = int(np.argmax(np.linalg.norm(cold.theta, axis=1)))
    w[j] = 1e4
    res = elastic_net(Psi, Pdd, Y, lam1, lam2, weights=w)
    assert not res.active[j]
    assert kkt_violation(Psi, Pdd, Y, res.theta, lam1, lam2, weights=w) < 1e-8


def test_bad_lambdas() -> None:
    Psi, Pdd, Y = _problem()
    with pytest.raises(ValueError, match="lambda"):
        elastic_net(Psi, Pdd, Y, -1.0, 0.0)


@pytest.mark.parametrize("k, m, flat", [(1, 3, 0), (4, 2, 0), (10, 7, 0), (10, 7, 3)])
def test_structured_group_newton_solve_matches_the_dense_hessian_at_small_sizes(k: int, m: int,
                                                                                flat: int) -> None:
    # H = G2 ⊗ I_m + blockdiag_l c_l (I − u_l u_lᵀ), built here term by term, against the Woodbury
    # form (every row curved, and with ``flat`` rows of c_l = 0)
    rng = np.random.default_rng(k * 31 + m)
    X = rng.standard_normal((40, k))
    G2 = 2.0 * (X.T @ X) / 40 + 1e-3 * np.eye(k)
    th = rng.standard_normal((k, m))
    nrm = np.linalg.norm(th, axis=1)
    U, c = th / nrm[:, None], 0.7 / nrm
    c[:flat] = 0.0
    g = rng.standard_normal((k, m))
    ref = _dense(G2, c, U, g)
    for structured in (False, True):
        d = group_newton_solve(G2, c, U, g, structured=structured)
        assert np.allclose(d, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


# --------------------------------------------------------------------------- the structured Newton solve
# (H = G2 ⊗ I_m + blockdiag_l c_l (I − u_l u_lᵀ), built here term by term)
def _dense(G2: np.ndarray, c: np.ndarray, U: np.ndarray, g: np.ndarray) -> np.ndarray:
    k, m = g.shape
    H = np.kron(G2, np.eye(m))
    for lrow in range(k):
        sl = slice(lrow * m, (lrow + 1) * m)
        H[sl, sl] += c[lrow] * (np.eye(m) - np.outer(U[lrow], U[lrow]))
    return np.linalg.solve(H, g.ravel()).reshape(k, m)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 40), m=st.integers(1, 30),
       log_c=st.floats(-3, 6), zero_rows=st.integers(0, 3))
def test_group_newton_solve_matches_the_dense_solve(seed: int, k: int, m: int, log_c: float, zero_rows: int) -> None:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(3 * k + 5, k))
    G2 = 2.0 * (X.T @ X)
    T = rng.normal(size=(k, m))
    U = T / np.linalg.norm(T, axis=1)[:, None]
    c = 10.0 ** log_c * rng.uniform(0.1, 1.0, k)
    c[:zero_rows] = 0.0
    g = rng.normal(size=(k, m))
    x = group_newton_solve(G2, c, U, g)
    ref = _dense(G2, c, U, g)
    assert np.max(np.abs(x - ref)) <= 1e-8 * max(float(np.max(np.abs(ref))), 1e-300)


def test_group_newton_solve_is_exact_above_the_structured_size() -> None:
    """At the sizes where it matters (cLSDP with 20 demonstrations: k·m in the hundreds, above
    STRUCTURED_SIZE, so the Woodbury form runs) with curvatures over four decades."""
    rng = np.random.default_rng(0)
    k, m = 30, 20
    assert k * m > STRUCTURED_SIZE
    X = rng.normal(size=(200, k))
    T = rng.normal(size=(k, m))
    U = T / np.linalg.norm(T, axis=1)[:, None]
    c = rng.uniform(0.1, 1e4, k)
    g = rng.normal(size=(k, m))
    np.testing.assert_allclose(group_newton_solve(2 * X.T @ X, c, U, g), _dense(2 * X.T @ X, c, U, g),
                               rtol=1e-9, atol=1e-12)


def test_no_features_is_an_empty_solution() -> None:
    """Issue 24 #6: an Elastic Net over zero features (all pruned) is θ of shape (0, m)."""
    Psi, Pdd, Y = _problem()
    res = elastic_net(Psi[:, :0], Pdd[:, :0], Y, 0.5, 1e-6)
    assert res.theta.shape == (0, Y.shape[1]) and res.n_features == 0
    assert res.cost == pytest.approx(float(np.sum(Y * Y))) and res.kkt == 0.0
    assert kkt_violation(Psi[:, :0], Pdd[:, :0], Y, np.zeros((0, Y.shape[1])), 0.5, 1e-6) == 0.0
