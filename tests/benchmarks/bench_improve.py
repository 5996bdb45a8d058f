"""Issue 22's figures: rollout speed, the drag fit, and the measured claim (top-K vs the rest).

Run: ``PYTHONPATH=. .venv/bin/python -m pytest -s -q tests/benchmarks/bench_improve.py``

The claim's grid is configurable (the full grid of the issue is far too heavy
for a shared 2-core machine in one go):

- ``LSDP_BENCH_IMPROVE_SERVES`` (default ``15``; the issue: ``14,15,16,17,18``)
- ``LSDP_BENCH_IMPROVE_OFFSETS`` metres off the racket path (default ``0.02,0.05,0.10``)
- ``LSDP_BENCH_IMPROVE_PARAMS`` (default ``top:3,top:5,top:10,bottom:5,random:5,all``)
- ``LSDP_BENCH_IMPROVE_METHODS`` (default ``cma,pibb``)
- ``LSDP_BENCH_IMPROVE_ORDERS`` (default ``entry,contribution``; contribution only for top/bottom)
- ``LSDP_BENCH_IMPROVE_SEEDS`` (default 3; the issue: 10), ``LSDP_BENCH_IMPROVE_BUDGET`` (default 200)

The via-point: the demonstration's primitive's racket position at mid-time,
moved by the offset perpendicular to the racket's velocity there (in the
plane spanned by the velocity and the vertical), tolerance 1 cm.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import numpy as np
import pytest

SERVES = Path(os.environ.get("LSDP_SHARED", Path(__file__).resolve().parents[3] / "shared")) / "data" / "wam-serves"
if not SERVES.is_dir():
    SERVES = Path("/work/shared/data/wam-serves")


def _env(name: str, default: str) -> list[str]:
    return [s.strip() for s in os.environ.get(name, default).split(",") if s.strip()]


def _serve_primitive(i: int):
    from app.core import LSDP

    if not SERVES.is_dir():
        pytest.skip(f"real WAM serves not found at {SERVES}")
    raw = np.loadtxt(SERVES / f"robot_{i}.txt")
    q = raw[:500, 1:8]
    t = 0.002 * np.arange(q.shape[0])
    from app.robots import get_robot

    robot = get_robot("wam7", load_meshes=False)
    prim = LSDP().fit(t, q).primitive_
    from dataclasses import replace

    return replace(prim, joint_names=robot.joint_names), robot


def _viapoint(prim, robot, offset: float) -> dict:
    t = np.linspace(prim.t_start, prim.t_end, 500)
    path = robot.fk_path(prim.evaluate(t), "racket")
    i = 250
    v = path[i + 1] - path[i - 1]
    v /= np.linalg.norm(v)
    up = np.array([0.0, 0.0, 1.0])
    d = up - (up @ v) * v
    d /= np.linalg.norm(d)
    return {"kind": "viapoint", "time": float(t[i]), "point": (path[i] + offset * d).tolist(), "tolerance": 0.01}


def test_rollout_speed() -> None:
    from app.improve import ImproveOptions, ParameterSubset, improve_primitive, select_features
    from app.tasks import bind_task, load_task

    prim, robot = _serve_primitive(15)
    rows = []
    for name, task in (("via-point", _viapoint(prim, robot, 0.05)), ("serve (ball flight)", {"kind": "serve"})):
        problem = bind_task(load_task(task), prim, robot)
        sub = ParameterSubset(prim, select_features(prim, "top:5"), problem.t)
        Z = np.random.default_rng(0).standard_normal((100, sub.size))
        problem.run(*sub.trajectories(Z[:2]))                 # warm (numba compiled, caches)
        wall, cpu = np.inf, np.inf
        for _ in range(5):
            t0, c0 = time.perf_counter(), time.process_time()
            problem.run(*sub.trajectories(Z))
            wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
        rows.append((name, 1e3 * cpu / 100, 1e3 * wall / 100))
    t0, c0 = time.perf_counter(), time.process_time()
    improve_primitive(prim, _viapoint(prim, robot, 0.05), robot, ImproveOptions(params="top:5", rollouts=300))
    full, full_cpu = time.perf_counter() - t0, time.process_time() - c0
    load = os.getloadavg()[0]
    print(f"\nrollout speed (serve 15, 500 samples, batch of 100, best of 5; load average {load:.1f} on "
          f"{os.cpu_count()} cores — CPU time is this process's, wall time includes waiting for a core):")
    for name, cpu_ms, wall_ms in rows:
        print(f"  {name:22s} {cpu_ms:.3f} ms CPU, {wall_ms:.3f} ms wall per rollout")
    print(f"  300-rollout CMA-ES search (via-point, top:5, binding and reach check included): "
          f"{full_cpu:.2f} s CPU, {full:.2f} s wall")


def test_rollout_backends() -> None:
    """The same search on each backend of app.parallel (the sweeps'): sequential, loky processes, Dask."""
    import distributed

    from app.improve import ImproveOptions, improve_primitive

    prim, robot = _serve_primitive(15)
    task = {"kind": "serve"}
    opts = dict(params="top:5", method="pibb", rollouts=300, popsize=50, seed=0)
    rows = []
    base = improve_primitive(prim, task, robot, ImproveOptions(**opts))
    problem = base.problem
    for name, extra in (("sequential", {}), ("loky, 2 processes (first: spawns them)", {"n_jobs": 2}),
                        ("loky, 2 processes (again)", {"n_jobs": 2})):
        t0 = time.perf_counter()
        res = improve_primitive(prim, task, robot, ImproveOptions(**opts, **extra), problem=problem)
        rows.append((name, time.perf_counter() - t0))
        np.testing.assert_array_equal(res.search.costs, base.search.costs)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        t0 = time.perf_counter()
        res = improve_primitive(prim, task, robot, ImproveOptions(**opts, dask=cluster.scheduler_address),
                                problem=problem)
        rows.append(("dask LocalCluster, 2 worker processes", time.perf_counter() - t0))
        np.testing.assert_array_equal(res.search.costs, base.search.costs)
    print(f"\n300-rollout PI^BB serve search (serve 15, top:5, 50 rollouts per update; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores), same costs on every backend:")
    for name, sec in rows:
        print(f"  {name:42s} {sec:.2f} s wall")


def test_drag_fit() -> None:
    from app.tasks.drag import fit_drag

    files = sorted(SERVES.glob("ball_*.txt"))
    if not files:
        pytest.skip("no ball recordings")
    fit = fit_drag(files)
    print(f"\ndrag fit: k_d = {fit.drag:.4f} 1/m, RMS residual {1e3 * fit.rms:.2f} mm "
          f"(without drag {1e3 * fit.rms_no_drag:.2f} mm), {fit.n_points} samples in {len(fit.segments)} segments:")
    for seg in fit.segments:
        print("   ", seg)


def _row(key: tuple, vals: list, budget: int) -> str:
    solved = [f for f, _ in vals if f is not None]
    med = statistics.median([f if f is not None else budget + 1 for f, _ in vals])
    med_s = f"{med:.0f}" if med <= budget else f"> {budget}"
    dist = statistics.median(d for _, d in vals)
    off, method, par, order = key
    return (f"| {100 * off:.0f} cm | {method} | {par} | {order} | {len(solved)}/{len(vals)} | {med_s} | "
            f"{100 * dist:.2f} cm |")


@pytest.mark.timeout(7200)
def test_claim_grid() -> None:
    from app.improve import ImproveOptions, improve_primitive
    from app.tasks import bind_task, load_task

    serves = [int(s) for s in _env("LSDP_BENCH_IMPROVE_SERVES", "15")]
    offsets = [float(s) for s in _env("LSDP_BENCH_IMPROVE_OFFSETS", "0.02,0.05,0.10")]
    params = _env("LSDP_BENCH_IMPROVE_PARAMS", "top:3,top:5,top:10,bottom:5,random:5,all")
    methods = _env("LSDP_BENCH_IMPROVE_METHODS", "cma,pibb")
    orders = _env("LSDP_BENCH_IMPROVE_ORDERS", "entry,contribution")
    seeds = int(os.environ.get("LSDP_BENCH_IMPROVE_SEEDS", "3"))
    budget = int(os.environ.get("LSDP_BENCH_IMPROVE_BUDGET", "200"))
    results: dict[tuple, list[tuple[int | None, float]]] = {}
    start = time.perf_counter()
    for s in serves:
        prim, robot = _serve_primitive(s)
        k = prim.n_features
        for off in offsets:
            task = _viapoint(prim, robot, off)
            problem = bind_task(load_task(task), prim, robot)
            for method in methods:
                for par in params:
                    mode = par.split(":")[0]
                    if ":" in par and int(par.split(":")[1]) > k:
                        continue
                    for order in (orders if mode in ("top", "bottom") else ["entry"]):
                        for seed in range(seeds):
                            res = improve_primitive(prim, task, robot, ImproveOptions(
                                params=par, order=order, method=method, rollouts=budget, seed=seed),
                                problem=problem)
                            key = (off, method, par, order if mode in ("top", "bottom") else "-")
                            results.setdefault(key, []).append((res.search.first_solved, res.best_row["distance"]))
                        print("  ", _row(key, results[key], budget), flush=True)
        print(f"\nserve {s}: {k} features")
    print(f"\nclaim grid: serves {serves}, offsets {offsets}, seeds {seeds}, budget {budget} "
          f"({time.perf_counter() - start:.0f} s)")
    print("| offset | method | params | order | solved | rollouts to 1 cm (median) | final distance (median) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for key, vals in results.items():
        print(_row(key, vals, budget))


def test_serve_search() -> None:
    """The serve task: each demonstration's LSDP primitive, searched for a landing on the far half.

    ``LSDP_BENCH_IMPROVE_SERVES`` (default ``14,15,16,17,18`` here), 600 rollouts, seed 0, σ 2.
    """
    from app.improve import ImproveOptions, improve_primitive

    serves = [int(s) for s in _env("LSDP_BENCH_IMPROVE_SERVES", "14,15,16,17,18")]
    print("\nserve task (600 rollouts, seed 0, sigma 2):")
    print("| serve | method | params | parent | best | landing to target | CPU |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in serves:
        prim, robot = _serve_primitive(s)
        for method in ("pibb", "cma"):
            for params in ("top:3", "all"):
                c0 = time.process_time()
                res = improve_primitive(prim, {"kind": "serve"}, robot, ImproveOptions(
                    params=params, method=method, rollouts=600, seed=0, sigma=2.0))
                b = res.best_row
                dist = f"{100 * b['landing_distance']:.1f} cm" if b["landing_distance"] is not None else "–"
                print(f"| {s} | {method} | {params} | {res.parent_row['outcome']} ({res.parent_row['cost']:.2f}) | "
                      f"{b['outcome']} ({b['cost']:.3f}) | {dist} | {time.process_time() - c0:.1f} s |", flush=True)
