"""``lsdp serve`` as a real subprocess on a store, found by its lock file (tests and benchmarks)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def serve_command(store: Path, listen: str = "none") -> list[str]:
    """``lsdp serve`` on ``store``, a free HTTP port, live UDP input at ``listen`` (default off)."""
    return [sys.executable, "-m", "app.cli", "serve", "--store", str(store), "--port", "0", "--no-browser",
            "--listen", listen]


def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serving(store: Path, timeout_s: float = 300.0, listen: str = "none") -> Iterator[tuple[subprocess.Popen[str], int]]:
    """Start ``lsdp serve --store STORE --port 0``; yields (process, port) once its lock names the port;
    stops it with SIGINT (then SIGKILL) afterwards."""
    from app.store.lock import read_holder

    proc = subprocess.Popen(serve_command(store, listen), env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        deadline = time.monotonic() + timeout_s
        while not read_holder(store).get("port"):
            if proc.poll() is not None:
                raise RuntimeError(f"lsdp serve exited: {proc.stdout.read() if proc.stdout else ''}")
            if time.monotonic() > deadline:
                raise RuntimeError("lsdp serve did not start")
            time.sleep(0.2)
        yield proc, int(read_holder(store)["port"])
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=90)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
