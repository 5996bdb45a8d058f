"""DMP and RidgeRBF baselines: imitation, rollout, closed form, input checks."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from app.core.model import metrics
from app.core.evaluate import frontier
from app.core.baselines import DMP, RidgeRBF, dmp_imitate, dmp_rollout, ridge_solve
from app.core.fit.basis import rbf_design
from app.core.model.primitive import Primitive


def _minimum_jerk(n_samples: int = 500, duration: float = 0.998) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, n_samples)
    s = t / duration
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    q = np.column_stack([0.2 + 1.0 * shape, -0.5 * shape + 0.1 * np.sin(np.pi * s) ** 2, 0.3 - 0.0 * s])
    return t, q


def test_dmp_reproduces_smooth_demonstration() -> None:
    t, q = _minimum_jerk()
    model = DMP().fit(t, q)
    assert model is not None and model.n_features_ == 10
    qh = model.predict(t)
    np.testing.assert_array_equal(qh[0], q[0])  # starts exactly at the start
    np.testing.assert_allclose(model.predict(t[:1], 1)[0], model.params_["start_velocity"], atol=1e-12)
    assert metrics.residual_norm(model.primitive_, t, q) < 0.05
    # a joint that does not move stays put (no (g - y0) scaling blow-up)
    assert np.max(np.abs(qh[:, 2] - 0.3)) < 1e-9
    # the rollout converges to the goal after the demonstration
    late = model.predict(np.array([t[-1] + 2.0]))[0]
    np.testing.assert_allclose(late, q[-1], atol=1e-3)


def test_dmp_on_a_real_serve(serves) -> None:
    t, q = serves[0]
    model = DMP().fit(t, q)
    prim = model.primitive_
    np.testing.assert_array_equal(model.predict(t[:1])[0], q[0])
    assert prim.metrics["residual_norm"] < 0.6
    assert prim.metrics["derivative_method"] == "finite differences"
    assert metrics.n_parameters(prim) == 11 * 7
    ratio = frontier.frontier_ratio(t, q, prim.metrics["residual_norm"], prim.metrics["acceleration_norm"])
    assert 1.0 < ratio < 1.5  # above the frontier, as any feasible trajectory
    # finite-difference and ODE accelerations of the rollout agree
    fd = prim.metrics["acceleration_norm"]
    assert abs(np.linalg.norm(model.predict(t, 2)) - fd) < 0.01 * fd


def test_dmp_rollout_is_converged_and_grid_safe() -> None:
    t = np.linspace(0.0, 0.7771, 311)  # duration not a multiple of anything round
    q = np.column_stack([np.sin(3 * t), np.cos(2 * t) ** 2])
    coarse = dmp_imitate(t, q, substeps=10)
    fine = dmp_imitate(t, q, substeps=80)
    a, b = dmp_rollout(coarse, t), dmp_rollout(fine, t)
    assert np.max(np.abs(a - b)) < 1e-5
    assert dmp_rollout(coarse, t).shape == (311, 2)
    # interpolation between samples is consistent with the grid values
    mid = 0.5 * (t[:-1] + t[1:])
    lin = 0.5 * (a[:-1] + a[1:])
    assert np.max(np.abs(dmp_rollout(coarse, mid) - lin)) < 1e-4
    # before t_start the primitive holds its start state
    np.testing.assert_array_equal(dmp_rollout(coarse, np.array([-1.0]))[0], q[0])


def test_dmp_primitive_json_and_predict_agree() -> None:
    t, q = _minimum_jerk(200)
    model = DMP(n_basis=15, joint_names=("a", "b", "c")).fit(t, q)
    prim = Primitive.from_json(model.primitive_.to_json())
    assert prim.joint_names == ("a", "b", "c") and prim.n_features == 15
    tt = np.linspace(0, t[-1], 333)
    for der in (0, 1, 2):
        np.testing.assert_array_equal(prim.evaluate(tt, der), model.predict(tt, der))


def test_ridge_closed_form_matches_generic_solver() -> None:
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 60)
    q = np.column_stack([np.sin(4 * t), t**2]) + 0.01 * rng.normal(size=(60, 2))
    centers, widths, lam = np.linspace(0, 1, 6), np.full(6, 0.05), 1e-4
    c, theta = ridge_solve(t, q, centers, widths, lam)
    psi, psi2 = rbf_design(t, centers, widths, 0), rbf_design(t, centers, widths, 2)

    def cost(x: np.ndarray) -> tuple[float, np.ndarray]:
        cc, th = x[:2], x[2:].reshape(6, 2)
        r = q - cc - psi @ th
        a = psi2 @ th
        grad_c = -2 * r.sum(axis=0)
        grad_th = -2 * psi.T @ r + 2 * lam * psi2.T @ a
        return float(np.sum(r * r) + lam * np.sum(a * a)), np.concatenate([grad_c, grad_th.ravel()])

    x0 = np.zeros(14)
    res = scipy.optimize.minimize(cost, x0, jac=True, method="L-BFGS-B",
                                  options={"maxiter": 20000, "ftol": 1e-15, "gtol": 1e-12})
    ours = cost(np.concatenate([c, theta.ravel()]))[0]
    assert ours <= res.fun + 1e-10
    np.testing.assert_allclose(np.concatenate([c, theta.ravel()]), res.x, rtol=1e-3, atol=1e-4)
    # and the normal equations
    a = np.column_stack([np.ones(60), psi])
    pen = np.zeros((7, 7))
    pen[1:, 1:] = lam * psi2.T @ psi2
    direct = np.linalg.solve(a.T @ a + pen, a.T @ q)
    np.testing.assert_allclose(direct[0], c, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(direct[1:], theta, rtol=1e-6, atol=1e-9)


def test_ridge_recovers_a_signal_in_its_span() -> None:
    t = np.linspace(0, 1, 400)
    centers = np.linspace(0, 1, 10)
    truth = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.1], [0.2, 0.2], [0.0, -0.3],
                      [0.1, 0.0], [0.5, 0.4], [-0.2, 0.1], [0.3, 0.3], [0.0, 0.2]])
    q = 0.7 + rbf_design(t, centers, np.full(10, 0.05)) @ truth
    model = RidgeRBF(lambda2=0.0).fit(t, q)
    np.testing.assert_allclose(model.predict(t), q, atol=1e-8)
    assert model.primitive_.method == "ridge" and model.primitive_.n_features == 10


def test_ridge_on_serves_matches_the_paper(serves) -> None:
    res, acc = [], []
    for t, q in serves:
        m = RidgeRBF().fit(t, q).primitive_.metrics
        res.append(m["residual_norm"])
        acc.append(m["acceleration_norm"])
    # the paper's Table 1, l2-regularised regression: res 2.12 ± 0.47, acc 215.45 ± 35.25
    assert abs(np.mean(res) - 2.12) < 0.05 and abs(np.std(res) - 0.47) < 0.05
    assert abs(np.mean(acc) - 215.45) < 5 and abs(np.std(acc) - 35.25) < 5


@pytest.mark.parametrize("make", [DMP, RidgeRBF])
def test_bad_input_is_a_clear_value_error(make) -> None:
    t, q = _minimum_jerk(50)
    bad = q.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="q: contains NaN"):
        make().fit(t, bad)
    with pytest.raises(ValueError, match="samples"):
        make().fit(t[:1], q[:1])
    with pytest.raises(ValueError, match="t and q"):
        make().fit(t[:-1], q)
    with pytest.raises(ValueError, match="increasing"):
        make().fit(t[::-1], q)
    with pytest.raises(ValueError, match="joint_names"):
        make().fit(t, q, joint_names=("a",))
    with pytest.raises(RuntimeError, match="fit"):
        make().predict(t)


def test_bad_hyper_parameters() -> None:
    t, q = _minimum_jerk(50)
    with pytest.raises(ValueError, match="lambda2"):
        RidgeRBF(lambda2=-1.0).fit(t, q)
    with pytest.raises(ValueError, match="width"):
        RidgeRBF(width=0.0).fit(t, q)
    with pytest.raises(ValueError, match="n_basis"):
        DMP(n_basis=0).fit(t, q)


def test_fit_reports_through_callback() -> None:
    t, q = _minimum_jerk(100)
    seen: list[dict] = []
    model = RidgeRBF().fit(t, q, callback=seen.append)
    assert len(seen) == 1 and set(seen[0]) >= {"iteration", "cost", "residual", "n_features", "seconds",
                                                 "lambda1", "lambda2"}
    assert model.history_ == seen
