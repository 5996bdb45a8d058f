"""Live capture and session-scale segmentation figures (``make bench``; ``-s`` shows them).

- UDP ingest of 500 Hz x 7 joints on loopback: samples lost, CPU of the
  receiving process, memory. The issue asks for 10 minutes; the default here is
  ``LSDP_BENCH_INGEST_S`` = 30 s so that ``make bench`` stays short — set it to
  600 for the full figure.
- a movement becomes a candidate: time from the movement's last sample leaving
  the sender (paced in real time) to the candidate appearing.
- a 1-hour recording (1.8 M samples, pushed faster than real time): flush,
  detection and Stop (store + demonstrations) times.
- a ROS 2 MCAP bag of 10 minutes at 500 Hz: import time.

``lsdp segment`` on an hour of SL text and the SL reading speed are in bench_segment.py.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.live.hub import LiveHub
from app.live.packets import encode_packet
from app.store.store import Store
from tests.bag_helpers import write_joint_bag
from tests.live_helpers import moves_with_rests

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}

SENDER = """
import socket, sys, time, json
port, n, rate = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
q = [0.1, -0.2, 0.3, 1.2, 0.0, 0.5, -0.1]
t0 = time.monotonic()
for k in range(n):
    due = t0 + k / rate
    w = due - time.monotonic()
    if w > 0:
        time.sleep(w)
    q[0] = 0.1 + 1e-4 * k
    s.sendto(json.dumps({"t": 1000.0 + k / rate, "q": q, "seq": k}).encode(), ("127.0.0.1", port))
"""


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


@pytest.mark.timeout(1200)
def test_udp_ingest_500hz(tmp_path: Path) -> None:
    duration = float(os.environ.get("LSDP_BENCH_INGEST_S", "30"))
    n = int(duration * 500)
    names = tuple(f"j{i}" for i in range(7))
    with Store(tmp_path / "s.sqlite") as store:
        hub = LiveHub(store, names, listen=("127.0.0.1", 0)).start()
        try:
            port = hub.sources[0].port
            time.sleep(0.5)
            rss0, cpu0, wall0 = _rss_mb(), time.process_time(), time.monotonic()
            proc = subprocess.Popen([sys.executable, "-c", SENDER, str(port), str(n), "500"], env=ENV)
            rss_mid = None
            while proc.poll() is None:
                time.sleep(0.5)
                if rss_mid is None and time.monotonic() - wall0 > duration / 2:
                    rss_mid = _rss_mb()
            end = time.monotonic() + 5
            while hub.status()["samples"] < n and time.monotonic() < end:
                time.sleep(0.05)
            cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
            st = hub.status()
            rss1 = _rss_mb()
        finally:
            hub.close()
    lost = n - st["samples"]
    print(f"\n[bench_live] UDP ingest 500 Hz x 7 for {duration:g} s (LSDP_BENCH_INGEST_S; the issue's figure is "
          f"600 s): sent {n}, received {st['samples']}, lost {lost}, dropped by seq {st['dropped']}; "
          f"CPU of the receiving process {100 * cpu / wall:.1f} % of one core (target <= 5 %); RSS {rss0:.0f} -> "
          f"{rss_mid or rss1:.0f} (half-way) -> {rss1:.0f} MB (not recording: nothing kept)")


def test_candidate_after_movement_end(tmp_path: Path) -> None:
    rec, where = moves_with_rests(4, n_joints=7, rate=500.0, seed=8)
    with Store(tmp_path / "s.sqlite") as store:
        hub = LiveHub(store, rec.joint_names, listen=("127.0.0.1", 0)).start()
        try:
            r = hub.start_recording("latency")
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            addr = ("127.0.0.1", hub.sources[0].port)
            ends = {b - 1: None for _, b in where}  # sample index of each movement's last sample -> send time
            seen: dict[int, float] = {}
            t0 = time.monotonic()
            for k in range(rec.n_samples):
                due = t0 + k / 500.0
                while (w := due - time.monotonic()) > 0:
                    time.sleep(min(w, 0.002))
                sock.sendto(encode_packet(rec.t[k], rec.q[k], seq=k), addr)
                if k in ends:
                    ends[k] = time.monotonic()
                if k % 5 == 0:
                    now = time.monotonic()
                    for c in r.candidates():
                        seen.setdefault(c.id, now)
            hub.stop_recording()
        finally:
            hub.close()
    ids = sorted(seen)
    lat = [seen[i] - ends[b - 1] for i, (_, b) in zip(ids, where, strict=False)]
    print(f"\n[bench_live] movement end -> candidate shown: {', '.join(f'{x * 1e3:.0f}' for x in lat)} ms over "
          f"{len(lat)} movements (target <= 1000 ms; the rule waits for the speed to settle at rest, "
          "and the window's padding is not waited for)")


@pytest.mark.timeout(1200)
def test_one_hour_recording(tmp_path: Path) -> None:
    """1.8 M samples recorded through the hub (faster than real time) with the Live panel open on a
    headless dashboard view: detection/flush per 0.5 s of samples, the panel's refresh, Stop."""
    from app.ui.live.panel import LiveUI
    from tests.ui_helpers import make_dashboard

    rec, where = moves_with_rests(8, n_joints=7, rate=500.0, seed=1)
    reps = int(np.ceil(1_800_000 / rec.n_samples))
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        names = tuple(ds.robot.joint_names)
        q = np.tile(rec.q, (reps, 1))[:1_800_000]
        t = 1000.0 + np.arange(q.shape[0]) / 500.0
        hub = LiveHub(ds.store, names, listen=None)
        ui = LiveUI(ds.app.ctx, hub)
        try:
            r = hub.start_recording("one hour")
            add_t, flush_t = [], []
            for k in range(0, q.shape[0], 2500):  # 5 s of samples per step, much faster than real time
                a = time.perf_counter()
                r.add(t[k : k + 2500], q[k : k + 2500])
                b = time.perf_counter()
                r.flush(force=True)
                c = time.perf_counter()
                add_t.append(b - a)
                flush_t.append(c - b)
                time.sleep(0.01)
            ticks = np.array(ui.tick_s)
            a = time.perf_counter()
            rec_id, n_demos = hub.stop_recording()
            stop = time.perf_counter() - a
        finally:
            ui.close()
            hub.close()
        got = ds.store.get_recording(rec_id)
    print(f"\n[bench_live] 1-hour recording (1.8 M samples x 7, Live panel open): per 5 s of samples detection "
          f"p95 {np.percentile(add_t, 95) * 1e3:.1f} ms (max {max(add_t) * 1e3:.1f}), store flush p95 "
          f"{np.percentile(flush_t, 95) * 1e3:.1f} ms (max {max(flush_t) * 1e3:.1f}); Live panel refresh (pose + "
          f"status, last {ticks.size}) p95 {np.percentile(ticks, 95) * 1e3:.1f} ms, max {ticks.max() * 1e3:.1f} ms "
          f"(target < 100 ms); Stop (store + {n_demos} demonstrations, in a background thread in the panel) "
          f"{stop:.2f} s; {got.n_samples} samples stored")


def test_mcap_import_10_minutes(tmp_path: Path) -> None:
    n = 300_000
    t = 1_700_000_000.0 + np.arange(n) / 500.0
    q = np.sin(np.outer(np.arange(n) / 500.0, np.arange(1, 8) * 0.3))
    names = [f"wam/j{i}" for i in range(1, 8)]
    a = time.perf_counter()
    path = write_joint_bag(tmp_path / "ten", t, q, names, kind="mcap")
    wrote = time.perf_counter() - a
    from app.data.formats import read_recording

    a = time.perf_counter()
    rec = read_recording(path)
    took = time.perf_counter() - a
    assert rec.n_samples == n
    np.testing.assert_allclose(rec.q, q)
    print(f"\n[bench_live] ROS 2 MCAP bag, 10 min at 500 Hz x 7 (300 000 JointState messages, "
          f"{sum(f.stat().st_size for f in path.iterdir()) / 1e6:.0f} MB): import {took:.2f} s "
          f"(target <= 5 s; writing it with rosbags took {wrote:.1f} s)")


def test_packet_to_browser_pose(tmp_path: Path) -> None:
    """UDP packet -> the robot's new pose reaching the browser (websocket frame received in Chromium).

    The status refresh is paused so that, between two packets 200 ms apart, the only message the tab
    receives is the robot's pose update; its arrival (Playwright's ``framereceived``) is timed against
    the packet's send time. An upper bound: Playwright's event dispatch adds to it.
    """
    import argparse

    from app.ui.live.panel import start_for
    from tests.ui_helpers import chromium, make_dashboard

    with make_dashboard(tmp_path / "s.sqlite", per_client=True, load_builtin=False) as ds, chromium() as ctx:
        live = start_for(ds.app, argparse.Namespace(listen="127.0.0.1:0", zmq=None, watch=None))
        try:
            frames: list[float] = []
            page = ctx.new_page()
            page.on("websocket", lambda ws: ws.on("framereceived", lambda _p: frames.append(time.monotonic())))
            page.goto(ds.url)
            page.get_by_role("tab", name="Live").wait_for(timeout=60_000)
            live.ui._status = lambda: None  # quiet: only pose updates from now on
            time.sleep(2.0)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            addr = ("127.0.0.1", live.hub.sources[0].port)
            home = np.asarray(ds.robot.home, dtype=float)
            lat = []
            for k in range(60):
                q = home + 0.3 * np.sin(0.5 * k + np.arange(home.size))
                frames.clear()
                sent = time.monotonic()
                sock.sendto(encode_packet(100.0 + 0.2 * k, q), addr)
                end = sent + 0.2
                while time.monotonic() < end:
                    page.wait_for_timeout(5)  # lets Playwright dispatch the websocket events
                after = [f for f in frames if f >= sent]
                if after:
                    lat.append(after[0] - sent)
        finally:
            live.close()
    lat_ms = np.array(lat) * 1e3
    print(f"\n[bench_live] packet -> pose update received by the browser: median {np.median(lat_ms):.0f} ms, "
          f"p95 {np.percentile(lat_ms, 95):.0f} ms over {lat_ms.size} of 60 packets (target p95 <= 100 ms; "
          f"robot update {1000 / 30:.0f} ms period + viser's ~16 ms batching)")
