"""The dashboard with a real viser server on a free port and a temporary store."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.ui_helpers import make_dashboard, wait_for

REPO = Path(__file__).resolve().parents[1]


def csv_bytes(t: np.ndarray, q: np.ndarray, names: tuple[str, ...]) -> bytes:
    buf = io.StringIO()
    buf.write(",".join(("t", *names)) + "\n")
    np.savetxt(buf, np.column_stack([t, q]), delimiter=",", fmt="%.8g")
    return buf.getvalue().encode()


def one_serve(robot, seconds: float = 1.0, rate: float = 500.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(seconds * rate)) / rate
    s = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])
    q = robot.home[None, :] + np.outer(s, np.linspace(0.3, -0.3, robot.n_joints))
    return t, q


def ridge_primitive(t: np.ndarray, q: np.ndarray, names: tuple[str, ...]):
    from app.core.baselines import RidgeRBF

    model = RidgeRBF(n_features=10).fit(t, q)
    prim = model.primitive_
    if tuple(prim.joint_names) != tuple(names):
        from dataclasses import replace

        prim = replace(prim, joint_names=tuple(names))
    return prim


def test_first_start_loads_builtin_session(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        recs = ds.store.list_recordings()
        assert len(recs) == 1 and recs[0].n_demonstrations >= 1
        dash = ds.dash
        assert dash.selected_recording_id() == recs[0].id
        demo_ids = [d.id for d in ds.store.list_demonstrations(recs[0].id)]
        assert dash.current_demo_id() == demo_ids[0]
        assert dash.selected_demo_ids() == sorted(demo_ids)
        clip = dash._clip
        assert clip.q.shape[1] == ds.robot.n_joints and clip.path is not None
        assert dash.time_slider.max == pytest.approx(round(clip.duration, 2))
    # A second start does not add it again.
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        assert len(ds.store.list_recordings()) == 1


def test_playback_play_pause_seek_step(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        dash, player = ds.dash, ds.dash.player
        player.loop = False
        dash.speed.value = 0.5  # server-side set runs the same callback
        assert wait_for(lambda: player.speed == 0.5)
        player.play()  # (at 0.5x the clip lasts 2 s: a loaded machine cannot finish it before the next line)
        assert dash.play_button.label == "Pause"
        assert wait_for(lambda: dash.time_slider.value > 0.1, 5)
        # no loop: it stops at the end and the button reads Play again
        assert wait_for(lambda: not player.playing, 5)
        assert wait_for(lambda: dash.play_button.label == "Play", 2)
        assert player.time == pytest.approx(player.duration)
        player.seek(0.5)
        player.step(1)
        assert player.time == pytest.approx(0.5 + 1 / player.rate_hz)
        assert wait_for(lambda: dash.time_slider.value == round(player.time, 2), 3)
        frames = player.frames
        player.loop = True  # keeps drawing frames however slow the machine is
        player.play()
        assert wait_for(lambda: player.frames > frames + 5, 5)
        player.pause()
        assert player.alive


def test_good_upload_adds_recording_and_selects_it(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        t, q = one_serve(ds.robot)
        rid = ds.dash.recordings.handle_upload("serve.csv", csv_bytes(t, q, ds.robot.joint_names))
        assert rid is not None
        info = {r.id: r for r in ds.store.list_recordings()}[rid]
        assert info.n_samples == t.size and info.n_demonstrations == 1
        assert ds.dash.selected_recording_id() == rid
        assert ds.dash.current_demo_id() is not None
        assert np.allclose(ds.dash._clip.q, q, atol=1e-6)
        assert any(label.startswith(f"{rid}:") for label in ds.dash.recordings.recording.options)


def bumps(robot, amplitudes: tuple[float, ...], rate: float = 200.0, rest: float = 2.0,
          joints: tuple[int, ...] = (4, 5, 6)) -> tuple[np.ndarray, np.ndarray]:
    """Out-and-back moves (sin² bumps, 0.8 s each, one per amplitude [rad]) of a few
    wrist joints, ``rest`` seconds apart, at ``rate`` Hz: not a serve."""
    dur = 0.8
    n_move, n_rest = int(dur * rate), int(rest * rate)
    shape = np.sin(np.pi * np.arange(n_move) / n_move) ** 2
    profile = np.concatenate([np.zeros(n_rest)] + [np.concatenate([a * shape, np.zeros(n_rest)]) for a in amplitudes])
    q = np.repeat(robot.home[None, :], profile.size, axis=0)
    q[:, list(joints)] += profile[:, None] * np.linspace(1.0, -0.6, len(joints))
    return np.arange(profile.size) / rate, q


def test_each_recording_gets_its_own_segmentation_count(tmp_path: Path) -> None:
    """Defect 4: d is the shown recording's own (its stored demonstrations, else the
    movements found in it), never the one viewed before."""
    from app.data.recording import Recording

    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        panel, dash = ds.dash.recordings, ds.dash
        builtin = dash.selected_recording_id()
        assert int(panel.seg_d.value) == len(ds.store.list_demonstrations(builtin))
        t, q = one_serve(ds.robot)
        single = panel.handle_upload("serve.csv", csv_bytes(t, q, ds.robot.joint_names))
        assert int(panel.seg_d.value) == 1  # stored as one demonstration
        t, q = bumps(ds.robot, (0.5, 0.3, 0.45, 0.25))
        four = panel.handle_upload("four bumps.csv", csv_bytes(t, q, ds.robot.joint_names))
        assert int(panel.seg_d.value) == 4 and panel._preview is not None and len(panel._preview[1]) == 4
        starts = [a / 200.0 for a, _ in panel._preview[1]]
        assert np.allclose(np.diff(starts), 2.8, atol=0.05)  # one window per bump
        dash.select(single, None, first_demo=True)
        assert int(panel.seg_d.value) == 1
        # stored elsewhere, no demonstrations yet: detected when it is first shown
        t, q = bumps(ds.robot, (0.4, 0.6), rate=500.0, rest=1.5, joints=(0, 1))
        other = ds.store.add_recording(Recording(t=t, q=q, joint_names=ds.robot.joint_names, sample_rate=500.0,
                                                 name="two bumps"))
        dash.select(other, None)
        assert int(panel.seg_d.value) == 2 and len(panel.preview()) == 2
        dash.select(four, None, first_demo=True)
        assert int(panel.seg_d.value) == 4


BAD_FILES = {
    "empty": ("empty.csv", b""),
    "one sample": ("one.csv", b"t,a,b,c,d,e,f,g\n0,1,2,3,4,5,6,7\n"),
    "text": ("notes.csv", b"t,a,b,c,d,e,f,g\nhello,world,this,is,not,numbers,at,all\n0.1,1,2,3,4,5,6,7\n"),
    "nan": ("nan.csv", b"t,a,b,c,d,e,f,g\n0,1,2,3,4,5,6,7\n0.002,1,nan,3,4,5,6,7\n0.004,1,2,3,4,5,6,7\n"),
    "ragged": ("ragged.txt", b"0 1 2 3 4 5 6 7\n0.002 1 2 3\n0.004 1 2 3 4 5 6 7\n"),
    "wrong joints": ("three.csv", b"t,a,b,c\n0,1,2,3\n0.002,1,2,3\n0.004,1,2,3\n"),
    "binary": ("blob.npz", os.urandom(4096)),
}


def test_bad_uploads_are_refused_and_change_nothing(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        dash = ds.dash
        before = [(r.id, r.name, r.n_demonstrations) for r in ds.store.list_recordings()]
        version = ds.store.data_version
        selection = (dash.selected_recording_id(), dash.current_demo_id())
        huge = b"0" * (dash.upload_limit_bytes + 1)
        for kind, (name, content) in {**BAD_FILES, "huge": ("huge.csv", huge)}.items():
            n_msgs = len(dash.messages)
            assert dash.recordings.handle_upload(name, content) is None, kind
            title, body, color = dash.messages[-1]
            assert len(dash.messages) == n_msgs + 1, kind
            assert title == "Upload refused" and color == "red", kind
            assert name in body, (kind, body)
            if kind == "huge":
                assert "50 MB" in body and "limit" in body
        assert [(r.id, r.name, r.n_demonstrations) for r in ds.store.list_recordings()] == before
        assert ds.store.data_version == version
        assert (dash.selected_recording_id(), dash.current_demo_id()) == selection


def test_upload_limit_is_configurable(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", upload_limit_mb=0.01) as ds:
        t, q = one_serve(ds.robot)
        content = csv_bytes(t, q, ds.robot.joint_names)
        assert len(content) > 10_000
        assert ds.dash.recordings.handle_upload("serve.csv", content) is None
        assert "upload limit of 10 kB" in ds.dash.messages[-1][1]


def test_segmentation_preview_accept_rename_delete(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        dash, panel = ds.dash, ds.dash.recordings
        rid = dash.selected_recording_id()
        windows = panel.preview(d=3, window=0.8)
        assert len(windows) == 3
        assert all(b - a == 400 for a, b in windows)
        # nothing stored until Accept
        assert len(ds.store.list_demonstrations(rid)) == 8
        ids = panel.accept()
        assert [(d.start, d.stop) for d in ds.store.list_demonstrations(rid)] == windows
        assert dash.current_demo_id() == ids[0]
        with pytest.raises(ValueError, match="no segmentation preview"):
            panel.accept()
        with pytest.raises(ValueError):
            panel.preview(d=500)
        panel.rename("Monday session")
        assert ds.store.list_recordings()[0].name == "Monday session"
        with pytest.raises(ValueError, match="empty"):
            panel.rename("   ")
        # a second recording, then delete the first: selection moves on
        t, q = one_serve(ds.robot)
        rid2 = panel.handle_upload("b.csv", csv_bytes(t, q, ds.robot.joint_names))
        dash.select(rid, None, first_demo=True)
        panel.delete(rid)
        assert [r.id for r in ds.store.list_recordings()] == [rid2]
        assert ds.store.list_demonstrations(rid) == []
        assert dash.selected_recording_id() == rid2


def test_store_survives_restart_and_ghost_shows_stored_primitive(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with make_dashboard(path) as ds:
        t, q = one_serve(ds.robot)
        rid = ds.dash.recordings.handle_upload("serve.csv", csv_bytes(t, q, ds.robot.joint_names))
        ds.dash.recordings.rename("my serve")
        demo_id = ds.dash.current_demo_id()
        demo = ds.store.get_demonstration(demo_id)
        prim = ridge_primitive(demo.t, demo.q, ds.robot.joint_names)
        run_id = ds.store.create_run("ridge", 0.0, 1e-4, [demo_id], {})
        ds.store.save_primitive(run_id, prim)
        ds.store.update_run(run_id, status="done", progress=100.0)
        # the player thread notices the store change and shows the ghost
        assert wait_for(lambda: ds.dash._clip.q_ghost is not None, 5)
        assert ds.dash.scene.ghost.frame.visible
        before = {
            "recordings": [(r.id, r.name, r.n_samples) for r in ds.store.list_recordings()],
            "demos": [(d.id, d.recording_id, d.start, d.stop) for d in ds.store.list_demonstrations()],
            "runs": [(r.id, r.status, r.demo_ids) for r in ds.store.list_runs()],
        }
        q_before = ds.store.get_recording(rid).q
    with make_dashboard(path) as ds:
        after = {
            "recordings": [(r.id, r.name, r.n_samples) for r in ds.store.list_recordings()],
            "demos": [(d.id, d.recording_id, d.start, d.stop) for d in ds.store.list_demonstrations()],
            "runs": [(r.id, r.status, r.demo_ids) for r in ds.store.list_runs()],
        }
        assert after == before
        assert np.array_equal(ds.store.get_recording(rid).q, q_before)
        assert ds.store.primitive_for_run(run_id) == prim
        ds.dash.select(rid, demo_id)
        clip = ds.dash._clip
        assert clip.q_ghost is not None and clip.ghost_path is not None
        assert np.allclose(clip.q_ghost, prim.evaluate(clip.t), atol=1e-9)


def test_show_primitive_and_basis_contract(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        dash = ds.dash
        seen: list[int | None] = []
        dash.on_selection(lambda: seen.append(dash.current_demo_id()))
        demo = ds.store.get_demonstration(dash.current_demo_id())
        prim = ridge_primitive(demo.t, demo.q, ds.robot.joint_names)
        dash.show_primitive(prim)
        assert dash._clip.q_ghost is not None and ds.dash.scene.ghost.frame.visible
        dash.show_basis([(demo.t, np.exp(-((demo.t - 0.5) ** 2) / 0.01))])
        assert np.isfinite(dash.plots._basis).any()
        dash.show_basis(None)
        assert not np.isfinite(dash.plots._basis).any()
        dash.show_primitive(None)
        assert dash._clip.q_ghost is None and not dash.scene.ghost.frame.visible
        other = ds.store.list_demonstrations(dash.selected_recording_id())[1].id
        dash.select(dash.selected_recording_id(), other)
        assert seen == [other]
        assert isinstance(dash.playback_time(), float)
        dash.notify("hello", "world")
        assert dash.messages[-1] == ("hello", "world", "blue")
        tab = dash.add_tab("Extra")
        with tab:
            ds.server.gui.add_markdown("extra")


def test_second_store_writer_is_seen_by_the_dashboard(tmp_path: Path) -> None:
    from app.store import Store

    path = tmp_path / "s.sqlite"
    with make_dashboard(path) as ds:
        other = Store(path)  # another process/tab writing to the same store
        t, q = one_serve(ds.robot)
        from app.data.recording import Recording

        rid = other.add_recording(
            Recording(t=t, q=q, joint_names=ds.robot.joint_names, sample_rate=500.0, name="from elsewhere")
        )
        other.close()
        assert wait_for(
            lambda: any(o.startswith(f"{rid}: from elsewhere") for o in ds.dash.recordings.recording.options), 5
        )


def test_main_binds_localhost_reports_port_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.ui.server", "--port", "0", "--store", str(tmp_path / "s.sqlite"),
         "--listen", "none"],  # no live UDP port: a running dashboard holds 9870
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    try:
        line = ""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if "dashboard: http://" in line or not line:
                break
        assert "dashboard: http://127.0.0.1:" in line, line
        port = int(line.split("127.0.0.1:")[1].split("/")[0])
        assert port > 0
        import urllib.request

        assert urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).status == 200
        # first start: the built-in session is there and a primitive is being learned for it
        from app.store import Store

        with Store(tmp_path / "s.sqlite") as store:
            assert store.list_recordings() and store.list_demonstrations()
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                runs = store.list_runs()
                if runs and runs[0].status in ("done", "failed", "cancelled"):
                    break
                time.sleep(0.2)
            assert len(runs) == 1 and runs[0].status == "done", runs
            assert store.primitive_for_run(runs[0].id) is not None
        # Ctrl-C in a terminal signals the whole group: server and its workers
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        rest = proc.stdout.read()
        assert "shutting down" in rest and "Traceback" not in rest, rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_precomputed_pose_track_matches_viser_urdf(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        body = ds.dash.scene.body
        rng = np.random.default_rng(0)
        q = ds.robot.home[None, :] + rng.uniform(-1.0, 1.0, size=(5, ds.robot.n_joints))
        track = body.track(q)
        assert len(track.rotations) == ds.robot.n_joints
        frames = body.urdf._joint_frames
        for i in range(q.shape[0]):
            body.update(q[i])
            ref = [(np.array(f.wxyz), np.array(f.position)) for f in frames]
            body.update(ds.robot.home)
            for f, (w, p) in zip(frames, ref):  # fixed joints keep their pose
                f.wxyz, f.position = w, p
            track.apply(i)
            for f, (w, p) in zip(frames, ref):
                assert abs(float(np.dot(np.array(f.wxyz), w))) == pytest.approx(1.0, abs=1e-9)
                assert np.allclose(np.array(f.position), p, atol=1e-12)


def test_recording_with_balls_shows_them(tmp_path: Path) -> None:
    from app.data.recording import Recording

    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        t, q = one_serve(ds.robot, seconds=2.0)
        tb = np.arange(0.0, 2.0, 0.01)
        balls = np.column_stack([tb, 0.1 * tb, -1.0 + tb, 0.2 * np.ones_like(tb)])
        rid = ds.store.add_recording(
            Recording(t=t, q=q, joint_names=ds.robot.joint_names, sample_rate=500.0, name="b", balls=balls)
        )
        (did,) = ds.store.add_demonstrations(rid, [(250, 750)])  # 0.5 s .. 1.5 s
        ds.dash.select(rid, did)
        clip = ds.dash._clip
        assert clip.balls is not None
        assert clip.balls[:, 0].min() >= 0 and clip.balls[:, 0].max() <= 1.0 + 1e-9
        assert np.allclose(clip.balls[0, 1:], balls[50, 1:])  # the ball at t = 0.5 s
        assert ds.dash.scene.balls.visible
        ds.dash._render(0.3)
        assert ds.dash.scene.ball.visible
        assert np.allclose(ds.dash.scene.ball.position, clip.ball_at(0.3), atol=1e-6)


def test_selected_demo_ids_put_the_playing_demo_first(tmp_path: Path) -> None:
    from app.ui.recordings.panel import TRAIN_ONE, TRAIN_REC

    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        dash = ds.dash
        ids = [d.id for d in ds.store.list_demonstrations(dash.selected_recording_id())]
        dash.select(dash.selected_recording_id(), ids[3])
        dash.recordings.train_set.value = TRAIN_REC
        assert dash.selected_demo_ids() == [ids[3]] + [i for i in ids if i != ids[3]]
        dash.recordings.train_set.value = TRAIN_ONE
        assert dash.selected_demo_ids() == [ids[3]]
        dash.select(dash.selected_recording_id(), None)  # whole recording: nothing to train on
        assert dash.selected_demo_ids() == []


def test_serve_options_default_to_localhost_8080() -> None:
    from app.ui.server import build_parser

    args = build_parser().parse_args([])
    assert (args.host, args.port, args.max_upload_mb) == ("127.0.0.1", 8080, 50.0)
    args = build_parser().parse_args(["--host", "0.0.0.0", "--port", "0", "--urdf", "x.urdf",
                                      "--joint-map", "a=b", "--store", "s.sqlite"])
    assert (args.host, args.port, str(args.urdf), args.joint_map) == ("0.0.0.0", 0, "x.urdf", "a=b")


def test_empty_store_without_builtin_session(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        dash = ds.dash
        assert ds.store.list_recordings() == []
        assert dash.selected_recording_id() is None and dash.selected_demo_ids() == []
        dash.player.play()
        assert wait_for(lambda: dash.player.frames > 0, 3)
        dash.player.pause()
        with pytest.raises(ValueError, match="no recording"):
            dash.recordings.preview()
        t, q = one_serve(ds.robot)
        rid = dash.recordings.handle_upload("first.csv", csv_bytes(t, q, ds.robot.joint_names))
        assert dash.selected_recording_id() == rid and len(dash.selected_demo_ids()) == 1


def test_long_upload_gets_a_segmentation_preview_to_accept(tmp_path: Path) -> None:
    from app.data import formats, synthetic

    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        panel = ds.dash.recordings
        path = formats.write_npz(tmp_path / "session.npz", synthetic.teach_in_session(seed=1))
        panel.seg_d.value = 3  # what another recording had: not carried over (defect 4)
        rid = panel.handle_upload("session.npz", path.read_bytes())
        assert rid is not None and ds.store.list_demonstrations(rid) == []
        assert "Accept" in ds.dash.messages[-1][1]
        assert not panel.seg_accept.disabled
        assert len(panel._preview[1]) == int(panel.seg_d.value) == len(synthetic.SESSION_MOVES)
        assert len(panel.preview(d=8)) == 8  # the user's own d
        ids = panel.accept()
        assert len(ids) == 8 and ds.dash.current_demo_id() == ids[0]


def test_player_clock_loop_speed_and_pause_without_jumps() -> None:
    from app.ui.common.playback import Player

    seen: list[float] = []
    states: list[bool] = []
    player = Player(seen.append, on_state=states.append, rate_hz=60.0)
    with pytest.raises(ValueError):
        player.speed = 3.0
    with pytest.raises(ValueError):
        Player(seen.append, rate_hz=500.0)
    player.set_duration(0.3)
    player.start()
    try:
        player.speed = 2.0
        player.loop = True
        player.play()
        # the 0.3 s clip at 2x wraps around within 0.15 s
        assert wait_for(lambda: any(b < a for a, b in zip(seen, seen[1:])), 5)
        assert player.playing
        assert all(0.0 <= x <= 0.3 for x in seen)
        player.pause()
        player.set_duration(10.0, rewind=True)
        player.speed = 1.0
        paused_at = player.time
        time.sleep(2.0)
        assert player.time == paused_at  # the clock stands still while paused
        player.play()
        time.sleep(0.1)
        player.pause()
        assert 0 < player.time - paused_at < 1.5  # no jump by the 2 s paused interval
        player.set_duration(0.3)
        player.speed = 2.0
        player.play()
        player.loop = False
        assert wait_for(lambda: not player.playing, 3)
        assert player.time == pytest.approx(0.3)
        assert states[:2] == [True, False] and states[-1] is False
    finally:
        player.stop()
    assert not player.alive


def test_oversized_upload_is_refused_when_it_starts(tmp_path: Path) -> None:
    """viser's start-of-transfer message carries the size: the guard drops
    the transfer before its bytes are buffered."""
    from viser import _messages

    with make_dashboard(tmp_path / "s.sqlite", upload_limit_mb=1.0) as ds:
        panel = ds.dash.recordings
        gui = ds.server.gui
        assert panel.early_guard is not None
        uuid = panel.upload._impl.uuid
        n = len(ds.store.list_recordings())
        for size, refused in ((2_000_000, True), (10_000, False)):
            msg = _messages.FileTransferStartUpload(
                source_component_uuid=uuid, transfer_uuid=f"t{size}", filename="big.csv",
                mime_type="text/csv", part_count=max(1, size // 524288), size_bytes=size,
            )
            gui._handle_file_transfer_start(0, msg)  # viser's own handler, then ours
            panel.early_guard(0, msg)
            assert (f"t{size}" not in gui._current_file_upload_states) == refused
        title, body, color = ds.dash.messages[-1]
        assert title == "Upload refused" and "big.csv" in body and "2 MB" in body and "limit of 1 MB" in body
        assert len(ds.store.list_recordings()) == n
        # the ball file and model uploads have the same guard
        from app.ui.train.panel import attach

        attach(ds.dash)
        safety = ds.dash.training_panel.safety
        for button, guard, limit in ((panel.ball_upload, panel.ball_guard, 1_000_000),
                                     (safety.upload_button, safety.early_guard, safety.max_bytes)):
            assert guard is not None
            msg = _messages.FileTransferStartUpload(
                source_component_uuid=button._impl.uuid, transfer_uuid=f"b{limit}", filename="big.txt",
                mime_type="text/plain", part_count=8, size_bytes=limit + 1,
            )
            gui._handle_file_transfer_start(0, msg)
            guard(0, msg)
            assert f"b{limit}" not in gui._current_file_upload_states
            assert ds.dash.messages[-1][2] == "red" and "big.txt" in ds.dash.messages[-1][1]


def test_coupled_primitive_ghost_uses_the_playing_demos_column(tmp_path: Path) -> None:
    from app.core.model.primitive import Primitive

    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        dash = ds.dash
        rid = dash.selected_recording_id()
        a, b = [d.id for d in ds.store.list_demonstrations(rid)][:2]
        n, k = ds.robot.n_joints, 4
        prim = Primitive(
            method="clsdp", joint_names=tuple(ds.robot.joint_names), t_start=0.0, t_end=1.0,
            lambda1=0.1, lambda2=0.0, centers=np.tile(np.linspace(0, 1, k), (n, 1)),
            widths=np.full((n, k), 0.02), theta=np.array([[0.1, -0.1]] * k),
            intercepts=np.column_stack([ds.robot.home, ds.robot.home + 0.2]), coupling="demo",
        )
        run_id = ds.store.create_run("clsdp", 0.1, 0.0, [a, b], {})
        ds.store.save_primitive(run_id, prim)
        ds.store.update_run(run_id, status="done", progress=100.0)
        for demo_id, column in ((a, 0), (b, 1)):
            dash.select(rid, demo_id)
            clip = dash._clip
            assert clip.q_ghost is not None
            span = clip.t[-1] - clip.t[0]
            expected = prim.evaluate(clip.t / span, demo=column)
            assert np.allclose(clip.q_ghost, expected, atol=1e-12)


@pytest.mark.realdata
def test_upload_real_sl_dump(tmp_path: Path, serves_dir: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        content = (serves_dir / "robot_14.txt").read_bytes()
        rid = ds.dash.recordings.handle_upload("robot_14.txt", content)
        assert rid is not None, ds.dash.messages[-1]
        info = ds.store.list_recordings()[0]
        assert info.n_samples == 501 and info.sample_rate == pytest.approx(500.0)
        assert info.n_demonstrations == 1 and ds.dash._clip.path is not None
        raw = np.loadtxt(serves_dir / "robot_14.txt")[:, 1:8]
        assert np.allclose(ds.dash._clip.q, raw)
        # the SL timestamps are degenerate: the reader says it assumed a rate
        assert any("500" in note for note in info.notes)


def test_whole_recording_plots_keep_detail_and_slow_the_cursor(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        dash = ds.dash
        assert dash.plots._x.size <= 250 and dash.plots.cursor_period == pytest.approx(0.1)
        dash.select(dash.selected_recording_id(), None)  # the whole 60 s session
        assert dash._clip.duration == pytest.approx(60.0, abs=0.01)
        assert dash.plots._x.size == 1200 and dash.plots.cursor_period == pytest.approx(0.48)
        assert len(dash.plots.joint_plots[0].data[0]) == 1202  # + the cursor's two points


BAD_BALL_FILES = {
    "empty": ("ball_e.txt", b"", "the file is empty"),
    "three columns": ("ball_3.txt", b"7.3 1 2\n7.4 1 2\n", "expected 4 columns"),
    "a joint dump": ("ball_j.txt", b"0 1 2 3 4 5 6 7\n0.002 1 2 3 4 5 6 7\n", "expected 4 columns"),
    "text": ("ball_t.txt", b"7.3 1 2 3\n7.4 x 2 3\n", "not a number"),
    "nan": ("ball_n.txt", b"7.3 1 2 3\n7.4 1 nan 3\n", "NaN"),
    "backwards": ("ball_b.txt", b"7.3 1 2 3\n7.4 1 2 3\n7.35 1 2 3\n", "time goes backwards"),
    "binary": ("ball_x.txt", os.urandom(512), "not a text file"),
}


@pytest.mark.realdata
def test_attach_real_ball_file_to_real_serve(tmp_path: Path, serves_dir: Path) -> None:
    from app.data.formats import read_balls

    path = tmp_path / "s.sqlite"
    with make_dashboard(path, load_builtin=False, start_player=False) as ds:
        dash, panel = ds.dash, ds.dash.recordings
        # nothing selected yet: refused
        assert not panel.handle_ball_upload("ball_0.txt", (serves_dir / "ball_0.txt").read_bytes())
        assert dash.messages[-1][0] == "Ball file refused" and "no recording selected" in dash.messages[-1][1]
        rid = panel.handle_upload("robot_14.txt", (serves_dir / "robot_14.txt").read_bytes())
        assert rid is not None and dash._clip.balls is None and not ds.dash.scene.balls.visible
        # bad ball files: a red notification naming the file, nothing changes
        version = ds.store.data_version
        for kind, (name, content, fragment) in BAD_BALL_FILES.items():
            assert not panel.handle_ball_upload(name, content), kind
            title, body, color = dash.messages[-1]
            assert (title, color) == ("Ball file refused", "red"), kind
            assert name in body and fragment in body, (kind, body)
        huge = b"0" * (dash.upload_limit_bytes + 1)
        assert not panel.handle_ball_upload("ball_h.txt", huge)
        assert "upload limit" in dash.messages[-1][1]
        assert ds.store.data_version == version and ds.store.get_recording(rid).balls is None
        # the real ball file: stored on the recording, shown in the scene
        assert panel.handle_ball_upload("ball_0.txt", (serves_dir / "ball_0.txt").read_bytes())
        title, body, _ = dash.messages[-1]
        assert title == "Ball file attached" and "shifted by" in body  # vision clock: 7.36 s .. 8.54 s
        raw = read_balls(serves_dir / "ball_0.txt")
        stored = ds.store.get_recording(rid).balls
        assert stored is not None and stored.shape == raw.shape
        assert np.allclose(stored[:, 1:], raw[:, 1:]) and stored[0, 0] == pytest.approx(0.0)
        assert np.allclose(np.diff(stored[:, 0]), np.diff(raw[:, 0]))
        info = ds.store.list_recordings()[0]
        assert info.has_balls and "balls" in panel.info.content
        assert any("ball_0.txt" in n and "shifted by" in n for n in info.notes)  # kept with the recording
        clip = dash._clip
        assert clip.balls is not None and 10 < clip.balls.shape[0] <= raw.shape[0]
        assert clip.balls[:, 0].max() <= clip.duration + 1e-9  # those seen while the serve plays
        assert ds.dash.scene.balls.visible
        assert np.allclose(ds.dash.scene.balls.points, clip.balls[:, 1:], atol=1e-6)
        dash._render(float(clip.balls[0, 0]))
        assert ds.dash.scene.ball.visible
        assert np.allclose(ds.dash.scene.ball.position, clip.balls[0, 1:], atol=1e-6)
    # a restart shows them again
    with make_dashboard(path, start_player=False) as ds:
        assert ds.dash._clip.balls is not None and ds.dash.scene.balls.visible


def test_rename_and_delete_a_demonstration(tmp_path: Path) -> None:
    from app.ui.recordings.panel import WHOLE

    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        dash, panel = ds.dash, ds.dash.recordings
        rid = dash.selected_recording_id()
        demos = ds.store.list_demonstrations(rid)
        first, second = demos[0].id, demos[1].id
        dash.select(rid, second)
        assert panel.demo_name.value == demos[1].name and not panel.delete_demo_button.disabled
        panel.rename_demo("  fast backhand ")
        assert {d.id: d.name for d in ds.store.list_demonstrations(rid)}[second] == "fast backhand"
        assert "fast backhand" in panel.demo.value and panel.demo_name.value == "fast backhand"
        assert [o for o in panel.demo.options if "fast backhand" in o] == [panel.demo.value]
        for bad, match in (("   ", "empty"), ("x" * 201, "at most 200")):
            with pytest.raises(ValueError, match=match):
                panel.rename_demo(bad)
        # deleting the playing demonstration: the recording stays, the first one plays
        panel.delete_demo(second)
        assert [d.id for d in ds.store.list_demonstrations(rid)] == [d.id for d in demos if d.id != second]
        assert [r.id for r in ds.store.list_recordings()] == [rid]
        assert dash.current_demo_id() == first
        assert not any("fast backhand" in o for o in panel.demo.options)
        # a demonstration deleted meanwhile (another tab): a notification, no exception
        n = len(dash.messages)
        panel._safe(lambda: panel.delete_demo(second))
        assert len(dash.messages) == n + 1 and dash.messages[-1][2] == "red"
        # the whole recording playing: no demonstration to rename or delete
        dash.select(rid, None)
        assert panel.demo.value == WHOLE and panel.delete_demo_button.disabled
        with pytest.raises(ValueError, match="no demonstration selected"):
            panel.rename_demo("x")


class _FakeClient:
    """Stands in for a browser tab in callbacks: takes notifications, has no GUI."""

    def __init__(self) -> None:
        self.notes: list[tuple[str, str]] = []

    def add_notification(self, title: str, body: str, **_: object) -> None:
        self.notes.append((title, body))


def _gui_callbacks(*owners: object) -> list[tuple[object, object]]:
    """(handle, callback) of every GUI handle held as an attribute of ``owners``."""
    out = []
    for owner in owners:
        for value in vars(owner).values():
            impl = getattr(value, "_impl", None)
            for cb in getattr(impl, "update_cb", None) or ():
                out.append((value, cb))
    return out


def test_gui_callbacks_never_raise(tmp_path: Path) -> None:
    from viser import GuiEvent

    with make_dashboard(tmp_path / "s.sqlite", start_player=False, attach=True, with_jobs=False) as ds:
        dash = ds.dash
        # the guard: bad input and vanished items are red notifications, other errors too
        for exc, title, text in ((ValueError("λ1 must be > 0"), "Not done", "λ1 must be > 0"),
                                 (KeyError("no run with id 9"), "Not done", "no run with id 9"),
                                 (RuntimeError("boom"), "Internal error", "RuntimeError: boom")):
            def cb(_event: object, exc: Exception = exc) -> None:
                raise exc

            client = _FakeClient()
            assert dash.guard(cb)(GuiEvent(client=client, client_id=1, target=None)) is None
            assert client.notes[-1] == (title, text) and dash.messages[-1][2] == "red"
        panel = dash.training_panel
        callbacks = _gui_callbacks(dash, dash.recordings, panel, panel.ranking, panel.safety, dash.plots)
        assert len(callbacks) >= 20
        # every callback, with the store working and then with it gone (each read fails)
        for phase in ("store open", "store closed"):
            if phase == "store closed":
                ds.store.close()
            for handle, cb in callbacks:
                client = _FakeClient()
                cb(GuiEvent(client=client, client_id=1, target=handle))  # must not raise
        assert any(title == "Not done" and "closed" in body for title, body, _ in dash.messages)


def test_balls_attached_by_another_writer_are_shown(tmp_path: Path) -> None:
    from app.store import Store

    path = tmp_path / "s.sqlite"
    with make_dashboard(path, start_player=False) as ds:
        dash = ds.dash
        rid = dash.selected_recording_id()
        dash.select(rid, None)  # the whole recording plays
        assert dash._clip.balls is None
        tb = np.linspace(1.0, 3.0, 50)
        with Store(path) as other:
            other.set_balls(rid, np.column_stack([tb, 0 * tb - 0.7, tb - 3.0, 0 * tb - 0.4]))
        dash.poll_store()
        assert dash._clip.balls is not None and dash._clip.balls.shape == (50, 4)
        assert (dash.selected_recording_id(), dash.current_demo_id()) == (rid, None)  # selection kept
        assert dash.scene.balls.visible
        with Store(path) as other:
            other.set_balls(rid, None)
        dash.poll_store()
        assert dash._clip.balls is None and not dash.scene.balls.visible


def test_npz_upload_with_balls_shows_them(tmp_path: Path) -> None:
    from app.data.formats import write_npz
    from app.data.recording import Recording

    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False, start_player=False) as ds:
        t, q = one_serve(ds.robot)
        tb = np.linspace(0.1, 0.9, 20)
        balls = np.column_stack([tb, 0 * tb - 0.7, tb - 2.0, 0 * tb - 0.4])
        rec = Recording(t=t, q=q, joint_names=ds.robot.joint_names, sample_rate=500.0, balls=balls)
        content = write_npz(tmp_path / "serve.npz", rec).read_bytes()
        rid = ds.dash.recordings.handle_upload("serve.npz", content)
        assert rid is not None, ds.dash.messages[-1]
        assert np.array_equal(ds.store.get_recording(rid).balls, balls)
        assert ds.dash._clip.balls is not None and ds.dash._clip.balls.shape == (20, 4)
        assert ds.dash.scene.balls.visible


ARM3_URDF = """<robot name="arm3">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="l1"><visual><geometry><cylinder radius="0.04" length="0.3"/></geometry></visual></link>
  <link name="tip"/>
  <joint name="a" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="2"/></joint>
  <joint name="b" type="revolute"><parent link="l1"/><child link="tip"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="2"/></joint>
</robot>
"""


def test_another_arm_starts_empty_and_refuses_the_wam_session_without_crashing(tmp_path: Path) -> None:
    """--urdf with a 2-joint arm: no WAM session is loaded into an empty store, and a
    store that holds one opens with the robot at home and a status saying why."""
    from app.robots import load_robot
    from app.store import Store
    from app.ui.server import ensure_builtin_session

    urdf = tmp_path / "arm3.urdf"
    urdf.write_text(ARM3_URDF)
    arm = load_robot(urdf)
    assert arm.n_joints == 2
    with make_dashboard(tmp_path / "empty.sqlite", robot=arm) as ds:
        assert ds.store.list_recordings() == [] and ds.app.builtin_recording_id is None
    with Store(tmp_path / "wam.sqlite") as store:
        assert ensure_builtin_session(store) is not None
    with make_dashboard(tmp_path / "wam.sqlite", robot=arm) as ds:
        status = ds.dash.status.content
        assert "cannot play" in status and "2 joints" in status, status
        assert "&#" not in status  # readable text, no broken entities
        assert ds.dash._clip.q.shape == (1, 2)
        assert len(ds.store.list_recordings()) == 1  # the store is untouched


def test_escape_md_keeps_entities_whole() -> None:
    from app.ui.common.text import escape_md

    out = escape_md("robot 'arm3' <b>#1</b> & *x*")
    assert "&#" not in out and "&lt;b&gt;" in out and "&amp;" in out
    assert "\\#1" in out and "\\*x\\*" in out and "'arm3'" in out
