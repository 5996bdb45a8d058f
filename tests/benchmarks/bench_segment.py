"""Session-scale text figures (``make bench``; ``-s`` shows them): SL reading speed, ``lsdp segment``.

- SL text dumps read at >= 50 MB/s with peak memory <= ~2x the file size (issue 11): a generated
  1-hour dump in the layout of the real serves (``../shared/data/wam-serves/robot_*.txt``: a constant
  ``%.4e`` time column, 7 joints, tab-separated), read from its path (the CLI) and from bytes (an
  upload), each in a fresh process: wall and CPU time, MB/s, peak memory (``VmHWM``, the process's
  own; ``ru_maxrss`` keeps a forking parent's across exec) above the interpreter's.
- a dump with a typo on its last line: the time and memory its error message costs (block-wise reading);
- ``lsdp segment -d 20`` on 15, 30 and 60 minutes of 500 Hz x 7 text against a plain numpy pass
  (``np.loadtxt`` + gradient + speed + ``find_peaks``) on the same file, each in its own process:
  time and peak memory, their ratio (target <= 1.5x) and the exponent of a fit time ~ N^k (target: linear).

Imports are done before the clock starts in both, so that the figures compare the work, not the imports.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tests.live_helpers import moves_with_rests

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
RATE = 500.0
MINUTES = (15, 30, 60)

CHILD = r"""
import json, sys, tempfile, time, warnings
import numpy as np, scipy.signal
from scipy.signal import find_peaks
from app.cli import main
import app.cli.segment, app.data.segment, app.data.formats
from app.data.formats import read_bytes, read_recording


def hwm():  # this process's own peak resident memory, MB
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    raise SystemExit("no VmHWM in /proc/self/status")


kind, path = sys.argv[1], sys.argv[2]
warnings.simplefilter("ignore")  # the "assumed a sample rate" note of a constant time column
base = hwm()
wall, cpu = time.perf_counter(), time.process_time()
if kind == "plain":
    arr = np.loadtxt(path)
    v = np.gradient(arr[:, 1:], 0.002, axis=0)
    s = np.sqrt(np.einsum("ij,ij->i", v, v))
    peaks, _ = find_peaks(s, height=0.5, distance=500)
    assert peaks.size >= 20
elif kind == "segment":
    out = tempfile.mkdtemp()
    assert main(["segment", path, "-d", "20", "-o", out, "--robot", "none"]) == 0
elif kind == "read":
    rec = read_recording(path)
elif kind == "typo":
    from app.data.formats import RecordingError
    try:
        read_recording(path)
        raise SystemExit("a dump with a typo was read")
    except RecordingError as exc:
        assert "is not a number" in str(exc), exc
elif kind == "upload":
    with open(path, "rb") as fh:
        rec = read_bytes("upload.txt", fh.read())
else:
    raise SystemExit(f"unknown kind {kind}")
wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
print(json.dumps({"wall": wall, "cpu": cpu, "peak_mb": hwm(), "base_mb": base}))
"""


def _uptime() -> str:
    with open("/proc/loadavg") as fh:
        return "load average " + ", ".join(fh.read().split()[:3])


@pytest.fixture(scope="module")
def dumps() -> dict[int, Path]:
    """SL dumps of 15, 30 and 60 minutes (the shorter ones are the first lines of the hour)."""
    rec, _ = moves_with_rests(10, n_joints=7, rate=RATE, seed=2)
    n = int(max(MINUTES) * 60 * RATE)
    q = np.tile(rec.q, (int(np.ceil(n / rec.n_samples)), 1))[:n]
    tmp = Path(tempfile.mkdtemp(prefix="lsdp-bench-segment-"))
    hour = tmp / f"session_{max(MINUTES)}min.txt"
    with hour.open("w") as fh:
        np.savetxt(fh, np.column_stack([np.full(n, 1.5351e9), q]), delimiter="\t", fmt="%.4e")
    paths = {max(MINUTES): hour}
    with hour.open("rb") as src:
        lines = src.readlines()
    for minutes in MINUTES[:-1]:
        p = tmp / f"session_{minutes}min.txt"
        p.write_bytes(b"".join(lines[: int(minutes * 60 * RATE)]))
        paths[minutes] = p
    del lines
    yield paths
    for p in paths.values():
        p.unlink()
    tmp.rmdir()


def _run(kind: str, path: Path, repeat: int = 2) -> dict[str, float]:
    """The fastest of ``repeat`` fresh processes (the machine is shared: the least disturbed run)."""
    best: dict[str, float] | None = None
    for _ in range(repeat):
        out = subprocess.run([sys.executable, "-c", CHILD, kind, str(path)], env=ENV, capture_output=True,
                             text=True, cwd=REPO, timeout=900)
        assert out.returncode == 0, out.stderr[-2000:]
        got = json.loads(out.stdout.strip().splitlines()[-1])
        if best is None or got["wall"] < best["wall"]:
            best = got
    assert best is not None
    return best


def _exponent(n: list[float], y: list[float]) -> float:
    return float(np.polyfit(np.log(n), np.log(y), 1)[0])


@pytest.mark.timeout(1200)
def test_sl_read_speed_and_memory(dumps: dict[int, Path]) -> None:
    path = dumps[max(MINUTES)]
    size = path.stat().st_size / 1e6
    for kind, what in (("read", "read_recording(path)"), ("upload", "read_bytes(name, data)")):
        r = _run(kind, path)
        net = r["peak_mb"] - r["base_mb"]
        print(f"\n[bench_segment] SL text {what}, {size:.0f} MB ({max(MINUTES)} min of 500 Hz x 7): "
              f"{r['wall']:.2f} s = {size / r['wall']:.0f} MB/s wall, {size / r['cpu']:.0f} MB/s CPU "
              f"(target >= 50 MB/s); peak memory {r['peak_mb']:.0f} MB, {net:.0f} MB above the interpreter's "
              f"{r['base_mb']:.0f} MB = {net / size:.2f}x the file (target <= ~2x); {_uptime()}")


@pytest.mark.timeout(900)
def test_sl_typo_on_the_last_line(dumps: dict[int, Path]) -> None:
    path = dumps[max(MINUTES)]
    data = path.read_bytes()
    cut = data.rfind(b"\n", 0, len(data) - 1) + 1
    typo = path.with_name("typo.txt")
    typo.write_bytes(data[:cut] + data[cut:].replace(b"e", b"x", 1))
    del data
    try:
        r = _run("typo", typo, repeat=1)
    finally:
        typo.unlink()
    size = path.stat().st_size / 1e6
    net = r["peak_mb"] - r["base_mb"]
    print(f"\n[bench_segment] SL text with a typo on its last line ({size:.0f} MB): error message after "
          f"{r['wall']:.2f} s (CPU {r['cpu']:.2f} s), peak {r['peak_mb']:.0f} MB, {net:.0f} MB above the interpreter "
          f"= {net / size:.2f}x the file; {_uptime()}")


@pytest.mark.timeout(1800)
def test_segment_session_against_plain_numpy(dumps: dict[int, Path]) -> None:
    rows: list[tuple[int, dict[str, float], dict[str, float]]] = []
    for minutes in MINUTES:
        plain = _run("plain", dumps[minutes])
        seg = _run("segment", dumps[minutes])
        rows.append((minutes, plain, seg))
        size = dumps[minutes].stat().st_size / 1e6
        print(f"\n[bench_segment] {minutes:>2} min ({size:.0f} MB): lsdp segment -d 20 {seg['wall']:.2f} s "
              f"(CPU {seg['cpu']:.2f} s), peak {seg['peak_mb']:.0f} MB; plain numpy pass {plain['wall']:.2f} s "
              f"(CPU {plain['cpu']:.2f} s), peak {plain['peak_mb']:.0f} MB; ratio {seg['wall'] / plain['wall']:.2f}x "
              f"time (CPU {seg['cpu'] / plain['cpu']:.2f}x), {seg['peak_mb'] / plain['peak_mb']:.2f}x memory "
              f"(target <= 1.5x); {_uptime()}")
    n = [m * 60 * RATE for m, _, _ in rows]
    k_time = _exponent(n, [s["cpu"] for _, _, s in rows])
    k_mem = _exponent(n, [s["peak_mb"] - s["base_mb"] for _, _, s in rows])
    k_plain = _exponent(n, [p["cpu"] for _, p, _ in rows])
    print(f"\n[bench_segment] lsdp segment vs length (15/30/60 min): CPU time ~ N^{k_time:.2f}, memory above the "
          f"interpreter ~ N^{k_mem:.2f} (plain numpy pass: time ~ N^{k_plain:.2f}); target linear")
