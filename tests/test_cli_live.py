"""``lsdp replay``, ``lsdp list`` and bags on the command line, end to end."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np

from app.data.formats import write_npz
from app.live.hub import LiveHub
from app.store.store import Store
from test_cli import ENV, LSDP, assert_user_error, run, run_here
from tests.bag_helpers import write_joint_bag
from tests.live_helpers import moves_with_rests
from tests.test_live import wait_for


def test_replay_sends_every_sample_with_the_recordings_time(tmp_path: Path) -> None:
    rec, where = moves_with_rests(3, n_joints=4, rate=200.0, seed=2, t0=0.0)
    write_npz(tmp_path / "moves.npz", rec)
    with Store(tmp_path / "s.sqlite") as store:
        hub = LiveHub(store, rec.joint_names, listen=("127.0.0.1", 0)).start()
        try:
            hub.start_recording("replayed")
            res = run("replay", "moves.npz", "--to", f"udp://127.0.0.1:{hub.sources[0].port}", "--speed", "8",
                      cwd=tmp_path)
            assert res.returncode == 0, res.stderr
            assert f"sent {rec.n_samples} samples" in res.stdout
            wait_for(lambda: hub.status()["samples"] == rec.n_samples)
            st = hub.status()
            assert st["dropped"] == 0 and st["malformed"] == 0 and st["out_of_order"] == 0
            rec_id, n_demos = hub.stop_recording()
        finally:
            hub.close()
        got = store.get_recording(rec_id)
        np.testing.assert_array_equal(got.q, rec.q)
        np.testing.assert_allclose(got.t, rec.t, atol=1e-9)
        assert n_demos == len(where)
        # lsdp list reads the store while this process still has it open for writing
        res = run_here("list", "--store", str(tmp_path / "s.sqlite"), "--json", cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        (item,) = json.loads(res.stdout)
        assert item["id"] == rec_id and item["n_samples"] == rec.n_samples and item["rate_hz"] == 200.0
        assert item["duration_s"] == rec.n_samples / 200.0
        demos = item["demonstrations"]
        assert len(demos) == len(where)
        for d, (a, b) in zip(demos, where, strict=True):
            assert d["start"] <= a / 200.0 and d["stop"] >= b / 200.0 and set(d) == {"id", "start", "stop"}
        text = run_here("list", "--store", str(tmp_path / "s.sqlite"), cwd=tmp_path)
        assert "replayed" in text.stdout and f"{len(where)} demonstration(s)" in text.stdout


def test_replay_and_list_errors(tmp_path: Path) -> None:
    assert_user_error(run_here("replay", "x.npz", "--to", "tcp://127.0.0.1:1", cwd=tmp_path), "udp://HOST:PORT")
    assert_user_error(run_here("replay", "x.npz", "--to", "udp://127.0.0.1:notaport", cwd=tmp_path), "not a number")
    assert_user_error(run_here("replay", "missing.npz", "--to", "udp://127.0.0.1:9", cwd=tmp_path), "no such file")
    assert_user_error(run_here("list", "--store", str(tmp_path / "none.sqlite"), cwd=tmp_path), "no such store")
    (tmp_path / "junk.sqlite").write_bytes(b"not sqlite at all" * 100)
    assert_user_error(run_here("list", "--store", str(tmp_path / "junk.sqlite"), cwd=tmp_path), "junk.sqlite")


def test_a_bag_is_a_recording_file_for_segment_and_replay(tmp_path: Path) -> None:
    rec, where = moves_with_rests(3, n_joints=7, rate=500.0, seed=4, t0=1_700_000_000.0)
    wam = ["j1_base_yaw", "j2_shoulder_pitch", "j3_upper_arm_twist", "j4_elbow", "j5_wrist_yaw",
           "j6_wrist_pitch", "j7_wrist_twist"]
    bag_names = [f"wam/{n}" for n in wam]
    write_joint_bag(tmp_path / "teach", rec.t, rec.q, bag_names, kind="mcap")
    res = run_here("segment", "teach", "-d", "3", "-o", "demos", cwd=tmp_path)
    assert_user_error(res, "no message carries the joints", "--joint-map")
    jm = ",".join(f"{b}={w}" for b, w in zip(bag_names, wam, strict=True))
    res = run_here("segment", "teach", "-d", "3", "-o", "demos", "--joint-map", jm, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert len(list((tmp_path / "demos").glob("teach_*.npz"))) == 3
    # replay of a bag: the subprocess sends to a port nobody listens on; UDP does not care
    proc = subprocess.run([*LSDP, "replay", "teach", "--to", "udp://127.0.0.1:9", "--speed", "50", "--topic",
                           "/joint_states"], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"sent {rec.n_samples} samples" in proc.stdout


def test_replay_of_a_csv_with_numbered_columns_is_taken_by_position(tmp_path: Path) -> None:
    """Issue 24 item 2: a file the studio reads (header t,q1,…,qn) is not refused when replayed to it."""
    from dataclasses import replace

    from app.data.formats import write_csv

    rec, _ = moves_with_rests(1, n_joints=4, rate=200.0, seed=6, t0=0.0)
    rec = replace(rec, joint_names=("q1", "q2", "q3", "q4"))
    write_csv(tmp_path / "session.csv", rec)
    robot = ("base", "shoulder", "elbow", "wrist")
    with Store(tmp_path / "s.sqlite") as store:
        hub = LiveHub(store, robot, listen=("127.0.0.1", 0)).start()
        try:
            res = run_here("replay", "session.csv", "--to", f"udp://127.0.0.1:{hub.sources[0].port}", "--speed",
                           "20", cwd=tmp_path)
            assert res.returncode == 0, res.stderr
            wait_for(lambda: hub.status()["samples"] == rec.n_samples)
            st = hub.status()
            assert st["malformed"] == 0 and st["by_reason"]["wrong_joints"] == 0
            _, _, q_last = hub.latest_pose()
            np.testing.assert_allclose(q_last, rec.q[-1], atol=1e-9)
        finally:
            hub.close()


def test_a_second_server_whose_udp_port_is_taken_keeps_serving(tmp_path: Path) -> None:
    """Item 3: `lsdp serve` with its own --store and --port while another holds the UDP port."""
    import socket
    import urllib.request

    from tests.serve_helpers import serving

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(("127.0.0.1", 0))
        busy = other.getsockname()[1]
        with serving(tmp_path / "second.sqlite", listen=f"127.0.0.1:{busy}") as (proc, port):
            lines = []
            assert proc.stdout is not None
            while not any(line.startswith("lsdp-studio dashboard:") for line in lines):
                line = proc.stdout.readline()
                assert line, "".join(lines)  # the server went away
                lines.append(line)
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30) as page:
                assert page.status == 200
            assert proc.poll() is None
    text = "".join(lines)
    assert f"127.0.0.1:{busy}: cannot listen" in text and "--listen 127.0.0.1:PORT" in text
