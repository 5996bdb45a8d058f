"""Levenberg–Marquardt internals (app.core.fit.lm) against finite differences.

The feature step rests on the gradient and the Hessian blocks that
``_system`` assembles analytically (Gauss–Newton part, the second-order
terms of the squared residuals and the curvature of the group norm). Here
they are checked against central differences of eq. (1) itself
(``_cost``) and of the analytic gradient, for one block (LSDP) and three
blocks (cLSDP), with and without the fitted intercept (centred Ψ).
"""

from __future__ import annotations

import numpy as np
import pytest

from app.core.fit.lm import OFF_CENTRE, _basis, _cost, _step, _system, lm_minimise, theta_star


def _problem(B: int, seed: int, k: int = 4, m: int = 3, N: int = 60):
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, N)
    Yb = rng.normal(size=(B, N, m))
    Yb -= Yb.mean(axis=1, keepdims=True)
    C = rng.uniform(0.1, 0.9, size=(B, k))
    L = np.log(rng.uniform(0.004, 0.03, size=(B, k)))
    theta = rng.normal(size=(k, m))
    return u, Yb, C, L, theta


def _f(u, Yb, C, L, theta, l1, l2, center):
    psic, pdd = _basis(u, C, np.exp(L), center, jac=False)
    return _cost(Yb, psic, pdd, theta, l1, l2)[0]


def _grad(u, Yb, C, L, theta, l1, l2, center):
    basis = _basis(u, C, np.exp(L), center, jac=True)
    _, R, A = _cost(Yb, basis[0], basis[1], theta, l1, l2)
    off = np.zeros(C.shape, bool)
    sysm = _system(basis, R, A, theta, off, l1, l2, np.eye(theta.shape[1]))
    return sysm


@pytest.mark.parametrize("B,center", [(1, True), (1, False), (3, True), (3, False)])
def test_gradient_matches_finite_differences_of_eq1(B: int, center: bool) -> None:
    l1, l2 = 0.3, 1e-5
    u, Yb, C, L, theta = _problem(B, seed=B + 10 * center)
    gB, gT = _grad(u, Yb, C, L, theta, l1, l2, center)[:2]
    k = C.shape[1]
    h = 1e-6
    fd = np.zeros((B, 2 * k))
    for b in range(B):
        for j in range(k):
            e = np.zeros_like(C)
            e[b, j] = h
            fd[b, j] = (_f(u, Yb, C + e, L, theta, l1, l2, center)
                        - _f(u, Yb, C - e, L, theta, l1, l2, center)) / (2 * h)
            fd[b, k + j] = (_f(u, Yb, C, L + e, theta, l1, l2, center)
                            - _f(u, Yb, C, L - e, theta, l1, l2, center)) / (2 * h)
    np.testing.assert_allclose(gB, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    fdT = np.zeros(theta.size)
    for i in range(theta.size):
        e = np.zeros(theta.size)
        e[i] = h
        fdT[i] = (_f(u, Yb, C, L, theta + e.reshape(theta.shape), l1, l2, center)
                  - _f(u, Yb, C, L, theta - e.reshape(theta.shape), l1, l2, center)) / (2 * h)
    np.testing.assert_allclose(gT, fdT, rtol=1e-5, atol=1e-6 * np.abs(fdT).max())


@pytest.mark.parametrize("B,center", [(1, True), (3, True), (3, False)])
def test_hessian_blocks_match_finite_differences_of_the_gradient(B: int, center: bool) -> None:
    """H_ββ (per block), H_βθ and H_θθ are the exact second derivatives of eq. (1)."""
    l1, l2 = 0.3, 1e-5
    u, Yb, C, L, theta = _problem(B, seed=20 + B)
    k, m = theta.shape
    _, _, Hbb, K, Htt, *_ = _grad(u, Yb, C, L, theta, l1, l2, center)
    h = 1e-6

    def grads(C_, L_, th_):
        gB_, gT_ = _grad(u, Yb, C_, L_, th_, l1, l2, center)[:2]
        return gB_, gT_

    # ∂g_β/∂β within each block (blocks do not couple through β) and ∂g_θ/∂β = H_θβ
    fd_bb = np.zeros((B, 2 * k, 2 * k))
    fd_tb = np.zeros((B, 2 * k, k * m))
    for b in range(B):
        for a in range(2 * k):
            e = np.zeros_like(C)
            e[b, a % k] = h
            if a < k:
                gp, tp = grads(C + e, L, theta)
                gm, tm = grads(C - e, L, theta)
            else:
                gp, tp = grads(C, L + e, theta)
                gm, tm = grads(C, L - e, theta)
            fd_bb[b, :, a] = (gp[b] - gm[b]) / (2 * h)
            fd_tb[b, a] = (tp - tm) / (2 * h)
            # other blocks' β-gradients do not move
            others = [o for o in range(B) if o != b]
            if others:
                assert np.max(np.abs(gp[others] - gm[others])) / (2 * h) < 1e-6 * np.abs(fd_bb).max() + 1e-9
    scale = np.abs(fd_bb).max()
    np.testing.assert_allclose(Hbb, fd_bb, rtol=1e-4, atol=1e-5 * scale)
    np.testing.assert_allclose(K, fd_tb, rtol=1e-4, atol=1e-5 * np.abs(fd_tb).max())
    # ∂g_θ/∂θ
    fd_tt = np.zeros((k * m, k * m))
    for i in range(k * m):
        e = np.zeros(k * m)
        e[i] = h
        fd_tt[:, i] = (grads(C, L, theta + e.reshape(k, m))[1]
                       - grads(C, L, theta - e.reshape(k, m))[1]) / (2 * h)
    np.testing.assert_allclose(Htt, fd_tt, rtol=1e-4, atol=1e-5 * np.abs(fd_tt).max())


def test_predicted_decrease_matches_the_quadratic_model_for_a_small_step() -> None:
    """A heavily damped step is tiny; its predicted decrease agrees with eq. (1)'s actual one."""
    l1, l2 = 0.05, 1e-5
    u, Yb, C, L, theta = _problem(1, seed=5)
    psic, pdd = _basis(u, C, np.exp(L), True, jac=False)
    theta, keep = theta_star(psic, pdd, Yb, theta, l1, l2)
    C, L = C[:, keep], L[:, keep]
    sysm = _grad(u, Yb, C, L, theta, l1, l2, True)
    out = _step(sysm, 1e4, np.zeros((1, 2 * C.shape[1]), bool), True)
    assert out is not None
    dbeta, dth, pred = out
    k = C.shape[1]
    f0 = _f(u, Yb, C, L, theta, l1, l2, True)
    f1 = _f(u, Yb, C + dbeta[:, :k], L + dbeta[:, k:], theta + dth.reshape(theta.shape), l1, l2, True)
    assert pred > 0
    assert abs((f0 - f1) - pred) <= 0.05 * pred


def test_switched_off_pairs_stay_off_and_the_fit_descends() -> None:
    u, Yb, C, L, theta = _problem(3, seed=7)
    C[1, 2] = OFF_CENTRE                      # feature 2 is not used by block 1
    f0 = _f(u, Yb, C, L, theta, 0.1, 1e-5, True)
    r = lm_minimise(u, Yb, C, np.exp(L), theta, 0.1, 1e-5, center=True,
                    logS_bounds=(np.log(1e-5), np.log(4.0)), max_iter=30)
    assert np.isfinite(r.cost) and r.cost < f0
    kept_off = r.C[1] < 0.5 * OFF_CENTRE
    assert kept_off.sum() <= 1
    if r.C.shape[1] == C.shape[1]:           # feature 2 survived: still off for block 1
        assert r.C[1, 2] == OFF_CENTRE


def test_a_capped_warm_refit_names_warm_max_iter_in_its_warning() -> None:
    import warnings

    from app.core.lsdp import LSDP, FitWarning

    t = np.linspace(0.0, 1.0, 200)
    q = np.column_stack([np.sin(2 * np.pi * t), np.cos(3 * t)])
    cold = LSDP().fit(t, q)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        warm = LSDP(lambda1=3 * cold.lambda1, warm_max_iter=1).fit(t, q, warm_start_from=cold)
    msgs = [str(w.message) for w in seen if issubclass(w.category, FitWarning)]
    assert warm.stop_reason_ == "max_iter" and len(warm.history_) == 1
    assert msgs
    assert all("max_iter=30" not in m for m in msgs)
    assert all("warm_max_iter=1" in m for m in msgs)
