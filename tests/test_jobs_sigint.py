"""Workers start with Ctrl-C held off: a terminal's SIGINT to the process group cannot
kill a worker that is still importing (it would print a traceback); the parent stops it.
From the main thread the child starts with SIGINT ignored; spares and respawns, started
from the manager's own thread (which may not change a disposition), start with SIGINT
blocked (the spawning thread's mask, inherited across exec) until worker_main ignores it."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from app.jobs import JobManager

pytestmark = [pytest.mark.timeout(120),
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")]


def _masks(pid: int | str) -> tuple[int, int]:
    """(SigBlk, SigIgn) of /proc/<pid>/status (``pid`` may be ``"self/task/<tid>"``)."""
    fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                  if ":" in line)
    return int(fields["SigBlk"].strip(), 16), int(fields["SigIgn"].strip(), 16)


def test_workers_start_with_sigint_ignored_and_the_parent_keeps_its_handler(tmp_path: Path) -> None:
    before = signal.getsignal(signal.SIGINT)
    jm = JobManager(tmp_path / "s.sqlite", n_workers=1, spare_workers=0, warm_up=False)
    try:
        bit = 1 << (signal.SIGINT - 1)
        pids = [w.pid for w in jm._workers if w is not None]
        assert pids
        for pid in pids:  # from the first moment, before worker_main runs
            _, ign = _masks(pid)
            assert ign & bit, f"worker {pid} can be interrupted while it starts"
        assert jm.wait_ready(60)
        assert signal.getsignal(signal.SIGINT) is before   # the parent's Ctrl-C handling is unchanged
    finally:
        jm.shutdown()


def test_a_worker_does_not_re_run_the_parents_main_module() -> None:
    """The spawn's preparation names no main module to re-import, and __main__ is restored."""
    import multiprocessing.spawn as mp_spawn

    from app.jobs.spawn import _no_main_reimport

    main = sys.modules["__main__"]
    spec, path = getattr(main, "__spec__", None), vars(main).get("__file__")
    with _no_main_reimport():
        prep = mp_spawn.get_preparation_data("lsdp-worker-test")
    assert "init_main_from_name" not in prep and "init_main_from_path" not in prep
    assert getattr(main, "__spec__", None) is spec and vars(main).get("__file__") == path


def test_a_worker_respawned_from_the_managers_thread_starts_with_sigint_blocked(tmp_path: Path) -> None:
    before = signal.getsignal(signal.SIGINT)
    main_mask = signal.pthread_sigmask(signal.SIG_BLOCK, set())
    jm = JobManager(tmp_path / "s.sqlite", n_workers=1, spare_workers=0, warm_up=False)
    try:
        bit = 1 << (signal.SIGINT - 1)
        assert jm.wait_ready(60)
        old = jm.worker_pids[0]
        first_blk, _ = _masks(old)
        assert not first_blk & bit  # spawned from the main thread: ignored, not blocked
        os.kill(old, signal.SIGKILL)  # the manager's thread starts the next one
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not jm.worker_pids or jm.worker_pids[0] == old):
            time.sleep(0.01)
        new = jm.worker_pids[0]
        assert new != old
        blk, _ = _masks(new)
        assert blk & bit, f"respawned worker {new} can be interrupted while it starts"
        assert jm.wait_ready(60)  # and it works: blocked and then ignored by worker_main
        _, ign = _masks(new)
        assert ign & bit
        assert signal.getsignal(signal.SIGINT) is before
        assert signal.pthread_sigmask(signal.SIG_BLOCK, set()) == main_mask  # this thread's mask unchanged
        supervisor = next(t for t in threading.enumerate() if t.name == "lsdp-jobs")
        assert not _masks(f"self/task/{supervisor.native_id}")[0] & bit  # the manager's thread unblocked again
    finally:
        jm.shutdown()
