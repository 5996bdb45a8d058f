"""A worker that cannot start fails the waiting run with the reason instead of
wedging the JobManager's loop; a script without a ``__main__`` guard is fine
(workers do not re-run the parent's main module)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(120)


def test_workers_that_cannot_start_fail_the_run_with_the_reason(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[1]
    script = tmp_path / "no_guard.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(repo)!r})
        from app.jobs import JobManager
        from app.store import Store
        from tests.test_jobs import _recording

        path = {str(tmp_path / "s.sqlite")!r}
        with Store(path) as s:
            demo = s.add_demonstrations(s.add_recording(_recording()), [(0, 100)])[0]
        # no `if __name__ == "__main__":` guard: workers do not re-run this script
        with JobManager(path, spare_workers=0, warm_up=False) as m:
            run = m.wait(m.train("ridge", 0.0, 1e-6, [demo], {{}}), 60)
            print("STATUS", run.status, "|", run.error, flush=True)
        # an interpreter that cannot start (a broken PYTHONHOME): every worker dies while starting
        import os
        os.environ["PYTHONHOME"] = {str(tmp_path / "no-such-python-home")!r}
        with JobManager(path, spare_workers=0, warm_up=False) as m:
            run = m.wait(m.train("ridge", 0.0, 1e-6, [demo], {{}}), 60)
            print("STATUS", run.status, "|", run.error, flush=True)
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=100, cwd=tmp_path)
    status = [line for line in out.stdout.splitlines() if line.startswith("STATUS")]
    assert status, (out.stdout[-2000:], out.stderr[-3000:])
    assert len(status) == 2 and status[0].startswith("STATUS done"), status
    assert status[-1].startswith("STATUS failed | no worker process could start"), status
    assert "while starting" in status[-1]
    assert "job manager loop error" not in out.stderr, out.stderr[-3000:]
