"""Gaussian RBF features: time and parameter derivatives against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.fit.basis import (
    rbf_design,
    rbf_design_blocks,
    rbf_features,
    rbf_param_derivatives,
    rbf_param_derivatives_blocks,
)

T = np.linspace(0.0, 1.0, 41)
C = np.array([0.1, 0.45, 0.8, 1.2])
S = np.array([0.004, 0.02, 0.001, 0.05])


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_values_and_shape() -> None:
    psi = rbf_design(T, C, S)
    assert psi.shape == (41, 4)
    expected = np.exp(-((T[:, None] - C[None]) ** 2) / (2 * S[None]))
    np.testing.assert_allclose(psi, expected, rtol=1e-14)


@pytest.mark.parametrize("order", [1, 2])
def test_time_derivatives(order: int) -> None:
    h = 1e-5
    fd = (rbf_design(T + h, C, S, order - 1) - rbf_design(T - h, C, S, order - 1)) / (2 * h)
    assert _rel(rbf_design(T, C, S, order), fd) < 1e-7


@pytest.mark.parametrize("order", [0, 1, 2])
def test_parameter_derivatives(order: int) -> None:
    d_mu, d_s = rbf_param_derivatives(T, C, S, order)
    h = 1e-6
    fd_mu = (rbf_design(T, C + h, S, order) - rbf_design(T, C - h, S, order)) / (2 * h)
    hs = 1e-4 * S
    fd_s = (rbf_design(T, C, S + hs, order) - rbf_design(T, C, S - hs, order)) / (2 * hs)
    assert _rel(d_mu, fd_mu) < 1e-6
    assert _rel(d_s, fd_s) < 1e-6


def test_dpsi_dmu_is_minus_velocity() -> None:
    d_mu, _ = rbf_param_derivatives(T, C, S, 0)
    np.testing.assert_allclose(d_mu, -rbf_design(T, C, S, 1), atol=1e-14)


def test_blocks_match_per_joint_design() -> None:
    rng = np.random.default_rng(0)
    Cb = rng.uniform(0, 1, (3, 4))
    Sb = rng.uniform(0.001, 0.05, (3, 4))
    for order in (0, 1, 2):
        blocks = rbf_design_blocks(T, Cb, Sb, order)
        assert blocks.shape == (3, 41, 4)
        for i in range(3):
            np.testing.assert_allclose(blocks[i], rbf_design(T, Cb[i], Sb[i], order))
    dm, ds = rbf_param_derivatives_blocks(T, Cb, Sb, 2)
    dm1, ds1 = rbf_param_derivatives(T, Cb[1], Sb[1], 2)
    np.testing.assert_allclose(dm[1], dm1)
    np.testing.assert_allclose(ds[1], ds1)


def test_rbf_features_consistent() -> None:
    psi, pdd, pm, ps, dm, ds = rbf_features(T, C, S, gradients=True)
    np.testing.assert_allclose(psi, rbf_design(T, C, S))
    np.testing.assert_allclose(pdd, rbf_design(T, C, S, 2))
    for got, want in zip((pm, ps), rbf_param_derivatives(T, C, S, 0)):
        np.testing.assert_allclose(got, want)
    for got, want in zip((dm, ds), rbf_param_derivatives(T, C, S, 2)):
        np.testing.assert_allclose(got, want)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="widths"):
        rbf_design(T, C, -S)
    with pytest.raises(ValueError, match="same shape"):
        rbf_design(T, C, S[:2])
    with pytest.raises(ValueError, match="derivative"):
        rbf_design(T, C, S, 3)
