"""The engine's parts: the compiled objective against numpy's eq. (1), and merging coincident features."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.core.fit.engine import State, _cost_parts, _grads_beta, merge_coincident
from app.core.fit.lm import OFF_CENTRE
from app.core.lsdp import LSDP, CoupledLSDP


def _problem(B: int, k: int, m: int, N: int, seed: int):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, N)
    C = rng.uniform(0.1, 0.9, (B, k))
    S = rng.uniform(0.002, 0.05, (B, k))
    theta = rng.normal(size=(k, m))
    Yb = rng.normal(size=(B, N, m))
    Yb -= Yb.mean(axis=1, keepdims=True)
    return t, Yb, C, S, theta


@pytest.mark.parametrize("center", [True, False])
@pytest.mark.parametrize("shape", [(1, 5, 7, 120), (4, 9, 3, 50), (3, 6, 20, 33)])
def test_objective_value_is_eq1_as_numpy_computes_it(shape, center: bool) -> None:
    """f of the compiled objective is eq. (1) of the engine's numpy evaluation (which the fit's
    acceptance test uses), also with switched-off pairs and non-contiguous inputs."""
    B, k, m, N = shape
    t, Yb, C, S, theta = _problem(B, k, m, N, seed=B + k)
    C[0, 0] = OFF_CENTRE
    theta[1] = 0.0                                   # a zero row: no penalty, zero gradient
    lam1, lam2 = 0.2, 3e-5
    ref, _, _ = _cost_parts(t, Yb, State(C, S, theta), lam1, lam2, center)
    Yf = np.asfortranarray(Yb)                       # any layout is accepted
    thT = np.ascontiguousarray(theta.T).T
    f, gC, gS, gT = _grads_beta(t, Yf, C, S, lam1, lam2, thT, center)
    assert f == pytest.approx(ref, rel=1e-12)
    assert gC.shape == gS.shape == (B, k) and gT.shape == (k, m)
    assert gC[0, 0] == 0.0 and gS[0, 0] == 0.0
    assert np.all(np.isfinite(gC)) and np.all(np.isfinite(gS)) and np.all(np.isfinite(gT))
    # the callable form (variable projection) gets Ψ and Ψ̈ in (B, k, N) and gives the same
    seen = {}

    def theta_of(psi, pdd):
        seen["shapes"] = (psi.shape, pdd.shape)
        return theta

    f2, gC2, _, _ = _grads_beta(t, Yb, C, S, lam1, lam2, theta_of, center)
    assert seen["shapes"] == ((B, k, N), (B, k, N))
    assert f2 == f and np.array_equal(gC2, gC)


def test_objective_propagates_non_finite_values() -> None:
    """A NaN in θ gives a NaN eq. (1) (no fast-math assumption hides it), which the fit rejects."""
    t, Yb, C, S, theta = _problem(2, 3, 2, 40, seed=0)
    theta[0, 0] = np.nan
    f, gC, _, _ = _grads_beta(t, Yb, C, S, 0.1, 1e-5, theta)
    assert np.isnan(f) and np.isnan(gC).any()


def _pair_state(B: int, dmu: float, dlog: float) -> State:
    C = np.tile([0.3, 0.3 + dmu, 0.7], (B, 1))
    S = np.tile([0.01, 0.01 * np.exp(dlog), 0.02], (B, 1))
    theta = np.array([[0.5, -0.2], [0.3, 0.4], [1.0, 1.0]])
    return State(C, S, theta)


def test_merge_coincident_sums_the_coefficients_of_one_feature_twice() -> None:
    st = _pair_state(1, 0.0, 0.0)
    out = merge_coincident(st)
    assert out is not None and out.C.shape == (1, 2)
    np.testing.assert_allclose(out.theta, [[0.8, 0.2], [1.0, 1.0]])
    np.testing.assert_allclose(out.C, [[0.3, 0.7]])
    # the same model, one feature fewer: eq. (1)'s squared terms are unchanged
    t = np.linspace(0, 1, 200)
    Y = np.zeros((1, 200, 2))
    a = _cost_parts(t, Y, st, 0.0, 1e-6)
    b = _cost_parts(t, Y, out, 0.0, 1e-6)
    np.testing.assert_allclose(a, b, rtol=1e-12)


def test_merge_coincident_tolerance_is_relative_to_the_width() -> None:
    # σ = 0.1: centres 0.9e-3 σ apart merge, 5e-3 σ apart do not; log σ² likewise within 2e-3
    assert merge_coincident(_pair_state(1, 0.1 * 9e-4, 0.0)) is not None
    assert merge_coincident(_pair_state(1, 0.1 * 5e-3, 0.0)) is None
    assert merge_coincident(_pair_state(1, 0.0, 1.5e-3)) is not None
    assert merge_coincident(_pair_state(1, 0.0, 1e-2)) is None
    for dmu, merges in ((9e-4, True), (5e-3, False)):       # time × 10: σ = 1, the same decisions
        st = _pair_state(1, 0.0, 0.0)
        st = State(st.C * 10, st.S * 100, st.theta)
        st.C[0, 1] += dmu
        assert (merge_coincident(st) is not None) == merges


def test_merge_coincident_needs_every_block() -> None:
    """cLSDP: θ is shared, so two features are one only where they coincide in every joint."""
    st = _pair_state(3, 0.0, 0.0)
    st.C[2, 1] = 0.5                                    # apart in joint 2
    assert merge_coincident(st) is None
    st = _pair_state(3, 0.0, 0.0)
    st.C[1, :2] = OFF_CENTRE                            # both off in joint 1, together elsewhere
    assert merge_coincident(st).C.shape == (3, 2)
    st = _pair_state(3, 0.0, 0.0)
    st.C[1, 0] = OFF_CENTRE                             # only one of them off: not the same feature
    assert merge_coincident(st) is None


def test_merge_coincident_follows_chains_and_leaves_distinct_features() -> None:
    C = np.array([[0.2, 0.2, 0.2, 0.6, 0.6]])
    S = np.full((1, 5), 0.01)
    theta = np.arange(10.0).reshape(5, 2)
    out = merge_coincident(State(C, S, theta))
    np.testing.assert_allclose(out.theta, [theta[:3].sum(0), theta[3:].sum(0)])
    assert merge_coincident(State(C[:, [0, 3]], S[:, :2], theta[:2])) is None
    assert merge_coincident(State(C[:, :1], S[:, :1], theta[:1])) is None


def _sparse_three(noise: float, seed: int):
    rng = np.random.default_rng(seed)
    t = 0.004 * np.arange(250)
    from app.core.fit.basis import rbf_design
    q = rbf_design(t, [0.2, 0.5, 0.8], [0.01, 0.015, 0.008]) @ np.array(
        [[0.8, -0.4], [-0.6, 0.9], [0.5, 0.3]])
    return t, q + noise * rng.normal(size=q.shape)


@pytest.mark.parametrize("seed", range(3))
def test_fits_end_without_coincident_features(seed: int) -> None:
    t, q = _sparse_three(0.005, seed)
    m = LSDP(penalty="raw", lambda1=0.05, lambda2=1e-8).fit(t, q)
    assert merge_coincident(m.state_) is None
    mc = CoupledLSDP(max_iter=8).fit(t, [q, 1.1 * q[::-1]])
    assert merge_coincident(mc.state_) is None


_KERNEL_CALL = (
    "import json, numpy as np\n"
    "import app.core.fit.kernels as K\n"
    "from app.core.fit.engine import _grads_beta\n"
    "rng = np.random.default_rng(3)\n"
    "t = np.linspace(0, 1, 30); Y = rng.normal(size=(2, 30, 2)); Y -= Y.mean(1, keepdims=True)\n"
    "C = rng.uniform(0.2, 0.8, (2, 3)); S = np.full((2, 3), 0.01); th = rng.normal(size=(3, 2))\n"
    "f, gC, gS, gT = _grads_beta(t, Y, C, S, 0.1, 1e-5, th)\n"
    "print(json.dumps([K.objective_kernel.cached, f, gC.tolist()]))\n")


def _kernel_in_subprocess(env_extra: dict) -> tuple[bool, float, list]:
    import json
    import os
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _KERNEL_CALL], capture_output=True, text=True,
                         env=dict(os.environ, **env_extra), timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    cached, f, gC = json.loads(out.stdout.strip().splitlines()[-1])
    return cached, f, gC


def _reference() -> tuple:
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 30)
    Y = rng.normal(size=(2, 30, 2))
    Y -= Y.mean(1, keepdims=True)
    C = rng.uniform(0.2, 0.8, (2, 3))
    S = np.full((2, 3), 0.01)
    th = rng.normal(size=(3, 2))
    return _grads_beta(t, Y, C, S, 0.1, 1e-5, th)


def test_kernel_compiles_without_a_writable_cache(read_only_dir) -> None:
    """Where numba finds no writable cache location the kernel is compiled per process, with
    the same values (a read-only install, a read-only home)."""
    cached, f, gC = _kernel_in_subprocess({"NUMBA_CACHE_LOCATOR_CLASSES": "UserProvidedCacheLocator",
                                           "NUMBA_CACHE_DIR": str(read_only_dir / "numba")})
    assert cached is False
    ref = _reference()
    assert f == pytest.approx(ref[0], rel=1e-12)
    np.testing.assert_allclose(gC, ref[1], rtol=1e-10)


def test_kernel_recovers_from_a_damaged_cache(tmp_path) -> None:
    """A data file truncated by a killed process (numba raises EOFError on it, numba#10434)
    costs one recompilation, not a crashed fit, and is rewritten (two processes; the index
    file's damage and the next process reading the rewritten cache: ``make bench``,
    tests/benchmarks/bench_kernel_cache.py)."""
    env = {"NUMBA_CACHE_LOCATOR_CLASSES": "UserProvidedCacheLocator", "NUMBA_CACHE_DIR": str(tmp_path)}
    check_damaged_cache(tmp_path, env, damages=("data",), reload=False)


def check_damaged_cache(cache: Path, env: dict, *, damages: tuple[str, ...], reload: bool) -> None:
    """Compile into ``cache``, truncate the index or data files (``damages``), recompile each time;
    ``reload``: a last process reads the rewritten cache."""
    cached, f0, _ = _kernel_in_subprocess(env)
    files = sorted(p for p in cache.rglob("*") if p.suffix in (".nbi", ".nbc"))
    assert cached is True and {p.suffix for p in files} == {".nbi", ".nbc"}
    for damage in damages:
        for p in files:
            if (p.suffix == ".nbi") == (damage == "index"):
                p.write_bytes(p.read_bytes()[:7])
        cached, f, _ = _kernel_in_subprocess(env)
        assert f == f0 and cached is True
        assert all(p.stat().st_size > 7 for p in files)      # rewritten
    if reload:
        assert _kernel_in_subprocess(env)[1] == f0


def test_a_kernel_compile_error_is_raised_not_taken_for_a_damaged_cache() -> None:
    from numba.core.errors import NumbaError

    from app.core.fit import kernels

    k = kernels._Kernel(kernels._offsets_kernel)
    with pytest.raises(NumbaError):
        k(np.zeros((2, 2)), np.zeros((1, 1)), np.ones((1, 1)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)))
    assert k.cached                      # the cache was left alone
    U, E = np.zeros((1, 1, 3)), np.zeros((1, 1, 3))
    k(np.array([0.0, 0.5, 1.0]), np.array([[0.5]]), np.array([[0.25]]), U, E)
    np.testing.assert_allclose(U[0, 0], [-2.0, 0.0, 2.0])
    np.testing.assert_allclose(E[0, 0], [-0.5, 0.0, -0.5])
