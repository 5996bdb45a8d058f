"""Issue 11 figures: LSDP fit, warm re-fit after a λ change, and the dashboard's live preview.

Run: ``.venv/bin/python -m pytest -s -o python_files='bench_*.py' tests/benchmarks/bench_warm.py``
(or ``make bench``). Prints a table; asserts nothing about time. Each figure is
the median over the five serves of the best of 5 repeats, CPU (``process_time``)
and wall clock, with the load average: the machine is shared.
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np

from app.core.baselines import DMP
from app.core.lsdp import LSDP, FitWarning, _stack
from app.core.rank.ranking import regularisation_path
from app.ui.train.preview import PREVIEW_ITERATIONS


def _best(fn, repeats: int = 5) -> tuple[float, float]:
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return min(wall), min(cpu)


def _mp_dmp_fit(t, q):
    try:
        from movement_primitives.dmp import DMP as MPDMP
    except Exception:  # pragma: no cover - optional benchmark dependency
        return None

    def fit() -> None:
        d = MPDMP(n_dims=q.shape[1], execution_time=float(t[-1] - t[0]), dt=float(t[1] - t[0]), n_weights_per_dim=10)
        d.imitate(t, q)
    return fit


def test_fit_warm_refit_and_preview(serves) -> None:
    warnings.simplefilter("ignore", FitWarning)
    LSDP().fit(*serves[0])                      # imports, caches
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in (
        "LSDP fit (defaults, with ranking)", "LSDP fit without the ranking path",
        "warm re-fit λ1×2 (converged, with ranking)", "warm re-fit λ1×2, no ranking",
        f"live preview (warm, {PREVIEW_ITERATIONS} iteration, no ranking)", "app DMP fit",
        "movement_primitives DMP fit", "ranking path alone (final features)")}
    quality = []
    for t, q in serves:
        cold = LSDP().fit(t, q)
        m = cold.primitive_.metrics
        quality.append((cold.n_features_, m["relative_residual"]))
        keys = list(rows)
        rows[keys[0]].append(_best(lambda: LSDP().fit(t, q)))
        rows[keys[1]].append(_best(lambda: LSDP(compute_ranking=False).fit(t, q)))
        l1 = 2 * cold.lambda1
        rows[keys[2]].append(_best(lambda: LSDP(lambda1=l1).fit(t, q, warm_start_from=cold)))
        rows[keys[3]].append(_best(lambda: LSDP(lambda1=l1, compute_ranking=False).fit(t, q, warm_start_from=cold)))
        rows[keys[4]].append(_best(lambda: LSDP(lambda1=l1, compute_ranking=False, warm_max_iter=PREVIEW_ITERATIONS)
                                   .fit(t, q, warm_start_from=cold)))
        rows[keys[5]].append(_best(lambda: DMP().fit(t, q)))
        mp = _mp_dmp_fit(t, q)
        rows[keys[6]].append(_best(mp) if mp is not None else (float("nan"), float("nan")))
        X, Xdd = _stack(t, cold.state_)
        rows[keys[7]].append(_best(lambda: regularisation_path(X, Xdd, q - q.mean(0), lambda1=cold.lambda1_,
                                                               lambda2=cold.lambda2_), repeats=9))
    print(f"\nLSDP on the serves robot_14 … robot_18 (500 × 7), load average {os.getloadavg()[0]:.1f}; "
          f"features {[k for k, _ in quality]}, relative residual ≤ {max(r for _, r in quality):.3f}")
    print(f"{'what':52s} {'CPU ms':>8s} {'wall ms':>8s} {'fits/s (wall)':>14s}")
    for name, vals in rows.items():
        a = np.array(vals, float)
        wall, cpu = float(np.median(a[:, 0])), float(np.median(a[:, 1]))
        print(f"{name:52s} {1e3 * cpu:8.1f} {1e3 * wall:8.1f} {1.0 / wall if wall > 0 else float('nan'):14.1f}")
