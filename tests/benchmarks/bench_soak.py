"""Soak: the real server (``lsdp serve``) with five browser tabs playing, and repeated
training from the dashboard, for a while; memory and CPU of the server must stay
flat and every run must end in a terminal status.

- the server is a subprocess on a fresh store (its own built-in session);
- five headless Chromium tabs open the dashboard and press Play (loop on);
- every ``LSDP_SOAK_TRAIN_EVERY`` seconds (default 8) the first tab presses
  Train (the method and λ's of the Train tab; the runs queue in the workers);
- live capture: ``lsdp replay --loop`` streams the built-in session to the
  server's ``--listen`` UDP port all along;
- every 2 s the server's resident memory (``/proc/PID/status`` VmRSS, the
  server process alone, not its workers) and CPU (utime + stime) are sampled.

Flat means: the median RSS of the last quarter of the run is within 60 MB of
the median of the second quarter (after warm-up), and the mean CPU of the last
quarter is within 25 % of a core of the second quarter's. At the end training
stops, and every run in the store is done / failed / cancelled within 5 min.

Duration: ``LSDP_SOAK_SECONDS`` (default 120; the issue asks for 1800).
Run: ``LSDP_SOAK_SECONDS=1800 .venv/bin/python -m pytest -s -q tests/benchmarks/bench_soak.py``.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.serve_helpers import ENV, free_udp_port, serving
from tests.ui_helpers import chromium, require_chromium
SECONDS = float(os.environ.get("LSDP_SOAK_SECONDS", "120"))
TRAIN_EVERY = float(os.environ.get("LSDP_SOAK_TRAIN_EVERY", "8"))
TABS = 5


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.timeout(int(SECONDS) + 1200)
def test_soak(tmp_path: Path) -> None:
    require_chromium()
    from app.store import TERMINAL_STATUSES, Store

    store = tmp_path / "soak.sqlite"
    samples: list[tuple[float, float, float]] = []  # (t, rss MB, cpu s)
    clicks = 0
    udp = free_udp_port()
    session = tmp_path / "session.npz"
    subprocess.run([sys.executable, "-m", "app.cli", "demo-data", str(session)], env=ENV, check=True,
                   capture_output=True, timeout=300)
    with serving(store, listen=f"127.0.0.1:{udp}") as (server, port), subprocess.Popen(
        [sys.executable, "-m", "app.cli", "replay", str(session), "--to", f"udp://127.0.0.1:{udp}", "--loop",
         "--quiet"], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    ) as replay:
        url = f"http://127.0.0.1:{port}/"
        with chromium() as ctx:
            pages = []
            for _ in range(TABS):
                page = ctx.new_page()
                page.goto(url)
                page.get_by_role("button", name=re.compile(r"^(Play|Pause)$")).first.wait_for(timeout=120_000)
                pages.append(page)
            for page in pages:
                button = page.get_by_role("button", name=re.compile(r"^Play$"))
                if button.count():
                    button.first.click()
            pages[0].get_by_role("tab", name="Train").first.click()
            start = time.monotonic()
            next_train = start + 2.0
            while (now := time.monotonic()) - start < SECONDS:
                samples.append((now - start, _rss_mb(server.pid), _cpu_s(server.pid)))
                if now >= next_train:
                    pages[0].get_by_role("button", name="Train").first.click()
                    clicks += 1
                    next_train = now + TRAIN_EVERY
                pages[0].wait_for_timeout(2000)
            # stop: no more training; let the queued runs finish
            end_wait = time.monotonic() + 300
            while time.monotonic() < end_wait:
                with Store(store, read_only=True) as s:
                    runs = s.list_runs()
                if runs and all(r.status in TERMINAL_STATUSES for r in runs):
                    break
                pages[0].wait_for_timeout(2000)
        replay.terminate()
    with Store(store, read_only=True) as s:
        runs = s.list_runs()
    statuses = {st: sum(r.status == st for r in runs) for st in {r.status for r in runs}}
    q = max(1, len(samples) // 4)
    second, last = samples[q:2 * q], samples[-q:]
    rss2 = statistics.median(r for _, r, _ in second)
    rss4 = statistics.median(r for _, r, _ in last)

    def cpu(part: list[tuple[float, float, float]]) -> float:
        return (part[-1][2] - part[0][2]) / max(part[-1][0] - part[0][0], 1e-9)

    cpu2, cpu4 = cpu(second), cpu(last)
    print(f"\n[soak] {SECONDS:.0f} s, {TABS} tabs playing, Train pressed {clicks} times; runs: {statuses}")
    print(f"[soak] server RSS: start {samples[0][1]:.0f} MB, 2nd quarter {rss2:.0f} MB, last quarter {rss4:.0f} MB, "
          f"max {max(r for _, r, _ in samples):.0f} MB")
    print(f"[soak] server CPU: 2nd quarter {100 * cpu2:.0f} %, last quarter {100 * cpu4:.0f} % of one core")
    assert all(r.status in TERMINAL_STATUSES for r in runs), statuses
    assert rss4 - rss2 <= 60.0, (rss2, rss4)
    assert cpu4 - cpu2 <= 0.25, (cpu2, cpu4)
