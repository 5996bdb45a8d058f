"""Regularisation-path ranking of the final features."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.fit.basis import rbf_design
from app.core.fit.enet import elastic_net
from app.core.rank.ranking import Ranking, regularisation_path


def _problem(m: int):
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 150)
    c = np.linspace(0.05, 0.95, 8)
    s = np.full(8, 0.006)
    Psi = rbf_design(t, c, s)
    Pdd = rbf_design(t, c, s, 2)
    theta = rng.normal(size=(8, m)) * np.array([3, 0.2, 1, 0.5, 2, 0.1, 1.5, 0.7])[:, None]
    Y = Psi @ theta + 0.01 * rng.normal(size=(t.size, m))
    return Psi, Pdd, Y - Y.mean(0)


@pytest.mark.parametrize("m", [1, 4])
def test_order_is_a_permutation_and_entries_decrease(m: int) -> None:
    Psi, Pdd, Y = _problem(m)
    r = regularisation_path(Psi, Pdd, Y, lambda1=0.01, lambda2=1e-7)
    assert isinstance(r, Ranking)
    assert sorted(r.order) == list(range(8))
    e = np.asarray(r.entry_lambda1)
    assert np.all(np.diff(e) <= 0)
    assert np.all(e > 0)
    assert r.source == ("lars_path" if m == 1 else "multitask_lasso_path")
    # the first feature enters at λ1_max = max_j ‖2 (Xᵀ y)_j‖
    lam_max = np.max(np.linalg.norm(2 * Psi.T @ Y, axis=1))
    assert e[0] == pytest.approx(lam_max, rel=1e-6)
    assert r.order[0] == int(np.argmax(np.linalg.norm(Psi.T @ Y, axis=1)))
    d = r.to_dict()
    for key in ("order", "entry_lambda1", "source", "lambda1_grid", "x_norm", "curves", "entry_x_norm"):
        assert key in d
    assert len(d["curves"]) == 8 and len(d["curves"][0]) == len(d["lambda1_grid"])
    assert 0.0 <= min(d["x_norm"]) and max(d["x_norm"]) == pytest.approx(1.0)


def test_entry_lambda_agrees_with_elastic_net() -> None:
    """Just above its entry λ1 a feature is zero in the eq. (1) optimum, just below non-zero."""
    Psi, Pdd, Y = _problem(4)
    r = regularisation_path(Psi, Pdd, Y, lambda1=0.01, lambda2=1e-7, n_grid=120)
    for rank in range(1, 4):
        j = r.order[rank]
        lam = r.entry_lambda1[rank]
        above = elastic_net(Psi, Pdd, Y, lam * 1.1, 1e-7)
        below = elastic_net(Psi, Pdd, Y, lam * 0.9, 1e-7)
        assert not above.active[j]
        assert below.active[j]
