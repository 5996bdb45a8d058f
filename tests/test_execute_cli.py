"""``lsdp run``: Ctrl-C (a real SIGINT) stops the arm (exit 130) and keeps the record; refusals exit 1."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from app.cli import main
from app.execute.server import SimRobotServer
from app.execute.sim import SimRobot
from app.execute.stream import HELLO
from app.robots import get_robot
from execute_helpers import short_primitive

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


def test_ctrl_c_stops_the_run_and_keeps_the_record(model, sim_port, tmp_path, capsys) -> None:
    """A real SIGINT to this process while ``lsdp run`` streams (in-process: no second interpreter
    to start): the jerk-limited stop, exit 130, the record with its stop rows."""
    rec = tmp_path / "run.csv"

    def interrupt_when_streaming() -> None:  # the record's temporary file grows once streaming runs
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            parts = list(tmp_path.glob(".run.csv.*.part"))
            if parts and parts[0].stat().st_size > 100_000:  # the second flush (500 rows of ~330 bytes): ~1 s in
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.01)

    killer = threading.Thread(target=interrupt_when_streaming, daemon=True)
    killer.start()
    code = main(["run", str(model), "--to", f"udp://127.0.0.1:{sim_port}", "--record", str(rec), "--no-collision"])
    killer.join(5)
    assert code == 130
    assert "stopped on request" in capsys.readouterr().out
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


def test_sim_robot_serves_until_ctrl_c(capsys) -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # a free ephemeral port for the sim-robot

    def interrupt_once_serving() -> None:  # SIGINT after the first state came back
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(0.05)
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                sock.sendto(HELLO, ("127.0.0.1", port))
                try:
                    sock.recv(65536)
                except OSError:
                    continue
                os.kill(os.getpid(), signal.SIGINT)
                return

    killer = threading.Thread(target=interrupt_once_serving, daemon=True)
    killer.start()
    assert main(["sim-robot", "--port", str(port), "--plant", "ideal"]) == 130
    killer.join(5)
    out = capsys.readouterr().out
    assert f"sim-robot wam7 (ideal) on udp://127.0.0.1:{port}" in out and "watchdog stop(s)" in out
