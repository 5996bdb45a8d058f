"""Issue 11 figures on ≥ 20 generated movements: per method, invariance, time vs N and d.

- per method (LSDP, cLSDP on 3 demonstrations of each, DMP, RidgeRBF): features, relative
  residual, frontier ratio (median and worst), time;
- the invariance table: q × {1e-3, 57.3, 1000}, t × {0.5, 2, 5} (same samples), a joint's
  sign flipped, the joints permuted: the change in features and in relative residual, per
  method (cLSDP on the small movements only);
- LSDP time vs N (a serve resampled) and cLSDP time vs d, with fitted exponents.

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
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from movements import movements, quality as _ratio  # noqa: E402

from app.core.baselines import DMP, RidgeRBF  # noqa: E402
from app.core.lsdp import LSDP, CoupledLSDP, FitWarning  # noqa: E402


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


@pytest.mark.timeout(1800)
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


@pytest.mark.timeout(1800)
def test_clsdp_multires_against_single_resolution() -> None:
    """cLSDP's two-resolution fit (the default) against ``multires=False`` on the generated movements.

    Per movement (3 demonstrations; those up to 8000 samples × joints): eq. (1) cost, parameters and
    CPU time of both; the cost ratio says whether the faster fit finds as good an optimum.
    """
    print(f"\n{'movement':22s} {'N':>5} {'n':>3} | multires p  cost        CPU s | single p  cost        CPU s "
          f"| cost ratio  CPU ratio")
    cost_r, cpu_r, cpu_m, cpu_s = [], [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        for mv in movements(d=3):
            if mv.t.size * mv.q.shape[1] > 8000:
                continue
            a, _, ca = _timed(lambda: CoupledLSDP(compute_ranking=False).fit(mv.t, mv.demos))
            b, _, cb = _timed(lambda: CoupledLSDP(compute_ranking=False, multires=False).fit(mv.t, mv.demos))
            fa, fb = a.primitive_.metrics["cost"], b.primitive_.metrics["cost"]
            cost_r.append(fa / fb)
            cpu_r.append(ca / cb)
            cpu_m.append(ca)
            cpu_s.append(cb)
            print(f"{mv.name:22s} {mv.t.size:5d} {mv.q.shape[1]:3d} | {a.n_features_:10d} {fa:11.5g} {ca:5.1f} | "
                  f"{b.n_features_:8d} {fb:11.5g} {cb:5.1f} | {fa / fb:10.4f} {ca / cb:9.2f}")
    print(f"cost ratio median {np.median(cost_r):.4f} (best {min(cost_r):.4f}, worst {max(cost_r):.4f}); CPU "
          f"{sum(cpu_m):.1f} s vs {sum(cpu_s):.1f} s in all, ratio median {np.median(cpu_r):.2f}")


#: (label, what, factor): q scaled (units), t scaled (same samples, another duration), joint 0's sign flipped,
#: joints permuted (rolled by one)
TRANSFORMS = [("q×1e-3", "q", 1e-3), ("q×57.3", "q", 57.3), ("q×1000", "q", 1000.0), ("t×0.5", "t", 0.5),
              ("t×2", "t", 2.0), ("t×5", "t", 5.0), ("sign flip", "flip", -1.0), ("permute", "perm", 0.0)]


def _transform(t, qs, what, f):
    """(t, [q...]) after one of TRANSFORMS (applied the same to every demonstration)."""
    n = qs[0].shape[1]
    if what == "q":
        return t, [q * f for q in qs]
    if what == "t":
        return t * f, qs
    if what == "flip":
        sign = np.ones(n)
        sign[0] = -1.0
        return t, [q * sign for q in qs]
    perm = np.roll(np.arange(n), 1)
    return t, [q[:, perm] for q in qs]


def _fit_k_rel(method, t, qs) -> tuple[int, float]:
    """(features, relative residual) of a method's default fit; cLSDP: the mean over its demonstrations."""
    if method == "clsdp":
        m = CoupledLSDP(compute_ranking=False).fit(t, qs)
        return m.n_features_, float(np.mean([_ratio(t, q, m.primitive_, demo=j, frontier_too=False)[0]
                                             for j, q in enumerate(qs)]))
    est = {"lsdp": lambda: LSDP(compute_ranking=False), "dmp": DMP, "ridge": RidgeRBF}[method]()
    m = est.fit(t, qs[0])
    return m.n_features_, _ratio(t, qs[0], m.primitive_, frontier_too=False)[0]


#: cLSDP's invariance runs on the small movements only (≤ 3 joints, ≤ 800 samples, 2 demonstrations):
#: 9 cLSDP fits per movement
def _small(mv) -> bool:
    return mv.q.shape[1] <= 3 and mv.t.size <= 800


@pytest.mark.timeout(1800)
def test_invariance_table() -> None:
    """Per method: the change in features and relative residual under TRANSFORMS (target: none, ≤ 1 %)."""
    labels = [x[0] for x in TRANSFORMS]
    summary = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        for method in ("lsdp", "clsdp", "dmp", "ridge"):
            print(f"\ninvariance, {method}: Δ features / relative residual ratio (transformed ÷ original)")
            print(f"{'movement':22s} {'k':>3} {'rel':>7} | " + " | ".join(f"{lab:>14s}" for lab in labels))
            changed, worst, cases = 0, 0.0, 0
            w0, c0 = time.perf_counter(), time.process_time()
            for mv in movements(d=2 if method == "clsdp" else 1):
                if method == "clsdp" and not _small(mv):
                    continue
                qs = mv.demos if method == "clsdp" else [mv.q]
                k0, rel0 = _fit_k_rel(method, mv.t, qs)
                cells = []
                for _, what, f in TRANSFORMS:
                    k, rel = _fit_k_rel(method, *_transform(mv.t, qs, what, f))
                    ratio = rel / rel0 if rel0 > 0 else float("nan")
                    changed += int(k != k0)
                    worst = max(worst, abs(ratio - 1.0)) if np.isfinite(ratio) else float("inf")
                    cases += 1
                    cells.append(f"{k - k0:+4d} {ratio:9.6f}")
                print(f"{mv.name:22s} {k0:3d} {rel0:7.4f} | " + " | ".join(cells))
            summary[method] = (changed, cases, worst, time.perf_counter() - w0, time.process_time() - c0)
    print("\ninvariance summary (q×{1e-3, 57.3, 1000}, t×{0.5, 2, 5}, joint 0 sign flip, joints permuted):")
    print(f"{'method':8s} {'feature counts changed':>24s} {'worst |rel. residual change|':>30s} {'time':>16s}")
    for method, (changed, cases, worst, w, c) in summary.items():
        print(f"{method:8s} {changed:>14d} of {cases:<7d} {worst:>30.2e} {w:8.1f} s ({c:.1f} CPU)"
              + ("   (≤ 3 joints, ≤ 800 samples, 2 demonstrations)" if method == "clsdp" else ""))


def _exponent(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


@pytest.mark.timeout(1800)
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
        for N in (125, 250, 500, 1000, 2000, 4000, 8000):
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
    big = a[:, 0] >= 1000
    print(f"fitted exponent: time ∝ N^{_exponent(a[:, 0], a[:, 2]):.2f} (CPU), N^{_exponent(a[:, 0], a[:, 1]):.2f} (wall); "
          f"N ≥ 1000 only (past the fixed cost): N^{_exponent(a[big, 0], a[big, 2]):.2f} (CPU)")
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


@pytest.mark.timeout(1800)
def test_clsdp_canonical_signs_against_the_given_ones() -> None:
    """cLSDP's canonical joint signs (``align_signs=True``, the default) against the signs the data
    came with (``align_signs=False``, the paper's model), eq. (1) at the same raw λ's (the
    given-sign fit's: λ1_max itself depends on the signs, so relative λ1's would not compare)."""
    from conftest import load_serve

    problems = []
    try:
        serves = [load_serve(i) for i in (14, 15, 16, 17, 18)]
        t = serves[0][0]
        qs = [q for _, q in serves]
        problems.append(("five serves", t, qs))
        problems += [(f"four serves (without robot_{14 + i})", t, qs[:i] + qs[i + 1:]) for i in range(3)]
    except OSError:
        pass
    problems += [(mv.name, mv.t, mv.demos) for mv in movements(d=3)]
    print(f"\n{'problem':36s} signs         | given: p  cost        | aligned: p  cost        | ratio")
    ratios = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        for name, t, qs in problems:
            a = CoupledLSDP(compute_ranking=False, align_signs=False).fit(t, qs)
            b = CoupledLSDP(compute_ranking=False, penalty="raw", lambda1=a.lambda1_,
                            lambda2=a.lambda2_).fit(t, qs)
            s = b.signs_
            ca, cb = a.primitive_.metrics["cost"], b.primitive_.metrics["cost"]
            ratios.append(cb / ca)
            pattern = "".join("+" if x > 0 else "-" for x in s)
            print(f"{name:36s} {pattern:13s} | {a.n_features_:8d} {ca:11.5g} | {b.n_features_:10d} {cb:11.5g} | "
                  f"{cb / ca:.3f}")
    r = np.array(ratios)
    print(f"aligned / given eq. (1): median {np.median(r):.3f}, best {r.min():.3f}, worst {r.max():.3f}")
