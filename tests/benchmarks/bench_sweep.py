"""λ sweeps and cross-validation on the real serves robot_14 ... robot_18 (``make bench``).

- a 20 × 20 λ grid of LSDP fits on each of the five serves (2000 fits), with
  ``lsdp sweep --jobs 2`` (joblib's loky processes) and with ``--dask`` on a
  ``distributed.LocalCluster`` of 2 single-threaded worker processes (the
  same code through joblib's dask backend): wall time, fits per second, the
  median fit, and what the knee / target / CV rules choose;
- the cross-validation curve: cLSDP leave-one-serve-out over a λ1 grid, and
  LSDP's demonstration-transfer CV (scored on the other serves, no extra
  fits), with their wall times.

``LSDP_BENCH_SWEEP_N`` (default 20) sets the grid side, for a quicker look; a sweep still running
after ``LSDP_BENCH_SWEEP_BUDGET_S`` (default 600) seconds is interrupted as a user would (Ctrl-C:
it keeps the fits done) and its throughput extrapolated to the whole grid.
Figures only: no timed assertions.
"""

from __future__ import annotations

import inspect
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.core.evaluate import crossval
from app.core.evaluate import selection
from app.core.lsdp import LSDP
from app.jobs.sweep import choices, read_csv, run_sweep

REPO = Path(__file__).resolve().parents[2]
N = int(os.environ.get("LSDP_BENCH_SWEEP_N", "20"))
#: seconds a sweep may run before it is interrupted (then its throughput is extrapolated to the grid)
BUDGET = float(os.environ.get("LSDP_BENCH_SWEEP_BUDGET_S", "600"))
RELATIVE = "penalty" in inspect.signature(LSDP.__init__).parameters
L1 = "1e-4:1e-1" if RELATIVE else "1e-2:10"
L2 = "1e-8:1e-4"


def _files(serves_dir: Path) -> list[str]:
    return [str(serves_dir / f"robot_{i}.txt") for i in (14, 15, 16, 17, 18)]


def _cli(args: list[str], cwd: Path) -> tuple[dict, float]:
    """``lsdp sweep ... --json`` in its own process; interrupted (Ctrl-C, as a user would) after BUDGET s.

    An interrupted sweep writes the fits done and exits 130 (its summary says ``cancelled``): the
    figures are then its throughput and the extrapolated time of the whole grid.
    """
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "sweep", *args, "--json", "--quiet"], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=BUDGET)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=600)
    wall = time.perf_counter() - start
    assert proc.returncode in (0, 130), err[-2000:]
    return json.loads(out), wall


def _uptime() -> str:
    with open("/proc/loadavg") as fh:
        return "load average " + ", ".join(fh.read().split()[:3])


def _where(value: float, grid: list[float]) -> str:
    """Position of a chosen λ in its grid, saying when it is an end (the rule may want a wider grid)."""
    i = int(np.argmin(np.abs(np.log(grid) - np.log(value))))
    end = " (bottom of the grid)" if i == 0 else " (top of the grid)" if i == len(grid) - 1 else ""
    return f"{i + 1}/{len(grid)}{end}"


def _report(label: str, summary: dict, wall: float, csv: Path) -> None:
    rows = read_csv(csv)
    secs = [r["seconds"] for r in rows if r["status"] == "ok"]
    rate = summary["fits"] / summary["seconds"]
    done = (f"interrupted after {BUDGET:.0f} s: {summary['fits']} of {summary['planned']} fits, whole grid "
            f"≈ {summary['planned'] / rate:.0f} s at this rate" if summary.get("cancelled") else "complete")
    print(f"{label}: {summary['fits']} fits in {summary['seconds']:.1f} s of sweep ({wall:.1f} s with start-up), "
          f"{rate:.2f} fits/s, median fit {statistics.median(secs):.3f} s, {summary['failed']} failed; "
          f"{summary['backend']}; {done}; {_uptime()} after")
    g1 = sorted({float(r["lambda1"]) for r in rows})
    g2 = sorted({float(r["lambda2"]) for r in rows})
    for rule, c in summary["choices"].items():
        print(f"  {rule}: lambda1 {c['lambda1']:.4g} [{_where(c['lambda1'], g1)}], lambda2 {c['lambda2']:.4g} "
              f"[{_where(c['lambda2'], g2)}] — {c['reason']}")


@pytest.mark.timeout(7200)
def test_sweep_20x20_on_five_serves_jobs_2(serves_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    before = _uptime()
    summary, wall = _cli([*_files(serves_dir), "--lambda1", f"{L1}:{N}", "--lambda2", f"{L2}:{N}",
                          "--jobs", "2", "--target-residual", "5%", "-o", str(out)], tmp_path)
    print()
    print(f"lsdp sweep 5 serves --lambda1 {L1}:{N} --lambda2 {L2}:{N} --jobs 2 [{before}] "
          f"({'scale-free' if RELATIVE else 'raw'} λ's)")
    _report("  --jobs 2", summary, wall, out)


@pytest.mark.timeout(7200)
def test_sweep_20x20_on_five_serves_local_cluster(serves_dir: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "sweep-dask.csv"
    before = _uptime()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        summary, wall = _cli([*_files(serves_dir), "--lambda1", f"{L1}:{N}", "--lambda2", f"{L2}:{N}",
                              "--dask", cluster.scheduler_address, "--target-residual", "5%", "-o", str(out)],
                             tmp_path)
    print()
    print(f"lsdp sweep 5 serves --lambda1 {L1}:{N} --lambda2 {L2}:{N} --dask <LocalCluster, 2 workers> "
          f"[{before}]")
    _report("  LocalCluster(2)", summary, wall, out)


@pytest.mark.timeout(7200)
def test_cv_curve_time(serves) -> None:
    l1 = selection.log_grid(1e-3, 0.3, 6) if RELATIVE else selection.log_grid(0.1, 30, 6)
    print()
    for method, l2 in (("clsdp", 3e-6), ("lsdp", 2.7e-6)):
        tasks = crossval.plan(method, len(serves), l1, [l2], cv="demos", frontier=False)
        start = time.perf_counter()
        res = run_sweep(serves, tasks, n_jobs=2)
        wall = time.perf_counter() - start
        curve = selection.cv_curve(res.rows)
        pick = choices(res.rows)["cv"]
        kind = "leave one serve out" if method == "clsdp" else "each fit scored on the other 4 serves"
        print(f"CV curve, {method} ({kind}), {len(l1)} λ1 values: {len(tasks)} fits in {wall:.1f} s "
              f"(--jobs 2)")
        for r in curve.rows():
            print(f"  lambda1 {r['lambda1']:.4g}: {r['n_features']:5.1f} features, held-out relative residual "
                  f"{100 * r['mean']:.2f} ± {100 * r['se']:.2f} %")
        print(f"  chosen (1-s.e. rule): lambda1 {pick.lambda1:.4g}")
        assert np.all(np.isfinite(curve.mean))
