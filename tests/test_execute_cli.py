"""``lsdp run`` as a real process: Ctrl-C stops the arm (exit 130) and keeps the record; refusals exit 1."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.cli import main
from app.execute.server import SimRobotServer
from app.execute.sim import SimRobot
from app.robots import get_robot
from execute_helpers import short_primitive

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("model") / "m.json"
    path.write_text(short_primitive(get_robot("wam7", load_meshes=False), seconds=1.5, amp=0.3).to_json())
    return path


@pytest.fixture
def sim_port():
    srv = SimRobotServer(SimRobot(get_robot("wam7", load_meshes=False), plant="ideal"), port=0).start()
    yield srv.address[1]
    srv.close()


def test_ctrl_c_stops_the_run_and_keeps_the_record(model, sim_port, tmp_path) -> None:
    rec = tmp_path / "run.csv"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    run = subprocess.Popen([sys.executable, "-m", "app.cli", "run", str(model), "--to",
                            f"udp://127.0.0.1:{sim_port}", "--record", str(rec), "--no-collision"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        line = run.stdout.readline()
        assert "Ctrl-C stops" in line, run.stderr.read()
        time.sleep(0.4)
        run.send_signal(signal.SIGINT)
        out, errs = run.communicate(timeout=30)
    finally:
        if run.poll() is None:  # pragma: no cover
            run.kill()
    assert run.returncode == 130, errs
    assert "stopped on request" in out
    rows = rec.read_text().splitlines()
    assert rows[0].startswith("t,phase,j1_base_yaw_cmd") and rows[-1].split(",")[1] == "stop"
    assert any(r.split(",")[1] == "primitive" for r in rows[1:])


def test_refusals_exit_1_with_one_line(model, sim_port, tmp_path, capsys) -> None:
    target = f"udp://127.0.0.1:{sim_port}"
    assert main(["run", str(model), "--to", target, "--speed", "1.5"]) == 1
    assert "(0, 1]" in capsys.readouterr().err
    assert main(["run", str(model), "--to", "tcp://127.0.0.1:1"]) == 1
    assert "udp://" in capsys.readouterr().err
    assert main(["run", str(model), "--to", target, "--record", str(tmp_path / "none" / "r.csv"),
                 "--no-collision"]) == 1
    errs = capsys.readouterr().err
    assert "cannot write" in errs and "Traceback" not in errs
