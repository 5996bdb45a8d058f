"""Figures of issue 14 (a ranking you can act on) on the real WAM serves.

Run: ``.venv/bin/python -m pytest -s -p no:cacheprovider tests/benchmarks/bench_ranking.py
-o python_files='bench_*.py'`` (or ``make bench``). Prints tables; asserts nothing about time.

- Keep top k → the ghost's primitive (re-fit + evaluation on the playback grid), and the
  whole residual-against-k curve (problem + both orders + curve);
- ranking stability, 50 resamples, LSDP on one serve and cLSDP on the five, in a real
  worker process with progress (the "ranking-stability" job);
- top-3 against last-3 against the exhaustive best 3 on every serve, for both orders.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from app.core import LSDP, CoupledLSDP
from app.core.rank.topk import feature_order, keep_top_k, order_report, residual_curve, subset_problem


def _timed(fn, repeat: int = 1):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


@pytest.fixture(scope="module")
def lsdp_models(serves):
    return [LSDP().fit(t, q).primitive_ for t, q in serves]


@pytest.fixture(scope="module")
def clsdp_model(serves):
    t = serves[0][0]
    return CoupledLSDP().fit(t, [q for _, q in serves]).primitive_


def test_keep_top_k_and_curve_times(serves, lsdp_models, clsdp_model) -> None:
    rows = []
    cases = [(f"LSDP serve {14 + i}", p, t, q) for i, (p, (t, q)) in enumerate(zip(lsdp_models, serves))]
    t0 = serves[0][0]
    cases.append(("cLSDP five", clsdp_model, t0, [q for _, q in serves]))
    for name, p, t, q in cases:
        grid = np.linspace(p.t_start, p.t_end, 500)

        def curve():
            pr = subset_problem(p, t, q)
            return [residual_curve(pr, feature_order(pr, kind), kind) for kind in ("entry", "contribution")]

        _, s_curve = _timed(curve, 3)
        pr = subset_problem(p, t, q)
        k = min(3, p.n_features)

        def ghost():
            kept = keep_top_k(pr, k, "contribution", metrics=False, path=False)
            return [kept.evaluate(grid, demo=j) for j in range(kept.n_demos)]

        _, s_ghost = _timed(ghost, 5)
        _, s_full = _timed(lambda: keep_top_k(pr, k, "entry"), 3)
        rows.append((name, p.n_features, s_ghost, s_curve, s_full))
    print("\nKeep top k (best of a few runs; ghost = re-fit + evaluation on 500 samples; curve = Grams, "
          "both orders, all k)")
    print(f"{'case':>16} {'K':>3} {'ghost ms':>9} {'curve ms':>9} {'model file ms':>14}")
    for name, K, a, b, c in rows:
        print(f"{name:>16} {K:3d} {1e3 * a:9.2f} {1e3 * b:9.2f} {1e3 * c:14.2f}")


def test_top3_against_last3_and_exhaustive_best(serves, lsdp_models, clsdp_model) -> None:
    print("\nTop 3 vs last 3 vs exhaustive best 3 (θ re-fitted; residual ‖q − q̂‖_F in rad)")
    print(f"{'case':>16} {'target':>14} {'entry top3':>10} {'contr top3':>10} {'best3':>7} {'entry last3':>11} "
          f"{'contr last3':>11} {'best set':>10}")
    t0 = serves[0][0]
    cases = [(f"LSDP serve {14 + i}", p, t, q) for i, (p, (t, q)) in enumerate(zip(lsdp_models, serves))]
    cases.append(("cLSDP five", clsdp_model, t0, [q for _, q in serves]))
    for name, p, t, q in cases:
        for target, data in (("demonstrations", q), ("primitive", None)):
            rep = order_report(subset_problem(p, t if data is not None else None, data), 3)
            best = rep["best"]
            print(f"{name:>16} {target:>14} {rep['entry']['top']['residual_norm']:10.3f} "
                  f"{rep['contribution']['top']['residual_norm']:10.3f} "
                  f"{best['residual_norm'] if best else float('nan'):7.3f} "
                  f"{rep['entry']['last']['residual_norm']:11.3f} {rep['contribution']['last']['residual_norm']:11.3f} "
                  f"{' '.join(map(str, best['features'])) if best else '—':>10}")


def test_stability_in_the_worker(serves, tmp_path: Path) -> None:
    from app.data.recording import Recording
    from app.jobs import JobManager
    from app.jobs.ranking import submit_stability
    from app.store import Store

    path = tmp_path / "session.sqlite"
    with Store(path) as s:
        for i, (t, q) in enumerate(serves):
            r = s.add_recording(Recording(t=t, q=q, joint_names=tuple(f"q{j + 1}" for j in range(7)),
                                          sample_rate=500.0, source=f"robot_{14 + i}.txt"))
            s.add_demonstrations(r, [(0, q.shape[0])])
    with JobManager(path) as m:
        assert m.wait_ready(120)
        demos = sorted(d.id for d in m.store.list_demonstrations())  # robot_14 … robot_18
        print("\nRanking stability in the worker (50 resamples, run submitted → done)")
        for name, method, ids in (("LSDP serve 14", "lsdp", demos[:1]), ("cLSDP five", "clsdp", demos)):
            fit = m.train(method, *_lambdas(method), ids)
            assert m.wait(fit, 300).status == "done"
            for mode in ("refit", "fixed"):
                t0 = time.perf_counter()
                run_id = submit_stability(m, fit, n_resamples=50, mode=mode)
                run = m.wait(run_id, 600)
                sec = time.perf_counter() - t0
                st = m.store.primitive_for_run(run_id).ranking["stability"]
                print(f"{name:>14} {mode:>6}: submitted → done {sec:6.2f} s, in the job {st['seconds']:6.2f} s "
                      f"(CPU {st['cpu_seconds']:6.2f} s; {run.status}, {len(run.history)} progress entries; "
                      f"load {os.getloadavg()[0]:.1f}): {st['verdict']}")


def _lambdas(method: str) -> tuple[float, float]:
    """The λ's a newcomer trains with in the dashboard (the estimator's defaults, in run terms)."""
    from app.ui.train.settings import method_defaults

    d = method_defaults(method)
    return 10.0 ** d["log_l1"], 10.0 ** d["log_l2"]


def test_keep_top_k_slider_to_ghost_in_the_dashboard(serves, tmp_path: Path) -> None:
    """Server side: the k slider's callback (re-fit, ghost clip rebuilt: evaluation, FK, plots pushed)."""
    from app.data.recording import Recording
    from tests.test_ui_training import panel_of
    from tests.ui_helpers import make_dashboard

    t, q = serves[0]
    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        assert ds.jobs.wait_ready(120)
        rec = ds.store.add_recording(Recording(t=t, q=q, joint_names=tuple(ds.robot.joint_names),
                                               sample_rate=500.0, name="robot_14"))
        (demo,) = ds.store.add_demonstrations(rec, [(0, q.shape[0])])
        ds.dash.select(rec, demo)
        panel = panel_of(ds)
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, 300)
        tools = panel.ranking.tools
        K = tools.problem.n_features
        t0 = time.perf_counter()
        tools.show(run_id, ds.store.primitive_for_run(run_id))
        s_show = time.perf_counter() - t0
        tools.set_keep(True)
        times = []
        for kind in ("entry", "contribution"):
            tools.set_order(kind)
            for k in list(range(1, K + 1)) * 2:
                t0 = time.perf_counter()
                tools.set_k(k)
                times.append(time.perf_counter() - t0)
                assert ds.dash._pinned[0].n_features == k
        a = 1e3 * np.asarray(times)
        print(f"\nDashboard, LSDP on robot_14 ({K} features, 500 samples): k slider → ghost clip rebuilt "
              f"median {np.median(a):.1f} ms, p95 {np.percentile(a, 95):.1f} ms, max {a.max():.1f} ms "
              f"({a.size} moves); filling the tools for a new primitive (problem, both orders, curves, "
              f"exhaustive best for every k, θ spread) {1e3 * s_show:.0f} ms; load {os.getloadavg()[0]:.1f}")
        panel.close()
