"""Figures of execution: setpoint timing, CPU of the streaming loop, simulated-WAM speed,
stop time from full speed, and the tracking errors of LSDP, cLSDP, DMP and ridge on serves 14–20.

Run: ``.venv/bin/python -m pytest -q -s tests/benchmarks/bench_execute.py`` (or ``make bench``).
``LSDP_BENCH_EXECUTE_S`` sets the length of the timing run (default 60 s). The machine's CPU
is shared (the figures in README were taken with other work running): timing figures are
what this machine gave, not a bound.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.core import DMP, LSDP, CoupledLSDP, RidgeRBF
from app.execute.metrics import tracking_metrics
from app.execute.motion import motion_limits, plan_stop
from app.execute.plan import execute_offline, primitive_segment
from app.execute.sim import SimRobot
from app.execute.stream import RunOptions, prepare_run
from app.robots import get_robot

ROOT = Path(__file__).resolve().parents[2]
SERVES = (14, 15, 16, 17, 18, 19, 20)
DURATION_S = float(os.environ.get("LSDP_BENCH_EXECUTE_S", "60"))


@pytest.fixture(scope="module")
def wam():
    return get_robot("wam7", load_meshes=False)


def _serve(serves_dir: Path, i: int) -> tuple[np.ndarray, np.ndarray]:
    q = np.loadtxt(serves_dir / f"robot_{i}.txt")[:, 1:8]
    return 0.002 * np.arange(q.shape[0]), q


def _named(prim, robot):
    import dataclasses

    return dataclasses.replace(prim, joint_names=tuple(robot.joint_names))


@pytest.mark.parametrize("realtime", [False, True], ids=["normal", "realtime"])
def test_setpoint_timing_and_cpu(wam, serves_dir, realtime) -> None:
    """500 Hz setpoints to a sim-robot process on loopback for DURATION_S: |Δt − 2 ms|, gaps, CPU;
    once at normal priority, once asking for SCHED_FIFO (--realtime; skipped without the permission)."""
    t, q = _serve(serves_dir, 14)
    prim = _named(LSDP().fit(t, q).primitive_, wam)
    speed = min(1.0, (prim.t_end - prim.t_start) / DURATION_S)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    flags = ["--realtime"] if realtime else []
    sim = subprocess.Popen([sys.executable, "-m", "app.cli", "sim-robot", "--port", "0", "--plant", "ideal", *flags],
                           stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        port = int(sim.stdout.readline().split("udp://127.0.0.1:")[1].split(",")[0])
        run = prepare_run(prim, wam, "127.0.0.1", port, RunOptions(speed=speed, collisions=False, hold_s=0.1,
                                                                    realtime=realtime))
        res = run.execute()
        if realtime:
            import os as _os

            _os.sched_setscheduler(0, _os.SCHED_OTHER, _os.sched_param(0))  # back to normal for the rest
    finally:
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=10)
    dt = np.diff(res.send_times)
    dev = np.abs(dt - 0.002) * 1e3
    if realtime and not res.realtime:
        pytest.skip("no permission for real-time scheduling here")
    print(f"\nsetpoint timing{' (realtime)' if realtime else ''} over {res.wall_s:.1f} s ({res.t.size} setpoints, speed {speed:.4f}): "
          f"p50 |dt-2ms| {np.percentile(dev, 50):.3f} ms, p99 {np.percentile(dev, 99):.3f} ms, "
          f"max gap {dt.max() * 1e3:.2f} ms, gaps > 4 ms: {(dt > 0.004).sum()}, skipped ticks {res.skipped_ticks}; "
          f"lsdp run loop CPU {100 * res.cpu_s / res.wall_s:.1f} % of a core; load avg {os.getloadavg()[0]:.1f}")
    assert res.status == "done"


def test_sim_speed_offline(wam) -> None:
    """SimRobot.track (no sockets) on 10 s of a WAM movement at 500 Hz: × real time."""
    sim = SimRobot(wam)
    t = np.arange(5001) / 500.0
    q = wam.home + 0.4 * np.sin(2 * np.pi * 0.5 * t)[:, None]
    sim.track(t[:50], q[:50])
    best = min(_time(lambda: sim.track(t, q)) for _ in range(3))
    cpu = min(_cpu(lambda: sim.track(t, q)) for _ in range(3))
    print(f"\nsim-robot offline: {t[-1]:.0f} s of WAM motion in {best * 1e3:.0f} ms wall = {t[-1] / best:.0f}x real "
          f"time; {cpu * 1e3:.0f} ms CPU = {t[-1] / cpu:.0f}x real time per CPU second (load avg "
          f"{os.getloadavg()[0]:.1f})")
    assert t[-1] / best > 1.0


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def test_stop_from_full_speed(wam) -> None:
    """The jerk-limited stop from every joint at its velocity limit (and ± its acceleration limit)."""
    lim = motion_limits(wam)
    worst = 0.0
    for acc_sign in (-1.0, 0.0, 1.0):
        seg = plan_stop(wam.home, lim.velocity, acc_sign * lim.acceleration, lim)
        worst = max(worst, seg.duration)
        assert (np.abs(seg.qdd) <= lim.acceleration * (1 + 1e-6)).all()
    print(f"\nstop from full speed (|qd| = 10 rad/s, qdd in {{-200, 0, +200}}): at rest within {worst:.3f} s, "
          f"|qdd| <= 200 rad/s^2, jerk <= {lim.jerk[0]:g} rad/s^3")
    assert worst <= 0.5


def test_tracking_errors_by_method(wam, serves_dir) -> None:
    """LSDP, cLSDP, DMP, ridge on serves 14–20 executed on the simulated WAM at speed 1 and 0.5."""
    data = [_serve(serves_dir, i) for i in SERVES]
    prims: dict[str, list] = {"lsdp": [], "dmp": [], "ridge": []}
    for t, q in data:
        prims["lsdp"].append(_named(LSDP().fit(t, q).primitive_, wam))
        prims["dmp"].append(_named(DMP().fit(t, q).primitive_, wam))
        prims["ridge"].append(_named(RidgeRBF().fit(t, q).primitive_, wam))
    t0 = data[0][0]
    clsdp = _named(CoupledLSDP().fit(t0, [q for _, q in data]).primitive_, wam)
    prims["clsdp"] = [clsdp] * len(data)
    sim = SimRobot(wam)
    acc_limit = motion_limits(wam).acceleration
    print("\nmethod  speed  RMS (mrad)  max (mrad)  peak effort/limit  start |qdd| max (rad/s^2)  "
          "start qdd beyond 200: movements  first-50 ms max err (mrad)  | from rest, no approach: "
          "first-50 ms max err (mrad), peak effort/limit, movements at a limit")
    for method, plist in prims.items():
        for speed in (1.0, 0.5):
            rms, mx, ratio, start_acc, first = [], [], [], [], []
            cold_err, cold_ratio = [], []
            for j, prim in enumerate(plist):
                demo = j if method == "clsdp" else 0
                # the paper's situation: the controller starts the primitive with the arm at rest at its
                # start pose (no approach matching its start velocity and acceleration)
                seg = primitive_segment(prim, speed, demo=demo)
                cold = sim.track(seg.t, seg.q, seg.qd, seg.qdd, start=seg.q[0], start_velocity=np.zeros(7))
                cm = tracking_metrics(cold.q_cmd, cold.q, cold.effort, cold.effort_limits)
                cold_err.append(float(np.abs(cold.error[:25]).max()))
                cold_ratio.append(cm.effort_ratio)
                plan, tr = execute_offline(prim, sim, speed=speed, demo=demo)
                rows = plan.part("primitive")
                m = tracking_metrics(tr.q_cmd[rows], tr.q[rows], tr.effort[rows], tr.effort_limits)
                rms.append(m.rms_all)
                mx.append(m.max_all)
                ratio.append(m.effort_ratio)
                start_acc.append(float(np.abs(plan.qdd[rows.start]).max()))
                first.append(float(np.abs(tr.error[rows][:25]).max()))
            beyond = sum(a > acc_limit[0] for a in start_acc)
            print(f"{method:6s}  {speed:4.1f}   {1e3 * np.mean(rms):8.3f}   {1e3 * np.max(mx):9.3f}   "
                  f"{np.max(ratio):8.2f}            {np.max(start_acc):9.1f}                 "
                  f"{beyond}/{len(plist)}                          {1e3 * np.max(first):8.3f}      |  "
                  f"{1e3 * np.max(cold_err):8.2f}  {np.max(cold_ratio):5.2f}  "
                  f"{sum(r >= 1.0 - 1e-9 for r in cold_ratio)}/{len(plist)}")
