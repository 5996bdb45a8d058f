"""Soak: the real server (``lsdp serve``) recording a live stream for a long while, with tabs playing,
training every minute, sender restarts and one ``kill -9`` mid-recording (issue 24, item 14).

- the server is a subprocess on a fresh store; a sender thread streams the
  built-in session at 500 Hz × 7 joints over UDP (one sample a packet, with
  ``seq``), looping, like ``lsdp replay --loop``;
- every ``LSDP_SOAK_RESTART_EVERY`` s (default 300) the sender restarts: new
  socket (a new sender address), clock and ``seq`` from the start again, after
  a 1 s pause (a new stream: the recording so far is stored, the rest goes on
  in a new part);
- headless Chromium: one tab on the Live tab presses Record and follows the
  live pose (its state line reports the pose latency p95), ``LSDP_SOAK_TABS``
  (default 2) more tabs play the built-in primitive in a loop, and the first
  of them presses Train every ``LSDP_SOAK_TRAIN_EVERY`` s (default 60);
- at half time the server is killed with SIGKILL while recording; the sender
  pauses (what it would send meanwhile reaches no server and is not counted),
  the server is started again on the same store (it recovers the interrupted
  recording), the tabs are opened again, Record is pressed, the sender goes on;
- every 5 s the server's resident memory (VmRSS of the server process alone)
  and CPU (utime + stime) are sampled, and the Live tab's pose latency p95 is
  read.

At the end Stop recording is pressed and the runs are left to finish. Reported:
samples sent while a recording was on vs stored (lost: only the kill's last
flush period, ≤ 0.5 s = 250 samples, is allowed), RSS and CPU over time per
minute, the RSS slope (MB/min) of each server's life after a minute of
warm-up, pose latency p95. Asserted: the loss bound, every run terminal, RSS
slope ≤ 1.5 MB/min (the issue measured 5 MB/min before) and CPU flat (the last
quarter within 25 % of a core of the second).

Duration: ``LSDP_SOAK_SECONDS`` (default 1800, the issue's 30 minutes).
Run: ``LSDP_SOAK_SECONDS=1800 .venv/bin/python -m pytest -s -q tests/benchmarks/bench_soak.py``.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import statistics
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.serve_helpers import ENV, free_udp_port, serve_command
from tests.ui_helpers import chromium, require_chromium

SECONDS = float(os.environ.get("LSDP_SOAK_SECONDS", "1800"))
RESTART_EVERY = float(os.environ.get("LSDP_SOAK_RESTART_EVERY", "300"))
TRAIN_EVERY = float(os.environ.get("LSDP_SOAK_TRAIN_EVERY", "60"))
TABS = int(os.environ.get("LSDP_SOAK_TABS", "2"))
SAMPLE_EVERY = 5.0
#: a small window: three tabs render the 3D scene in software (SwiftShader) all along
VIEWPORT = (900, 700)
RATE = 500.0


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Sender(threading.Thread):
    """The robot: the session at 500 Hz over UDP, looping; restarts and pauses on request.

    ``sent`` counts the samples sent while not paused.
    """

    def __init__(self, port: int, q: np.ndarray) -> None:
        super().__init__(name="soak-sender", daemon=True)
        self.port, self.q = port, q
        self.sent = 0
        self.restarts = 0
        self.running = threading.Event()  # cleared: paused
        self.stop = threading.Event()
        self._restart = threading.Event()

    def restart(self) -> None:
        self._restart.set()

    def run(self) -> None:
        from app.live.packets import encode_packet

        n = self.q.shape[0]
        while not self.stop.is_set():
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            k, start = 0, time.monotonic()
            while not (self.stop.is_set() or self._restart.is_set()):
                if not self.running.is_set():
                    self.running.wait(0.1)
                    start = time.monotonic() - k / RATE
                    continue
                due = start + k / RATE
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                sock.sendto(encode_packet(k / RATE, self.q[k % n], seq=k), ("127.0.0.1", self.port))
                self.sent += 1
                k += 1
            sock.close()
            if self._restart.is_set():
                self._restart.clear()
                self.restarts += 1
                time.sleep(1.0)  # a bridge takes a moment to come back


class Server:
    """``lsdp serve`` on a store, started again after a kill."""

    def __init__(self, store: Path, udp: int) -> None:
        self.store, self.udp = store, udp
        self.proc: subprocess.Popen[str] | None = None
        self.port = 0

    def start(self) -> None:
        from app.store.lock import read_holder

        self.proc = subprocess.Popen(serve_command(self.store, f"127.0.0.1:{self.udp}"), env=ENV,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)
        deadline = time.monotonic() + 300
        while True:
            holder = read_holder(self.store)
            if holder.get("port") and holder.get("pid") == self.proc.pid:
                break
            assert self.proc.poll() is None, "lsdp serve exited"
            assert time.monotonic() < deadline, "lsdp serve did not start"
            time.sleep(0.2)
        self.port = int(holder["port"])

    def kill9(self) -> None:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _open_tabs(ctx: Any, url: str) -> tuple[Any, list[Any]]:
    """The Live tab (recording, following the pose) and ``TABS`` tabs playing in a loop."""
    from tests.ui_helpers import open_page

    live = open_page(ctx, url, timeout_s=180)
    live.get_by_role("tab", name="Live").first.click(timeout=120_000)
    players = []
    for _ in range(TABS):
        page = open_page(ctx, url, timeout_s=180)
        players.append(page)
    for page in players:
        page.bring_to_front()  # a background tab gets no animation frames: clicks would wait for them
        button = page.get_by_role("button", name=re.compile(r"^Play$"))
        if button.count():
            button.first.click(timeout=120_000)
    live.bring_to_front()
    return live, players


def _press_train(page: Any) -> bool:
    """Press Train in ``page`` (its Train tab first); False when that did not work (reported)."""
    from playwright.sync_api import Error as PlaywrightError

    try:
        page.bring_to_front()
        # force: two tabs animate the scene in software all along, and on a loaded machine the "stable"
        # check (the same box over two animation frames) can take longer than any timeout
        page.get_by_role("tab", name="Train").first.click(timeout=60_000, force=True)
        page.get_by_role("button", name="Train", exact=True).filter(visible=True).first.click(timeout=60_000,
                                                                                              force=True)
        return True
    except PlaywrightError as exc:
        print(f"[soak] Train not pressed: {' '.join(str(exc).split())[:300]}")
        return False


def _record(live: Any) -> None:
    live.get_by_text(re.compile(r"receiving|listening|refusing|silent")).first.wait_for(timeout=120_000)
    live.bring_to_front()
    live.get_by_role("button", name="Record", exact=True).click(timeout=120_000)
    live.get_by_text("● recording").first.wait_for(timeout=60_000)


@pytest.mark.timeout(int(SECONDS) + 1800)
def test_soak(tmp_path: Path) -> None:
    require_chromium()
    from app.data.synthetic import teach_in_session
    from app.store import TERMINAL_STATUSES, Store
    from app.store import live as store_live

    store_path = tmp_path / "soak.sqlite"
    udp = free_udp_port()
    server = Server(store_path, udp)
    sender = Sender(udp, teach_in_session(0).q)
    samples: list[tuple[float, int, float, float]] = []  # (t, server pid, rss MB, cpu s)
    latencies: list[float] = []
    clicks = kills = missed = 0
    paused = 0.0
    sampling = threading.Event()
    t_start = time.monotonic()

    def sample_server() -> None:  # every SAMPLE_EVERY s, whatever the browser is doing
        while not sampling.wait(SAMPLE_EVERY):
            proc = server.proc
            if proc is None or proc.poll() is not None:
                continue
            try:
                samples.append((time.monotonic() - t_start, proc.pid, _rss_mb(proc.pid), _cpu_s(proc.pid)))
            except (OSError, IndexError, ValueError):  # the server was just killed
                pass

    sampler = threading.Thread(target=sample_server, name="soak-sampler", daemon=True)
    server.start()
    sender.start()
    try:
        with chromium(viewport=VIEWPORT) as ctx:
            live, players = _open_tabs(ctx, f"http://127.0.0.1:{server.port}/")
            _record(live)
            sender.running.set()  # only what is sent while recording is counted
            sampler.start()
            start = time.monotonic()
            next_train, next_restart, next_sample = start + 5.0, start + RESTART_EVERY, start
            kill_at = start + SECONDS / 2
            while (now := time.monotonic()) - start - paused < SECONDS:
                if now >= next_sample:
                    text = live.locator("body").inner_text()
                    m = re.search(r"pose latency p95 (\d+) ms", text)
                    if m:
                        latencies.append(float(m.group(1)))
                    next_sample = now + SAMPLE_EVERY
                if players and now >= next_train:
                    if _press_train(players[0]):
                        clicks += 1
                    else:
                        missed += 1
                    live.bring_to_front()
                    next_train = now + TRAIN_EVERY
                if now >= next_restart:
                    sender.restart()
                    next_restart = now + RESTART_EVERY
                if kills == 0 and now >= kill_at:
                    sender.running.clear()  # what is sent while no server runs is not counted
                    server.kill9()  # mid-recording: loses what was not flushed (≤ 0.5 s)
                    kills += 1
                    for page in (live, *players):
                        page.close()
                    server.start()
                    live, players = _open_tabs(ctx, f"http://127.0.0.1:{server.port}/")
                    _record(live)
                    sender.running.set()
                    paused += time.monotonic() - now  # the restart does not count as soak time
                    next_restart += time.monotonic() - now
                live.wait_for_timeout(500)
            sender.running.clear()
            time.sleep(1.0)  # the last samples reach the recording
            live.get_by_role("button", name="Stop recording", exact=True).click()
            deadline = time.monotonic() + 600
            while time.monotonic() < deadline:
                with Store(store_path, read_only=True) as s:
                    runs = s.list_runs()
                    left = store_live.pending(s)
                if not left and all(r.status in TERMINAL_STATUSES for r in runs):
                    break
                live.wait_for_timeout(2000)
    finally:
        sender.stop.set()
        sampling.set()
        server.stop()
    with Store(store_path, read_only=True) as s:
        runs = s.list_runs()
        recs = [s.get_recording(r.id) for r in s.list_recordings()]
    live_recs = [r for r in recs if r.source == "live"]
    stored = sum(r.n_samples for r in live_recs)
    sent = sender.sent
    lost = sent - stored
    statuses = {st: sum(r.status == st for r in runs) for st in {r.status for r in runs}}

    print(f"\n[soak] {SECONDS:.0f} s; sender restarts {sender.restarts}; kill -9 {kills}; {TABS} tabs playing, "
          f"Train pressed {clicks} times (not pressable {missed}); runs: {statuses}")
    print(f"[soak] samples sent while recording {sent}, stored {stored} in {len(live_recs)} recordings, "
          f"lost {lost} ({lost / RATE:.2f} s)")
    print("[soak]  minute | server | RSS MB | CPU % of a core")
    by_minute: dict[int, list[tuple[float, int, float, float]]] = {}
    for row in samples:
        by_minute.setdefault(int(row[0] // 60), []).append(row)
    for minute, rows in sorted(by_minute.items()):
        same = [r for r in rows if r[1] == rows[-1][1]]
        cpu = (same[-1][3] - same[0][3]) / max(same[-1][0] - same[0][0], 1e-9) if len(same) > 1 else float("nan")
        print(f"[soak]  {minute:6d} | {rows[-1][1]:6d} | {statistics.median(r[2] for r in rows):6.0f} | "
              f"{100 * cpu:5.0f}")
    slopes = []
    for pid in dict.fromkeys(r[1] for r in samples):
        life = [r for r in samples if r[1] == pid]
        warm = [r for r in life if r[0] - life[0][0] >= 60.0]
        if len(warm) >= 4:
            ts, rss = np.array([r[0] for r in warm]), np.array([r[2] for r in warm])
            slopes.append(float(np.polyfit(ts / 60.0, rss, 1)[0]))
    print(f"[soak] RSS slope after warm-up, per server life: {', '.join(f'{x:+.2f}' for x in slopes)} MB/min")
    if latencies:
        print(f"[soak] pose latency p95 (Live tab, arrival to pose sent): median {statistics.median(latencies):.0f} "
              f"ms, worst {max(latencies):.0f} ms over {len(latencies)} readings")
    q = max(1, len(samples) // 4)
    second, last = samples[q:2 * q], samples[-q:]

    def cpu_of(part: list[tuple[float, int, float, float]]) -> float:
        same = [r for r in part if r[1] == part[-1][1]]
        return (same[-1][3] - same[0][3]) / max(same[-1][0] - same[0][0], 1e-9) if len(same) > 1 else 0.0

    assert all(r.status in TERMINAL_STATUSES for r in runs), statuses
    assert 0 <= lost <= 0.5 * RATE * kills + 10, (sent, stored)
    assert all(x <= 1.5 for x in slopes), slopes
    assert cpu_of(last) - cpu_of(second) <= 0.25
