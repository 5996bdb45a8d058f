"""Workers start with Ctrl-C ignored: a terminal's SIGINT to the process group cannot
kill a worker that is still importing (it would print a traceback); the parent stops it.
(Workers spawned later from the manager's own thread, spares and respawns, cannot be
given this: only the main thread may change a signal's disposition.)"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

from app.jobs import JobManager

pytestmark = [pytest.mark.timeout(120),
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")]


def _masks(pid: int) -> tuple[int, int]:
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

    from app.jobs.manager import _no_main_reimport

    main = sys.modules["__main__"]
    spec, path = getattr(main, "__spec__", None), vars(main).get("__file__")
    with _no_main_reimport():
        prep = mp_spawn.get_preparation_data("lsdp-worker-test")
    assert "init_main_from_name" not in prep and "init_main_from_path" not in prep
    assert getattr(main, "__spec__", None) is spec and vars(main).get("__file__") == path
