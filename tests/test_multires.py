"""Multi-resolution cLSDP fits (issue 11, cLSDP speed).

A cold cLSDP fit runs first on a subsample and then at full resolution from
that result. These tests check what that must not change: the fit's eq. (1)
cost (no worse than the single-resolution fit), the history and callback a
user sees, cancelling, warm starts (the invariances of a multi-resolution fit:
tests/test_scaling.py); and that the start adds private grids only for joints
the shared grid cannot explain.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.core.estimator import coarse_indices
from app.core.lsdp import CoupledLSDP, FitWarning
from app.core.fit.lm import is_off
from app.core.fit.start import clsdp_start


def demos(seed: int, n_demos: int = 3, n_joints: int = 3, n: int = 400,
          duration: float = 1.0) -> tuple[np.ndarray, list[np.ndarray]]:
    """Demonstrations of one movement (not a serve): shared bumps per joint, varied per demo, a little noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n)
    u = t / duration
    bumps = [(rng.uniform(0.15, 0.85, 3), rng.uniform(0.05, 0.15, 3), rng.normal(size=3)) for _ in range(n_joints)]
    out = []
    for _ in range(n_demos):
        q = np.zeros((n, n_joints))
        for j, (c, w, a) in enumerate(bumps):
            amp = a * rng.uniform(0.8, 1.2, 3)
            q[:, j] = np.sum(amp * np.exp(-0.5 * ((u[:, None] - c) / w) ** 2), axis=1) + 0.3 * j * u
        out.append(q + 0.002 * rng.normal(size=q.shape))
    return t, out


def _cost(model: CoupledLSDP) -> float:
    return float(model.primitive_.metrics["cost"])


def _rel(model: CoupledLSDP) -> float:
    return float(model.primitive_.metrics["relative_residual"])


# --------------------------------------------------------------------------- the subsample
@given(n=st.integers(2, 5000), k=st.integers(1, 200))
def test_coarse_indices_keep_both_ends_and_a_near_uniform_spacing(n: int, k: int) -> None:
    idx = coarse_indices(n, k)
    s = n // max(100, 3 * k)
    if s < 2:
        assert idx is None
        return
    assert idx is not None
    assert idx[0] == 0 and idx[-1] == n - 1
    gaps = np.diff(idx)
    assert np.all(gaps >= 1) and set(np.unique(gaps)) <= {s - 1, s, s + 1}
    assert idx.size == (n - 1) // s + 1


# --------------------------------------------------------------------------- the fit
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_multires_is_no_worse_than_the_single_resolution_fit(seed: int) -> None:
    t, qs = demos(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        multi = CoupledLSDP(compute_ranking=False).fit(t, qs)
        single = CoupledLSDP(compute_ranking=False, multires=False).fit(t, qs)
    assert any(h["samples"] < t.size for h in multi.history_), "the coarse phase did not run"
    assert all(h["samples"] == t.size for h in single.history_)
    # a different local optimum may be found; it must not be a worse one (2 % slack)
    assert _cost(multi) <= 1.02 * _cost(single)
    assert multi.n_features_ >= 1 and _rel(multi) < 0.2


def test_history_and_callback_of_a_multires_fit() -> None:
    t, qs = demos(3)
    seen: list[dict] = []
    model = CoupledLSDP(compute_ranking=False).fit(t, qs, callback=seen.append)
    hist = model.history_
    coarse = [h for h in hist if h["samples"] < t.size]
    fine = [h for h in hist if h["samples"] == t.size]
    assert coarse and fine and hist == coarse + fine          # the coarse phase comes first
    assert [h["iteration"] for h in hist] == list(range(1, len(hist) + 1))
    assert all(h["stop"] is None for h in coarse) and "coarse_stop" in coarse[-1]
    assert hist[-1]["stop"] == model.stop_reason_
    secs = [h["seconds"] for h in hist]
    assert secs == sorted(secs)
    # the callback saw what the history holds, in the same terms
    assert [h["iteration"] for h in seen] == [h["iteration"] for h in hist]
    assert [h["samples"] for h in seen] == [h["samples"] for h in hist]
    np.testing.assert_allclose([h["cost"] for h in seen], [h["cost"] for h in hist])
    # the coarse costs are on the full data's scale: the first full-resolution cost is close
    assert fine[0]["cost"] == pytest.approx(coarse[-1]["cost"], rel=0.25)
    assert [h["lambda1"] for h in hist] == pytest.approx([model.lambda1_] * len(hist))


def test_cancel_in_the_coarse_phase_keeps_a_usable_model() -> None:
    t, qs = demos(4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        model = CoupledLSDP(compute_ranking=False).fit(t, qs, callback=lambda h: h["iteration"] < 2)
    assert model.stop_reason_ == "callback" and len(model.history_) == 2
    assert all(h["samples"] < t.size for h in model.history_)
    assert model.n_features_ >= 1
    q_hat = model.predict(t, demo=0)
    assert q_hat.shape == qs[0].shape and np.all(np.isfinite(q_hat))
    assert _rel(model) < 1.0


def test_warm_starts_and_short_movements_fit_at_full_resolution_only() -> None:
    t, qs = demos(5)
    base = CoupledLSDP(compute_ranking=False).fit(t, qs)
    warm = CoupledLSDP(lambda1=1.5 * base.lambda1, compute_ranking=False).fit(t, qs, warm_start_from=base)
    assert all(h["samples"] == t.size for h in warm.history_)
    # the warm fit (Levenberg–Marquardt) is no worse than the single-resolution one (L-BFGS-B)
    lbfgs = CoupledLSDP(lambda1=1.5 * base.lambda1, compute_ranking=False, multires=False).fit(
        t, qs, warm_start_from=base)
    assert _cost(warm) <= 1.02 * _cost(lbfgs)
    ts, qss = demos(5, n=150)
    short = CoupledLSDP(compute_ranking=False).fit(ts, qss)
    assert all(h["samples"] == ts.size for h in short.history_)


def test_the_full_resolution_phase_stops_at_the_fit_tolerance() -> None:
    """LM at full resolution stops once a step lowers eq. (1) by less than ``tol`` (relative).

    One iteration from the same warm start: with a tighter tol the same LM
    path goes on for more steps (``steps`` in the history) and ends no higher;
    the looser stop costs little. (Without the removal pass before a stop,
    ``prune=False``, whose slack grows with tol: this is LM's own stop.)
    """
    t, qs = demos(7)
    base = CoupledLSDP(compute_ranking=False).fit(t, qs)
    kw = dict(lambda1=1.5 * base.lambda1, compute_ranking=False, max_iter=1, prune=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)   # max_iter = 1 is warned about
        loose = CoupledLSDP(tol=1e-3, **kw).fit(t, qs, warm_start_from=base)
        tight = CoupledLSDP(tol=1e-9, **kw).fit(t, qs, warm_start_from=base)
    (a,), (b,) = loose.history_, tight.history_
    assert 1 <= a["steps"] < b["steps"]
    assert _cost(tight) <= _cost(loose) * (1.0 + 1e-9)
    assert _cost(loose) <= _cost(tight) * 1.02
    # history: the coarse phase's L-BFGS-B iterations are counted too
    assert all(isinstance(h["steps"], int) and h["steps"] >= 0 for h in base.history_)
    assert max(h["steps"] for h in base.history_ if h["samples"] < t.size) > 1


# --------------------------------------------------------------------------- the start
def _normalised(qs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    Y = np.stack(qs, axis=2)                        # (N, n, d)
    Y = np.transpose(Y - Y.mean(axis=0), (1, 0, 2))  # (n, N, d)
    return np.linspace(0.0, 1.0, Y.shape[1]), Y / np.linalg.norm(Y)


def test_private_grids_only_for_joints_the_shared_start_cannot_explain() -> None:
    t, qs = demos(6, n_joints=2, n=300)
    cases = {
        # the joints move alike: the shared grid serves them all
        "alike": [np.column_stack([q[:, 0], 0.9 * q[:, 0], 0.8 * q[:, 0] + 0.01]) for q in qs],
        # two mirrored pairs: the joints cancel, the shared start explains nothing
        "mirrored": [np.column_stack([q[:, 0], -q[:, 0], q[:, 1], -q[:, 1]]) for q in qs],
    }
    starts = {}
    for name, data in cases.items():
        u, Y = _normalised(data)
        C, S, k = clsdp_start(u, Y, 1e-3, 3e-6, True, 0.05, None, 1.5)
        assert C.shape == S.shape and C.shape[0] == Y.shape[0]
        starts[name] = (C, k)
    C, k = starts["alike"]
    assert C.shape[1] == k + 1                      # the shared grid and the λ1_max feature
    C, k = starts["mirrored"]
    private = C[:, k + 1:]
    assert private.shape[1] > 0
    on = ~is_off(private)
    assert np.all(on.sum(axis=0) == 1)              # each private feature serves one joint
    # a private grid is sized for its joint: never denser than the shared (coupled) grid
    assert max(int(n) for n in on.sum(axis=1)) <= k
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitWarning)
        model = CoupledLSDP().fit(t, cases["mirrored"])
    assert model.n_features_ >= 1 and _rel(model) < 0.1
