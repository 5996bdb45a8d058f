"""Figures of issue 2 for LSDP / cLSDP / ranking on the real WAM serves.

Run: ``.venv/bin/python -m pytest -s tests/benchmarks/bench_lsdp.py`` (or
``make bench``). Prints tables; asserts nothing about time.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.core.lsdp import LSDP, CoupledLSDP, _stack
from app.core.metrics import frontier
from app.core.ranking import regularisation_path


def frontier_at(t: np.ndarray, q: np.ndarray, residual: float) -> float:
    """Least acceleration norm of any trajectory within ``residual`` of q (:func:`app.core.metrics.frontier`)."""
    return float(frontier(t, q, residual))


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _ms(x: list[float]) -> str:
    a = np.asarray(x, float)
    return f"{a.mean():.3f} ± {a.std():.3f}"


def test_lsdp_per_serve(serves) -> None:
    rows = []
    for i, (t, q) in enumerate(serves):
        LSDP().fit(t, q) if i == 0 else None  # warm up imports / caches once
        model, sec = _timed(lambda: LSDP().fit(t, q))
        m = model.primitive_.metrics
        front = frontier_at(t, q, m["residual_norm"])
        warm1, s_w1 = _timed(lambda: LSDP(lambda1=model.lambda1 * 2).fit(t, q, warm_start_from=model))
        warm2, s_w2 = _timed(lambda: LSDP(lambda2=model.lambda2 * 1.5).fit(t, q, warm_start_from=model))
        X, Xdd = _stack(t, model.state_)
        _, s_rank = _timed(lambda: regularisation_path(X, Xdd, q - q.mean(0), lambda1=model.lambda1,
                                                      lambda2=model.lambda2))
        rows.append(dict(serve=14 + i, sec=sec, k=model.n_features_, res=m["residual_norm"],
                         vel=m["velocity_norm"], acc=m["acceleration_norm"], front=front,
                         ratio=m["acceleration_norm"] / front, cost=m["cost"], warm_l1=s_w1,
                         warm_l2=s_w2, rank=s_rank, it=len(model.history_)))
    print("\nLSDP per serve, defaults lambda1=%g lambda2=%g (eq. 1 scale)" % (LSDP().lambda1, LSDP().lambda2))
    print(f"{'serve':>5} {'fit s':>6} {'k':>3} {'res':>6} {'vel':>6} {'acc':>7} {'front':>7} {'ratio':>6} "
          f"{'cost':>7} {'it':>3} {'warm λ1×2 s':>11} {'warm λ2×1.5 s':>13} {'rank s':>7}")
    for r in rows:
        print(f"{r['serve']:>5} {r['sec']:6.3f} {r['k']:3d} {r['res']:6.3f} {r['vel']:6.1f} {r['acc']:7.1f} "
              f"{r['front']:7.1f} {r['ratio']:6.3f} {r['cost']:7.4f} {r['it']:3d} {r['warm_l1']:11.3f} "
              f"{r['warm_l2']:13.3f} {r['rank']:7.3f}")
    print(f"mean: fit {_ms([r['sec'] for r in rows])} s, k {_ms([r['k'] for r in rows])}, "
          f"res {_ms([r['res'] for r in rows])}, acc {_ms([r['acc'] for r in rows])}, "
          f"ratio {_ms([r['ratio'] for r in rows])}, max ratio {max(r['ratio'] for r in rows):.3f}")


def test_clsdp_five_jointly(serves) -> None:
    t = serves[0][0]
    qs = [q for _, q in serves]
    model, sec = _timed(lambda: CoupledLSDP().fit(t, qs))
    m = model.primitive_.metrics
    res = np.asarray(m["residual_norm_per_demo"])
    acc = np.asarray(m["acceleration_norm_per_demo"])
    ratio = np.array([acc[j] / frontier_at(t, qs[j], res[j]) for j in range(len(qs))])
    warm, s_w = _timed(lambda: CoupledLSDP(lambda1=model.lambda1 * 1.5).fit(t, qs, warm_start_from=model))
    X, Xdd = _stack(t, model.state_)
    Yb = np.concatenate([np.column_stack([q[:, i] - q[:, i].mean() for q in qs]) for i in range(7)])
    _, s_rank = _timed(lambda: regularisation_path(X, Xdd, Yb, lambda1=model.lambda1, lambda2=model.lambda2))
    print(f"\ncLSDP on the five, defaults lambda1={model.lambda1} lambda2={model.lambda2}")
    print(f"fit {sec:.2f} s, parameters p = {model.n_features_}, residual {_ms(list(res))}, "
          f"vel {np.mean(m['velocity_norm_per_demo']):.1f}, acc {_ms(list(acc))}, frontier ratio "
          f"{ratio.mean():.3f} (max {ratio.max():.3f}), cost {m['cost']:.4f}, iterations {len(model.history_)}")
    print(f"warm re-fit (λ1×1.5): {s_w:.2f} s, p = {warm.n_features_}, "
          f"residual {warm.primitive_.metrics['residual_norm']:.3f}; ranking path {s_rank:.3f} s")


@pytest.mark.parametrize("idx, lam", [(0, None), (0, (1.0, 1e-6)), (2, (3.0, 3e-6))])
def test_cost_vs_plain_pipeline(serves, idx: int, lam) -> None:
    """Final eq. (1) cost at the same λ's: ours vs the paper's straightforward pipeline.

    The plain variant: one centre per sample, per-joint means as intercepts,
    MultiTaskLasso (5000 sweeps, as in METHOD-NOTES) + dense BFGS on (μ, log σ²)
    with θ fixed; capped at 200 BFGS iterations per outer iteration and 5 outer
    iterations so that it finishes in about a minute (the uncapped 100·P
    variant at P ≈ 840 does not finish in reasonable time).
    """
    t, q = serves[idx]
    kw = {} if lam is None else {"lambda1": lam[0], "lambda2": lam[1]}
    ours, s_ours = _timed(lambda: LSDP(intercept="mean", **kw).fit(t, q))
    plain, s_plain = _timed(lambda: LSDP(init="per-sample", optimizer="bfgs", theta_step="fixed", **kw,
                                         intercept="mean", beta_max_iter=200, max_iter=5,
                                         enet_max_iter=5000, compute_ranking=False).fit(t, q))
    ours_fit = LSDP(**kw).fit(t, q)
    print(f"\nserve {14 + idx}, lambda1={ours.lambda1} lambda2={ours.lambda2}: eq.(1) cost ours (mean intercept) {ours.primitive_.metrics['cost']:.4f} "
          f"[{ours.n_features_} features, {s_ours:.2f} s]; ours (fitted intercept) "
          f"{ours_fit.primitive_.metrics['cost']:.4f}; plain pipeline {plain.primitive_.metrics['cost']:.4f} "
          f"[{plain.n_features_} features, {s_plain:.1f} s, res {plain.primitive_.metrics['residual_norm']:.3f}]")
