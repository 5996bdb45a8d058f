"""The adversarial corpus of issue 12: every hostile input, each in a fresh process.

For each input the child process imports the code first (the baseline), then
times the one call a user would make (a model file loaded and evaluated as an
upload is, a recording read as an upload or by the CLI, a store opened and
checked, a CLI command run) and reports its outcome — ``ok`` (a valid
result), ``refused`` (the project's own error, with a message) or
``INTERNAL`` (anything else: a bug) — with the peak resident memory of the
process (``ru_maxrss``, imports included) and the seconds to the answer.

Targets (issue 12): every input handled cleanly; peak memory of the worst
input ≤ 512 MB for any file under the upload limits; time to refuse ≤ 1 s.

Run: ``.venv/bin/python -m pytest -s -q tests/benchmarks/bench_adversarial.py``
(``LSDP_BENCH_BIG=0`` skips the three inputs that take a minute to build).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
BIG = os.environ.get("LSDP_BENCH_BIG", "1") != "0"

CHILD = textwrap.dedent(
    r"""
    import json, os, resource, sys, time, warnings
    import numpy as np
    warnings.simplefilter("ignore")
    from app.core.model.primitive import Primitive, PrimitiveError
    from app.core.evaluate.joint_limits import check_limits
    from app.data.formats import RecordingError, read_bytes, read_recording
    from app.store import Store, StoreError
    from app.store.doctor import examine
    from app.ui.export.panel import load_model
    from app.io import FileError, read_regular
    kind, path, name = sys.argv[1], sys.argv[2], sys.argv[3]

    def rss():  # VmHWM: this process's own peak (ru_maxrss keeps the forking parent's across exec)
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    base = rss()
    start = time.perf_counter()
    outcome, message = "ok", ""
    try:
        if kind == "model":          # as the dashboard's model upload does, then the limit check
            prim = load_model(name, read_regular(path, max_bytes=50_000_000))
            rep = check_limits(prim, vel_limits=10.0, acc_limits=1e3)
            message = "check " + ("PASS" if rep.ok else "FAIL: " + rep.summary().splitlines()[0])
        elif kind == "upload":       # a recording upload (bytes in memory)
            rec = read_bytes(name, read_regular(path, max_bytes=50_000_000))
            message = f"{rec.n_samples} x {rec.n_joints}"
        elif kind == "file":         # a recording read by the CLI (from the path)
            rec = read_recording(path)
            message = f"{rec.n_samples} x {rec.n_joints}"
        elif kind == "store":
            with Store(path) as s:
                s.list_recordings(); s.list_runs(); s.list_primitives()
            message = "opened"
        elif kind == "doctor":
            rep = examine(path)
            message = "healthy" if rep.healthy else "problems: " + next(
                f.message for f in rep.findings if not f.repaired and f.severity != "info")[:100]
        else:
            raise SystemExit(f"unknown kind {kind}")
    except (PrimitiveError, RecordingError, StoreError, FileError, ValueError) as exc:
        outcome, message = "refused", str(exc)
    except BaseException as exc:  # noqa: BLE001 - what the benchmark looks for
        outcome, message = "INTERNAL", f"{type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - start
    print(json.dumps({"outcome": outcome, "message": message[:160], "seconds": seconds,
                      "peak_mb": rss(), "base_mb": base}))
    """
)


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def _npz_bomb(rows: int) -> bytes:
    """A zip whose q.npy declares (rows, 7) float64 of zeros: tiny compressed, huge unpacked."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        zf.writestr("t.npy", _npy(np.linspace(0, 1, 10)))
        with zf.open("q.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (rows, 7)})
            block = bytes(8 << 20)
            left = rows * 7 * 8
            while left:
                n = min(left, len(block))
                fh.write(block[:n])
                left -= n
    return buf.getvalue()


def _models() -> dict[str, Any]:
    from app.core.baselines import DMP, RidgeRBF

    t = np.linspace(0, 1, 501)
    q = np.column_stack([0.5 * np.sin(2 * t + j) for j in range(7)])
    dmp = json.loads(DMP().fit(t, q).primitive_.to_json())
    ridge = json.loads(RidgeRBF().fit(t, q).primitive_.to_json())
    return {"dmp": dmp, "ridge": ridge}


def _mut(doc: dict, **changes: Any) -> bytes:
    out = json.loads(json.dumps(doc))
    for key, value in changes.items():
        if key.startswith("dmp_"):
            out["dmp"][key[4:]] = value
        else:
            out[key] = value
    return json.dumps(out, allow_nan=True).encode()


def _rbf(n: int, k: int, d: int = 1) -> bytes:
    method, coupling = ("clsdp", "demo") if d > 1 else ("lsdp", "joint")
    return json.dumps({
        "format": "lsdp-studio/primitive", "schema_version": 1, "basis": "squared exponential", "method": method,
        "coupling": coupling, "joint_names": [f"j{i}" for i in range(n)], "t_start": 0.0, "t_end": 1.0,
        "lambda1": 0.0, "lambda2": 0.0, "centers": [[0.5] * k] * n, "widths": [[0.01] * k] * n,
        "theta": [[0.001] * (n if d == 1 else d)] * k, "intercepts": [[0.0] * d] * n, "ranking": None,
        "metrics": {}, "demonstrations": [], "dmp": None, "notes": [],
    }).encode()


def _corpus(tmp: Path) -> list[tuple[str, str, str, bytes | None]]:
    """(label, kind, file name, content) — content None: the file is prepared specially."""
    m = _models()
    dmp, ridge = m["dmp"], m["ridge"]
    t = np.arange(500) / 500.0
    q = np.column_stack([0.3 * np.sin(2 * t + j) for j in range(7)])
    csv_ms = ("t,a,b\n" + "".join(f"{k * 2},{0.1 * k},{0.2}\n" for k in range(500))).encode()
    items: list[tuple[str, str, str, bytes | None]] = [
        # the model file (item 1, 2, 8)
        ("DMP substeps 1e9 (issue)", "model", "m.json", _mut(dmp, dmp_substeps=1e9)),
        ("DMP dt 1e-9 (issue)", "model", "m.json", _mut(dmp, dmp_dt=1e-9)),
        ("DMP tau 1e9 (issue)", "model", "m.json", _mut(dmp, dmp_tau=1e9)),
        ("DMP t_end 1e9 (issue)", "model", "m.json", _mut(dmp, t_end=1e9)),
        ("DMP dt 1e-5: within bounds, over budget", "model", "m.json", _mut(dmp, dmp_dt=1e-5)),
        ("DMP t_end 3000 s", "model", "m.json", _mut(dmp, t_end=3000.0)),
        ("DMP tau 1e-300", "model", "m.json", _mut(dmp, dmp_tau=1e-300)),
        ("DMP alpha_z 1e300", "model", "m.json", _mut(dmp, dmp_alpha_z=1e300)),
        ("RBF 1 x 70 000 centres, 1.35 MB (issue)", "model", "m.json", _rbf(1, 70_000)),
        ("RBF 7 x 6000 centres: over budget", "model", "m.json", _rbf(7, 6000)),
        ("cLSDP 7 x 300 x 1000 demos: over budget", "model", "m.json", _rbf(7, 300, 1000)),
        ("RBF 64 joints x 60 centres", "model", "m.json", _rbf(64, 60)),
        ("widths 1e-300: NaN accelerations (issue)", "model", "m.json",
         _mut(ridge, widths=[[1e-300] * len(ridge["widths"][0])] * 7)),
        ("theta 1e308: positions overflow", "model", "m.json",
         _mut(ridge, theta=[[1e308] * 7] * len(ridge["theta"]))),
        ("nested [ x 100 000 (issue)", "model", "m.json", b"[" * 100_000),
        ('nested {"a": x 50 000', "model", "m.json", b'{"a":' * 50_000),
        ("8 MB of empty arrays", "model", "m.json", b"[" + b"[]," * (8_000_000 // 3 - 2) + b"[]]"),
        ("60 MB model (size limit)", "model", "m.json", b" " * 60_000_000),
        ("integer literal of 5000 digits", "model", "m.json", _mut(ridge).replace(b'"t_end": 1.0',
                                                                                   b'"t_end": 1' + b"0" * 5000)),
        ("t_end 1e400", "model", "m.json", _mut(ridge).replace(b'"t_end": 1.0', b'"t_end": 1e400')),
        ("t_end NaN", "model", "m.json", _mut(ridge, t_end=float("nan"))),
        ("not UTF-8", "model", "m.json", b'{"format": "\xff\xfe"}'),
        ("random bytes as a model", "model", "m.json", os.urandom(4096)),
        ("a valid DMP", "model", "m.json", _mut(dmp)),
        ("a valid ridge model", "model", "m.json", _mut(ridge)),
        # recordings (items 4, 6, 7, 8)
        ("NPZ member declaring 1e12 x 7 (lying header)", "upload", "r.npz",
         _zip({"t.npy": _npy(t), "q.npy": _npy(q)[:128].replace(b"(500, 7)", b"(1000000000000, 7)")})),
        ("NPZ header lies about its size", "upload", "r.npz",
         _zip({"t.npy": _npy(t), "q.npy": _npy(q).replace(b"(500, 7)", b"(600, 7)")})),
        ("NPZ member that is not .npy", "upload", "r.npz", _zip({"t.npy": _npy(t), "q.npy": _npy(q), "x.txt": b"x"})),
        ("NPZ object array (pickle)", "upload", "r.npz",
         _zip({"t.npy": _npy(t), "q.npy": _npy(q)[:10] + _npy(q)[10:128].replace(b"<f8", b"|O ")})),
        ("NPZ of 100 000 members", "upload", "r.npz", _zip({f"m{i}.npy": b"" for i in range(100_000)})),
        ("q = 1e308 rad (issue)", "upload", "r.txt", b"0 1e308\n0.002 1\n0.004 1\n"),
        ("ms time stamps read as s (issue)", "upload", "r.csv", csv_ms),
        ("5e-298 Hz rate (issue)", "upload", "r.csv", b"t,a\n0,1\n2e297,1\n4e297,1\n"),
        ("time stamps near 1e300 (issue)", "upload", "r.txt", b"1e300 1\n2e300 1\n3e300 1\n"),
        ("time stamps near 1e-300 (issue)", "upload", "r.txt", b"1e-300 1\n2e-300 1\n3e-300 1\n"),
        ("2 samples a day apart at 100 kHz", "upload", "r.txt", b"0 1\n86400 2\n"),
        ("65 joint columns", "upload", "r.txt", ("0 " + "0.1 " * 65 + "\n0.002 " + "0.1 " * 65 + "\n").encode()),
        ("random bytes as NPZ", "upload", "r.npz", b"PK\x03\x04" + os.urandom(4096)),
        ("empty file", "upload", "r.csv", b""),
        ("a FIFO given to the CLI (issue)", "file", "fifo.txt", None),
        ("/dev/zero given to the CLI", "file", "/dev/zero", None),
        ("a valid NPZ recording", "upload", "r.npz", _zip({"t.npy": _npy(t), "q.npy": _npy(q)})),
        # the store (item 8)
        ("store with damaged pages (issue)", "store", "damaged.sqlite", None),
        ("doctor on the damaged store", "doctor", "damaged.sqlite", None),
        ("random bytes as a store", "store", "junk.sqlite", os.urandom(8192)),
        ("a text file as a store", "store", "text.sqlite", b"not a database\n" * 300),
        ("0-byte store (issue)", "store", "empty.sqlite", b""),
    ]
    if BIG:
        items += [
            ("NPZ of 2 MB unpacking to 2 GB (issue)", "upload", "bomb.npz", _npz_bomb(2_000_000_000 // 56)),
            ("50 MB SL text (the upload limit)", "upload", "big.txt", None),
            ("50 MB CSV (the upload limit)", "upload", "big.csv", None),
        ]
    return items


def _prepare(tmp: Path, name: str, content: bytes | None) -> Path:
    if name.startswith("/"):
        return Path(name)
    path = tmp / name
    if content is not None:
        path.write_bytes(content)
        return path
    if name == "fifo.txt":
        os.mkfifo(path)
    elif name == "damaged.sqlite" and not path.exists():
        import sqlite3

        from app.data.recording import Recording
        from app.store import Store

        with Store(path) as s:
            for i in range(6):
                tt = np.arange(2000) / 500.0
                s.add_recording(Recording(t=tt, q=np.full((2000, 7), 0.1 * i), joint_names=tuple("abcdefg"),
                                          sample_rate=500.0, source="bench", name=f"r{i}"))
        conn = sqlite3.connect(path)
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        page = conn.execute("PRAGMA page_size").fetchone()[0]
        conn.close()
        data = bytearray(path.read_bytes())
        data[4 * page:6 * page] = os.urandom(2 * page)
        path.write_bytes(bytes(data))
    elif name in ("big.txt", "big.csv"):
        rng = np.random.default_rng(0)
        rows = 640_000
        arr = np.column_stack([np.arange(rows) / 500.0, rng.uniform(-2, 2, (rows, 7))])
        buf = io.StringIO()
        if name.endswith(".csv"):
            buf.write("t," + ",".join(f"j{i}" for i in range(7)) + "\n")
        np.savetxt(buf, arr, fmt="%.6f", delimiter="," if name.endswith(".csv") else " ")
        path.write_bytes(buf.getvalue().encode()[:50_000_000].rsplit(b"\n", 1)[0] + b"\n")
    return path


def _run(kind: str, path: Path, name: str) -> dict[str, Any]:
    try:
        proc = subprocess.run([sys.executable, "-c", CHILD, kind, str(path), Path(name).name], env=ENV,
                              capture_output=True, text=True, timeout=600, cwd=REPO)
    except subprocess.TimeoutExpired:
        return {"outcome": "INTERNAL", "message": "hung for 600 s", "seconds": 600.0, "peak_mb": float("nan")}
    try:
        return json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return {"outcome": "INTERNAL", "message": f"exit {proc.returncode}: {proc.stderr[-160:]}",
                "seconds": float("nan"), "peak_mb": float("nan")}


@pytest.mark.timeout(3600)
def test_adversarial_corpus(tmp_path: Path) -> None:
    rows = []
    print("\noutcome    time     peak RSS (growth)   size      input: message")
    for label, kind, name, content in _corpus(tmp_path):
        path = _prepare(tmp_path, name, content)
        size = path.stat().st_size if path.is_file() else 0
        res = _run(kind, path, name)
        rows.append((label, size, res))
        grown = res["peak_mb"] - res.get("base_mb", float("nan"))
        print(f"{res['outcome']:8s} {res['seconds']:7.3f} s {res['peak_mb']:6.0f} MB (+{grown:4.0f})  "
              f"{size / 1e6:8.3f} MB  {label}: {res['message'][:110]}", flush=True)
    clean = [r for r in rows if r[2]["outcome"] != "INTERNAL"]
    refused = [r for r in rows if r[2]["outcome"] == "refused"]
    worst_mem = max(rows, key=lambda r: r[2]["peak_mb"])
    worst_refusal = max(refused, key=lambda r: r[2]["seconds"])
    print(f"\ninputs tried {len(rows)}, handled cleanly {len(clean)} ({len(refused)} refused, "
          f"{len(clean) - len(refused)} accepted)")
    print(f"peak memory of the worst input: {worst_mem[2]['peak_mb']:.0f} MB ({worst_mem[0]}; the process after "
          f"its imports (numpy, scipy, viser): {worst_mem[2].get('base_mb', float('nan')):.0f} MB)")
    grow = max(rows, key=lambda r: r[2]["peak_mb"] - r[2].get("base_mb", 0.0))
    print(f"largest growth over the imports: +{grow[2]['peak_mb'] - grow[2].get('base_mb', 0.0):.0f} MB ({grow[0]})")
    print(f"slowest refusal: {worst_refusal[2]['seconds']:.3f} s ({worst_refusal[0]})")
    assert len(clean) == len(rows), [r[0] for r in rows if r[2]["outcome"] == "INTERNAL"]
