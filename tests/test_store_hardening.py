"""The store under faults (issue 12): one server per store file (an OS lock naming
the holder), terminal run statuses never change, damaged / read-only / empty
files are clear errors or said, never SQLite exceptions."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest

from app.data.recording import Recording
from app.store import Store, StoreError
from app.store.base import StoreWarning
from app.store.lock import StoreLock, StoreLockedError, lock_path_for, read_holder

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def _recording(n: int = 2000, seed: int = 0) -> Recording:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 500.0
    return Recording(t=t, q=rng.normal(size=(n, 7)), joint_names=tuple(f"j{k}" for k in range(7)),
                     sample_rate=500.0, source="test", name=f"rec{seed}")


def test_a_second_lock_on_the_same_store_names_the_holder(tmp_path: Path) -> None:
    store = tmp_path / "s.sqlite"
    first = StoreLock(store).acquire()
    first.update(port=8123)
    with pytest.raises(StoreLockedError) as info:
        StoreLock(store).acquire()
    msg = str(info.value)
    assert msg.startswith(f"{store}: in use by another lsdp server (PID {os.getpid()} on host ")
    assert "port 8123" in msg and "use another --store" in msg
    assert info.value.holder["port"] == 8123
    first.release()
    with StoreLock(store) as again:
        assert again.held
    assert lock_path_for(store) == tmp_path / "s.sqlite.lock"
    assert read_holder(store) == {}  # released: the description is cleared


def test_the_lock_dies_with_its_holder_even_on_kill_9(tmp_path: Path) -> None:
    store = tmp_path / "s.sqlite"
    code = ("import sys, time\nfrom app.store.lock import StoreLock\n"
            f"lock = StoreLock({str(store)!r}).acquire(port=9999)\nprint('held', flush=True)\ntime.sleep(600)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        with pytest.raises(StoreLockedError, match=rf"PID {proc.pid} .*port 9999"):
            StoreLock(store).acquire()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    with StoreLock(store) as lock:  # the OS dropped it: a stale lock file never blocks
        assert lock.held


def test_a_second_server_on_the_same_store_refuses(tmp_path: Path) -> None:
    from serve_helpers import serve_command, serving

    store = tmp_path / "session.sqlite"
    with serving(store, timeout_s=240) as (first, port):
        second = subprocess.run(serve_command(store), env=ENV, capture_output=True, text=True, timeout=120)
        assert second.returncode == 1, second.stderr
        assert f"in use by another lsdp server (PID {first.pid}" in second.stderr
        assert f"port {port}" in second.stderr
        assert "Traceback" not in second.stderr


def test_terminal_statuses_never_change(tmp_path: Path) -> None:
    with Store(tmp_path / "s.sqlite") as s:
        done = s.create_run("lsdp", 0.1, 0.0, [], {})
        s.update_run(done, status="running")
        s.update_run(done, status="done", progress=100.0)
        for status in ("failed", "cancelled", "running", "queued"):
            with pytest.raises(StoreError, match=f"run {done} is 'done'; a finished run's status never changes"):
                s.update_run(done, status=status, error="late")
        s.update_run(done, status="done", timings={"fit": 1.0})  # the same status: fine
        s.update_run(done, history=[{"iteration": 1}])  # other fields: fine
        live = s.create_run("lsdp", 0.1, 0.0, [], {})
        s.update_run(live, status="running")
        assert s.fail_interrupted_runs() == [live]
        info = s.get_run(done)
        assert info.status == "done" and info.error is None and info.timings == {"fit": 1.0}
        assert s.get_run(live).status == "failed"
        with pytest.raises(StoreError):
            s.update_run(live, status="running")


def test_an_empty_store_file_is_initialised_and_says_so(tmp_path: Path) -> None:
    path = tmp_path / "empty.sqlite"
    path.write_bytes(b"")
    with pytest.warns(StoreWarning, match=r"empty.sqlite: the store file was empty \(0 bytes"):
        with Store(path) as s:
            assert any("0 bytes" in n for n in s.notes)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with Store(path) as s:  # no longer empty: nothing to say
            assert s.notes == []


def test_damaged_pages_are_a_store_error_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        for i in range(4):
            s.add_recording(_recording(seed=i))
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    page = conn.execute("PRAGMA page_size").fetchone()[0]
    conn.close()
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(0)
    for k in (2, 3, 4, 5):
        data[k * page:(k + 1) * page] = rng.integers(0, 256, page, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match=rf"{path}: .*damaged.*lsdp doctor"):
        with Store(path) as s:
            s.list_recordings()


@pytest.mark.parametrize("damage", ["UPDATE meta SET value = char(0) WHERE key = 'data_version'",
                                    "UPDATE meta SET value = 'seven' WHERE key = 'data_version'",
                                    "DELETE FROM meta WHERE key = 'data_version'"])
def test_a_damaged_write_counter_is_a_store_error_naming_the_file(tmp_path: Path, damage: str) -> None:
    """The store's data_version row holding a NUL byte (found by the fuzz run), text, or gone:
    a StoreError that names the file and points to lsdp doctor, not a ValueError/TypeError."""
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        s.add_recording(_recording())
    conn = sqlite3.connect(path)
    conn.execute(damage)
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match=rf"{path}: .*damaged.*data_version.*lsdp doctor"):
        with Store(path) as s:
            s.list_recordings()


def test_a_read_only_store_is_refused_without_leaving_journal_files() -> None:
    if os.getuid() != 0 and not hasattr(os, "setuid"):
        pytest.skip("needs a second user")
    base = Path(tempfile.mkdtemp(prefix="lsdp-ro-"))
    try:
        base.chmod(0o755)
        path = base / "s.sqlite"
        with Store(path) as s:
            s.add_recording(_recording())
        for extra in ("-wal", "-shm"):
            Path(str(path) + extra).unlink(missing_ok=True)
        path.chmod(0o644)  # owned by us: read-only for anyone else, and the directory too
        code = ("import sys\nfrom app.store import Store, StoreError\n"
                f"try:\n    Store({str(path)!r})\nexcept StoreError as e:\n    print(e); sys.exit(3)\n")

        def as_nobody() -> None:
            if os.getuid() == 0:
                os.setgid(65534)
                os.setuid(65534)

        if os.getuid() != 0:
            path.chmod(0o444)
            base.chmod(0o555)
        try:
            proc = subprocess.run([sys.executable, "-c", code], env={**ENV, "HOME": str(base)},
                                  capture_output=True, text=True, timeout=120, preexec_fn=as_nobody, cwd=str(base))
        except PermissionError as exc:
            pytest.skip(f"the unprivileged user cannot run this Python: {exc}")
        if "ModuleNotFoundError" in proc.stderr or "Permission denied" in proc.stderr:
            pytest.skip(f"the unprivileged user cannot run the project here: {proc.stderr[-200:]}")
        assert proc.returncode == 3, proc.stderr
        assert str(path) in proc.stdout and "read-only" in proc.stdout
        assert sorted(p.name for p in base.iterdir()) == ["s.sqlite"]  # no -wal, no -shm
    finally:
        base.chmod(0o755)
        for p in base.iterdir():
            p.unlink()
        base.rmdir()
