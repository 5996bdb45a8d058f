"""Issue 11 figures on ≥ 20 generated movements: per method, invariance, time vs N and d.

Run: ``.venv/bin/python -m pytest -s -o python_files='bench_*.py' tests/benchmarks/bench_scaling.py``
(``make bench``). Prints tables; asserts nothing about time. Times are wall
clock and CPU (``process_time``) medians: the machine is shared.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from movements import movements  # noqa: E402

from app.core.baselines import DMP, RidgeRBF  # noqa: E402
from app.core.lsdp import LSDP, CoupledLSDP, FitWarning  # noqa: E402
from app.core.metrics import frontier  # noqa: E402


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _ratio(t, q, prim, demo=0) -> tuple[float, float]:
    """(relative residual, frontier ratio) of a primitive on (t, q)."""
    qh = prim.evaluate(t, demo=demo)
    res = float(np.linalg.norm(q - qh))
    yc = q - q.mean(axis=0)
    rel = res / max(float(np.linalg.norm(yc)), 1e-300)
    acc = float(np.linalg.norm(prim.evaluate(t, derivative=2, demo=demo)))
    fr = float(frontier(t, q, res))
    return rel, acc / fr if fr > 0 else float("inf")


def test_methods_on_generated_movements() -> None:
    rows = {m: [] for m in ("lsdp", "clsdp", "dmp", "ridge")}
    print(f"\n{'movement':22s} {'N':>5} {'n':>3} {'T s':>6} | LSDP k  rel    ratio  ms   | cLSDP p rel    ratio  s    "
          f"| DMP rel  ratio | ridge rel ratio")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        for mv in movements(d=3):
            t, q = mv.t, mv.q
            m, w, c = _timed(lambda: LSDP().fit(t, q))
            rel, ra = _ratio(t, q, m.primitive_)
            rows["lsdp"].append((m.n_features_, rel, ra, w, c, m.stop_reason_))
            cm, cw, cc = _timed(lambda: CoupledLSDP().fit(t, mv.demos))
            rr = [_ratio(t, mv.demos[j], cm.primitive_, demo=j) for j in range(len(mv.demos))]
            rows["clsdp"].append((cm.n_features_, float(np.mean([r[0] for r in rr])),
                                  float(np.max([r[1] for r in rr])), cw, cc, cm.stop_reason_))
            dm, dw, dc = _timed(lambda: DMP().fit(t, q))
            drel, dra = _ratio(t, q, dm.primitive_)
            rows["dmp"].append((10, drel, dra, dw, dc, ""))
            rg, gw, gc = _timed(lambda: RidgeRBF().fit(t, q))
            grel, gra = _ratio(t, q, rg.primitive_)
            rows["ridge"].append((10, grel, gra, gw, gc, ""))
            print(f"{mv.name:22s} {t.size:5d} {q.shape[1]:3d} {t[-1]:6.1f} | {m.n_features_:6d} {rel:.4f} {ra:6.3f} "
                  f"{1e3 * w:5.0f} | {cm.n_features_:7d} {rows['clsdp'][-1][1]:.4f} {rows['clsdp'][-1][2]:6.3f} {cw:4.1f} "
                  f"| {drel:.4f} {dra:5.2f} | {grel:.4f} {gra:6.2f}  {m.stop_reason_}/{cm.stop_reason_}")
    print(f"\n{'method':8s} {'features (median, max)':>22s} {'rel. residual median (max)':>28s} "
          f"{'frontier ratio median (worst)':>30s} {'time median wall / CPU':>24s}  not converged")
    for name, r in rows.items():
        a = np.array([x[:5] for x in r], float)
        bad = sum(1 for x in r if x[5] not in ("", "converged"))
        print(f"{name:8s} {np.median(a[:, 0]):12.0f} ({a[:, 0].max():.0f}) {np.median(a[:, 1]):18.4f} "
              f"({a[:, 1].max():.4f}) {np.median(a[:, 2]):20.3f} ({a[:, 2].max():.3f}) "
              f"{1e3 * np.median(a[:, 3]):14.1f} / {1e3 * np.median(a[:, 4]):.1f} ms  {bad}")


def test_invariance_table() -> None:
    """Units ×1000 (rad → mrad, m → mm), time ×5 (same samples), joints permuted and one flipped."""
    print(f"\n{'movement':22s} {'k':>3} {'rel':>8} | {'Δk q×1000':>9} {'rel ratio':>9} | {'Δk t×5':>7} "
          f"{'rel ratio':>9} | {'Δk perm/flip':>12} {'rel ratio':>9}")
    worst = [0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        for mv in movements(d=1):
            t, q = mv.t, mv.q
            n = q.shape[1]
            perm = np.roll(np.arange(n), 1)
            sign = np.ones(n)
            sign[0] = -1.0
            base = LSDP(compute_ranking=False).fit(t, q)
            rel = base.primitive_.metrics["relative_residual"]
            out = []
            for tt, qq in ((t, 1000 * q), (5 * t, q), (t, q[:, perm] * sign)):
                m = LSDP(compute_ranking=False).fit(tt, qq)
                dk = m.n_features_ - base.n_features_
                rr = m.primitive_.metrics["relative_residual"] / rel
                out.append((dk, rr))
                worst[0] = max(worst[0], abs(dk))
                worst[1] = max(worst[1], abs(rr - 1))
            print(f"{mv.name:22s} {base.n_features_:3d} {rel:8.4f} | " + " | ".join(
                f"{dk:+9d} {rr:9.6f}" if i < 2 else f"{dk:+12d} {rr:9.6f}" for i, (dk, rr) in enumerate(out)))
    print(f"worst |Δ features| {worst[0]}, worst |relative residual change| {worst[1]:.2e}")


def _exponent(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def test_lsdp_time_vs_n_and_clsdp_time_vs_d() -> None:
    from conftest import load_serve  # the serves, resampled, when present

    try:
        t0, q0 = load_serve(14)
    except OSError:
        t0 = np.linspace(0, 1, 500)
        q0 = movements(d=1)[1].q
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        LSDP().fit(t0, q0)
        for N in (125, 250, 500, 1000, 2000, 4000):
            t = np.linspace(t0[0], t0[-1], N)
            q = np.column_stack([np.interp(t, t0, q0[:, j]) for j in range(q0.shape[1])])
            ws, cs = [], []
            for _ in range(3):
                _, w, c = _timed(lambda: LSDP().fit(t, q))
                ws.append(w)
                cs.append(c)
            rows.append((N, float(np.median(ws)), float(np.median(cs))))
    a = np.array(rows)
    print("\nLSDP time vs N (a serve resampled):  " + "  ".join(f"N={int(r[0])}: {1e3 * r[1]:.0f} ms ({1e3 * r[2]:.0f} CPU)"
                                                        for r in rows))
    print(f"fitted exponent: time ∝ N^{_exponent(a[:, 0], a[:, 2]):.2f} (CPU), N^{_exponent(a[:, 0], a[:, 1]):.2f} (wall)")
    demos = movements(d=20)[8].demos     # a 7-joint movement, 20 demonstrations
    t = movements(d=1)[8].t
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        for d in (2, 5, 10, 20):
            m, w, c = _timed(lambda: CoupledLSDP().fit(t, demos[:d]))
            rows.append((d, w, c, m.n_features_))
    a = np.array(rows, float)
    print("cLSDP time vs d (7 joints, 500 samples): " + "  ".join(
        f"d={int(r[0])}: {r[1]:.2f} s ({r[2]:.2f} CPU, p={int(r[3])})" for r in rows))
    print(f"fitted exponent: time ∝ d^{_exponent(a[:, 0], a[:, 2]):.2f} (CPU), d^{_exponent(a[:, 0], a[:, 1]):.2f} (wall)")
