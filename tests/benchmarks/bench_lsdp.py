"""Issue 2 / 11 figures for LSDP / cLSDP / ranking on the real WAM serves.

Run: ``.venv/bin/python -m pytest -s -o python_files='bench_*.py' tests/benchmarks/bench_lsdp.py``
(or ``make bench``). Prints tables; asserts nothing about time. Times are
medians, wall clock and CPU (``process_time``): the machine is shared.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from movements import quality  # noqa: E402

from app.core.baselines import DMP, RidgeRBF
from app.core.lsdp import LSDP, CoupledLSDP, FitWarning, _stack
from app.core.evaluate.frontier import frontier
from app.core.rank.ranking import regularisation_path


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _med(x) -> float:
    return float(np.median(np.asarray(x, float)))


def _mp_dmp():
    """movement_primitives' DMP class, or None when it cannot be imported (bench extra)."""
    try:
        from movement_primitives.dmp import DMP as MPDMP
    except Exception:  # pragma: no cover - optional benchmark dependency
        return None
    return MPDMP


@pytest.mark.timeout(1800)
def test_lsdp_per_serve(serves) -> None:
    rows = []
    MPDMP = _mp_dmp()
    LSDP().fit(*serves[0])  # warm up imports / caches once
    for i, (t, q) in enumerate(serves):
        fits = [_timed(lambda: LSDP().fit(t, q)) for _ in range(3)]
        model = fits[0][0]
        m = model.primitive_.metrics
        front = float(frontier(t, q, m["residual_norm"]))
        bare = [_timed(lambda: LSDP(compute_ranking=False).fit(t, q))[1:] for _ in range(3)]
        w1 = [_timed(lambda: LSDP(lambda1=2 * model.lambda1).fit(t, q, warm_start_from=model))[1:] for _ in range(3)]
        w2 = [_timed(lambda: LSDP(lambda2=1.5 * model.lambda2).fit(t, q, warm_start_from=model))[1:] for _ in range(3)]
        X, Xdd = _stack(t, model.state_)
        _, s_rank, _ = _timed(lambda: regularisation_path(X, Xdd, q - q.mean(0), lambda1=model.lambda1_,
                                                         lambda2=model.lambda2_))
        _, s_dmp, _ = _timed(lambda: DMP().fit(t, q))
        s_mp = float("nan")
        if MPDMP is not None:
            def mp_fit():
                d = MPDMP(n_dims=q.shape[1], execution_time=float(t[-1] - t[0]), dt=float(t[1] - t[0]),
                          n_weights_per_dim=10)
                d.imitate(t - t[0], q)
                return d
            mp_fit()
            s_mp = _med([_timed(mp_fit)[1] for _ in range(5)])
        rows.append(dict(serve=14 + i, wall=_med([f[1] for f in fits]), cpu=_med([f[2] for f in fits]),
                         bare=_med([b[0] for b in bare]), bare_cpu=_med([b[1] for b in bare]),
                         k=model.n_features_, k0=model.n_init_, res=m["residual_norm"],
                         rel=m["relative_residual"], acc=m["acceleration_norm"], ratio=m["acceleration_norm"] / front,
                         cost=m["cost"], it=len(model.history_), stop=model.stop_reason_,
                         warm1=_med([x[0] for x in w1]), warm2=_med([x[0] for x in w2]),
                         rank=s_rank, dmp=s_dmp, mp=s_mp))
    d = LSDP()
    print(f"\nLSDP per serve, defaults lambda1={d.lambda1:g} lambda2={d.lambda2:g} (relative: × λ1_max, × T⁴)")
    print(f"{'serve':>5} {'fit ms':>7} {'CPU':>5} {'no-rank':>7} {'k0':>3} {'k':>3} {'res':>6} {'rel':>6} {'ratio':>6} "
          f"{'cost':>7} {'it':>3} {'warm λ1×2':>9} {'warm λ2×1.5':>11} {'rank ms':>7} {'DMP ms':>6} {'mp DMP ms':>9}")
    for r in rows:
        print(f"{r['serve']:>5} {1e3 * r['wall']:7.1f} {1e3 * r['cpu']:5.0f} {1e3 * r['bare']:7.1f} {r['k0']:3d} {r['k']:3d} "
              f"{r['res']:6.3f} {r['rel']:6.4f} {r['ratio']:6.3f} {r['cost']:7.4f} {r['it']:3d} {1e3 * r['warm1']:9.1f} "
              f"{1e3 * r['warm2']:11.1f} {1e3 * r['rank']:7.1f} {1e3 * r['dmp']:6.1f} {1e3 * r['mp']:9.2f}  {r['stop']}")
    print(f"median: fit {1e3 * _med([r['wall'] for r in rows]):.1f} ms (CPU {1e3 * _med([r['cpu'] for r in rows]):.1f}), "
          f"without ranking {1e3 * _med([r['bare'] for r in rows]):.1f} ms, warm re-fit "
          f"{1e3 * _med([r['warm1'] for r in rows] + [r['warm2'] for r in rows]):.1f} ms, movement_primitives DMP "
          f"{1e3 * _med([r['mp'] for r in rows]):.2f} ms; k ≤ {max(r['k'] for r in rows)}, residual ≤ "
          f"{max(r['res'] for r in rows):.3f}, frontier ratio median {_med([r['ratio'] for r in rows]):.3f} "
          f"(worst {max(r['ratio'] for r in rows):.3f})")


def _twenty(serves) -> tuple[np.ndarray, list[np.ndarray]]:
    """20 demonstrations: the five serves and 15 time-warped, rescaled copies of them."""
    rng = np.random.default_rng(0)
    t = serves[0][0]
    u = (t - t[0]) / (t[-1] - t[0])
    out = [q for _, q in serves]
    while len(out) < 20:
        q = serves[len(out) % 5][1]
        warp = u + 0.03 * rng.normal() * np.sin(np.pi * u)
        out.append(np.column_stack([np.interp(warp, u, q[:, j]) for j in range(q.shape[1])])
                   * rng.uniform(0.95, 1.05))
    return t, out


@pytest.fixture(scope="module")
def clsdp_five(serves):
    """cLSDP's default fit of the five serves jointly (fitted once: two tables use it), its warnings, times."""
    t = serves[0][0]
    qs = [q for _, q in serves]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FitWarning)
        model, wall, cpu = _timed(lambda: CoupledLSDP().fit(t, qs))
    return model, wall, cpu, list(caught)


@pytest.mark.timeout(1800)
def test_methods_on_serves(serves, clsdp_five) -> None:
    """Per method on the real serves: features, relative residual, frontier ratio (median, worst), time.

    LSDP, DMP and RidgeRBF per serve; cLSDP the five jointly (its parameters are shared: one row).
    The relative residual is ‖q − q̂‖ / ‖q − mean‖ and the frontier ratio the acceleration norm over the
    least one within the same residual, computed the same way for every method (movements.quality).
    """
    rows = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        LSDP().fit(*serves[0])  # warm up
        for name, make in (("LSDP", LSDP), ("DMP", DMP), ("RidgeRBF", RidgeRBF)):
            out = []
            for t, q in serves:
                times = [_timed(lambda: make().fit(t, q)) for _ in range(3)]
                m = times[0][0]
                rel, ratio = quality(t, q, m.primitive_)
                out.append((m.n_features_, rel, ratio, _med([x[1] for x in times]), _med([x[2] for x in times])))
            rows[name] = out
    model, wall, cpu, _ = clsdp_five
    rows["cLSDP"] = [(model.n_features_, *quality(t, q, model.primitive_, demo=j), wall, cpu)
                     for j, (t, q) in enumerate(serves)]
    print("\nper method on the serves robot_14 … robot_18 (defaults; LSDP/DMP/RidgeRBF features per serve, "
          "cLSDP parameters shared by the five)")
    print(f"{'method':9s} {'features':>12s} {'rel. residual med (worst)':>26s} {'frontier ratio med (worst)':>27s} "
          f"{'time median wall / CPU':>24s}")
    for name in ("LSDP", "cLSDP", "DMP", "RidgeRBF"):
        a = np.array(rows[name], float)
        k = f"{np.median(a[:, 0]):.0f} ({a[:, 0].min():.0f}–{a[:, 0].max():.0f})"
        when = "fit of the five" if name == "cLSDP" else "per serve"
        print(f"{name:9s} {k:>12s} {np.median(a[:, 1]):15.4f} ({a[:, 1].max():.4f}) {np.median(a[:, 2]):17.3f} "
              f"({a[:, 2].max():.3f}) {1e3 * np.median(a[:, 3]):12.1f} / {1e3 * np.median(a[:, 4]):.1f} ms {when}")


@pytest.mark.timeout(1800)
def test_clsdp_five_and_twenty(serves, clsdp_five) -> None:
    t = serves[0][0]
    qs = [q for _, q in serves]
    model, wall, cpu, caught = clsdp_five
    with warnings.catch_warnings(record=True) as more:
        warnings.simplefilter("always", FitWarning)
        m = model.primitive_.metrics
        res = np.asarray(m["residual_norm_per_demo"])
        acc = np.asarray(m["acceleration_norm_per_demo"])
        ratio = np.array([acc[j] / frontier(t, qs[j], res[j]) for j in range(len(qs))])
        warm, s_w, _ = _timed(lambda: CoupledLSDP(lambda1=model.lambda1 * 1.5).fit(t, qs, warm_start_from=model))
        t20, q20 = _twenty(serves)
        m20, w20, c20 = _timed(lambda: CoupledLSDP().fit(t20, q20))
        # the single-resolution fit (multires=False): what the multi-resolution one saves, at what cost
        s5, w5s, c5s = _timed(lambda: CoupledLSDP(multires=False).fit(t, qs))
        s20, w20s, c20s = _timed(lambda: CoupledLSDP(multires=False).fit(t20, q20))
    print(f"\ncLSDP on the five, defaults lambda1={model.lambda1:g} lambda2={model.lambda2:g} (relative)")
    print(f"fit {wall:.2f} s (CPU {cpu:.2f}), parameters p = {model.n_features_} (start {model.n_init_}), residual "
          f"{res.mean():.3f} ± {res.std():.3f}, acc {acc.mean():.1f}, frontier ratio {np.median(ratio):.3f} median "
          f"(worst {ratio.max():.3f}), cost {m['cost']:.4f}, iterations {len(model.history_)}, {model.stop_reason_}")
    print(f"warm re-fit (λ1×1.5): {s_w:.2f} s, p = {warm.n_features_}; 20 demonstrations: {w20:.2f} s "
          f"(CPU {c20:.2f}), p = {m20.n_features_}, cost {m20.primitive_.metrics['cost']:.4f}, {m20.stop_reason_}")
    for name, mm in (("five", model), ("20", m20)):
        h = mm.history_
        n_c = sum(1 for e in h if e["samples"] < h[-1]["samples"])
        sec_c = h[n_c - 1]["seconds"] if n_c else 0.0
        print(f"  {name}: coarse phase {n_c} iterations on {h[0]['samples']} samples, {sec_c:.2f} s; full "
              f"resolution {len(h) - n_c} iterations, {h[-1]['seconds'] - sec_c:.2f} s")
    for name, mm, ss, cm, cs in (("five", model, s5, cpu, c5s), ("20", m20, s20, c20, c20s)):
        a, b = mm.primitive_.metrics["cost"], ss.primitive_.metrics["cost"]
        print(f"  {name}: single-resolution fit (multires=False) CPU {cs:.2f} s, p = {ss.n_features_}, cost "
              f"{b:.4f}; multi-resolution / single: CPU {cm / cs:.2f}×, cost {a / b:.4f}")
    for w in [*caught, *more]:
        print("warning:", w.message)


@pytest.mark.timeout(900)
@pytest.mark.parametrize("idx", range(5))
def test_cost_vs_plain_pipeline(serves, idx: int) -> None:
    """Eq. (1) cost at the same λ's: ours vs the paper's straightforward pipeline, on every serve.

    The plain variant: one centre per sample, per-joint means as intercepts,
    MultiTaskLasso (5000 sweeps, as in METHOD-NOTES) + dense BFGS on (μ, log σ²)
    with θ fixed; capped at 200 BFGS iterations per outer iteration and 5 outer
    iterations so that it finishes in about a minute. Both at our default
    λ's converted to raw eq. (1) numbers, both with the paper's mean intercept.
    """
    t, q = serves[idx]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        ours, s_ours, _ = _timed(lambda: LSDP(intercept="mean").fit(t, q))
        kw = dict(penalty="raw", lambda1=ours.lambda1_, lambda2=ours.lambda2_)
        plain, s_plain, _ = _timed(lambda: LSDP(init="per-sample", optimizer="bfgs", theta_step="fixed", **kw,
                                                intercept="mean", beta_max_iter=200, max_iter=5,
                                                enet_max_iter=5000, compute_ranking=False).fit(t, q))
    a, b = ours.primitive_.metrics["cost"], plain.primitive_.metrics["cost"]
    print(f"\nserve {14 + idx}, λ1={ours.lambda1_:.4g} λ2={ours.lambda2_:.4g} (raw): eq.(1) ours {a:.4f} "
          f"[{ours.n_features_} features, {s_ours:.2f} s]; plain pipeline {b:.4f} [{plain.n_features_} features, "
          f"{s_plain:.1f} s, res {plain.primitive_.metrics['residual_norm']:.3f}]; ours / plain = {a / b:.4f}")
