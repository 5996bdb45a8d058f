"""ROS bags and MCAP files (app.data.formats.bag), written with rosbags' own writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.data.formats import RecordingError, read_bytes, read_recording
from tests.bag_helpers import write_joint_bag

NAMES = ("shoulder", "elbow", "wrist")


def _stream(n: int = 600, rate: float = 250.0, t0: float = 1_700_000_000.0) -> tuple[np.ndarray, np.ndarray]:
    t = t0 + np.arange(n) / rate
    q = np.column_stack([np.sin(np.arange(n) * 0.01 * (j + 1)) for j in range(3)])
    return t, q


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap", "bare-mcap"])
def test_every_bag_kind_reads_header_stamps_and_matches_joints_by_name(tmp_path: Path, kind: str) -> None:
    t, q = _stream()
    # the bag publishes the joints in another order, plus a gripper joint the robot does not have
    bag_names = ["wrist", "gripper", "shoulder", "elbow"]
    qb = np.column_stack([q[:, 2], np.zeros(len(t)), q[:, 0], q[:, 1]])
    path = write_joint_bag(tmp_path / "b", t, qb, bag_names, kind=kind, other_topic=True)
    rec = read_recording(path, joint_names=NAMES)
    assert rec.joint_names == NAMES and rec.sample_rate == pytest.approx(250.0)
    np.testing.assert_allclose(rec.q, q, rtol=0, atol=1e-12)
    # header stamps (not the bag's receive time), relative to the first, the epoch kept exactly
    assert rec.t[0] == 0.0 and rec.time_origin_ns == 1_700_000_000 * 10**9
    np.testing.assert_allclose(rec.t, np.arange(len(t)) / 250.0, rtol=0, atol=1e-9)
    assert any("dropped joint(s) gripper: not joints of the robot" in n for n in rec.notes)
    assert rec.n_samples == len(t)


def test_bag_without_robot_names_keeps_the_messages_joints(tmp_path: Path) -> None:
    t, q = _stream(100)
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="mcap")
    rec = read_recording(path)
    assert rec.joint_names == NAMES
    with pytest.raises(RecordingError, match="carry 3 joints .* expected 7 for the robot"):
        read_recording(path, n_joints=7)


def test_topic_choice_and_joint_map(tmp_path: Path) -> None:
    t, q = _stream(200)
    extra = {"/arm2/joint_states": (t, q[:, ::-1].copy(), ["a", "b", "c"])}
    path = write_joint_bag(tmp_path / "b", t, q, ["j1", "j2", "j3"], kind="sqlite3", topic="/arm1/joint_states",
                           extra=extra)
    with pytest.raises(RecordingError, match="several sensor_msgs/msg/JointState topics .* --topic"):
        read_recording(path)
    rec = read_recording(path, topic="/arm2/joint_states", joint_names=("x", "y"),
                         joint_map={"a": "y", "c": "x"})
    np.testing.assert_allclose(rec.q, np.column_stack([q[:, 0], q[:, 2]]))
    with pytest.raises(RecordingError, match="no topic '/nope'; topics: /arm1/joint_states"):
        read_recording(path, topic="/nope")


def test_another_publisher_on_the_same_topic_is_left_out(tmp_path: Path) -> None:
    t, q = _stream(300)
    hand_t = t[::10] + 0.0005
    extra = {"/joint_states": (hand_t, np.ones((len(hand_t), 1)), ["finger"])}
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="ros1", extra=extra)
    rec = read_recording(path, joint_names=NAMES)
    np.testing.assert_allclose(rec.q, q)
    assert any("left out 30 message" in n for n in rec.notes)


def test_unset_stamps_fall_back_to_receive_time(tmp_path: Path) -> None:
    t, q = _stream(100, t0=50.0)
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="mcap", zero_stamps=True)
    with pytest.warns(UserWarning, match="header stamps are unset"):
        rec = read_recording(path)
    assert rec.t[0] == 0.0 and rec.time_origin_ns == pytest.approx(50.005e9, abs=1e3)


def test_upload_of_a_bag_file(tmp_path: Path) -> None:
    t, q = _stream(100)
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="bare-mcap")
    rec = read_bytes("session.mcap", path.read_bytes(), joint_names=NAMES)
    assert rec.source == "session.mcap" and rec.n_samples == 100


def test_bad_bags_are_clear_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\nnot really")
    with pytest.raises(RecordingError, match="junk.bag: not a readable ROS bag"):
        read_recording(junk)
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty.mcap: not a readable ROS bag"):
        read_recording(tmp_path / "empty.mcap")
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "missing.bag")
    t, q = _stream(50)
    path = write_joint_bag(tmp_path / "b", t, q, ["p", "q", "r"], kind="mcap")
    with pytest.raises(RecordingError, match=r"no message carries the joints \['shoulder'.*missing: shoulder, "
                                             r"elbow, wrist.*--joint-map.*--robot none"):
        read_recording(path, joint_names=NAMES)
    back = t.copy()
    back[20] = back[10]
    path = write_joint_bag(tmp_path / "back", back, q, NAMES, kind="mcap")
    with pytest.raises(RecordingError, match=r"message \d+: stamp .* not after"):
        read_recording(path)
    only = write_joint_bag(tmp_path / "chatter", t[:0], q[:0], NAMES, kind="sqlite3", other_topic=True)
    with pytest.raises(RecordingError, match="has no messages"):
        read_recording(only)


def test_lean_mcap_scan_matches_rosbags_reader(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    from app.data.formats.mcap_scan import scan_topic

    t, q = _stream(500)
    extra = {"/other": (t[::3] + 1e-4, q[::3], list(NAMES))}
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="mcap", extra=extra, other_topic=True)
    (mcap,) = sorted(path.glob("*.mcap"))
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        ref = [(ns, bytes(d)) for _, ns, d in reader.messages(connections=conns)]
    payloads, times = scan_topic([mcap], "/joint_states")
    assert list(zip(times, payloads, strict=True)) == ref
    assert scan_topic([tmp_path / "b" / "metadata.yaml"], "/joint_states") is None  # not an MCAP file


def test_epoch_stamps_keep_their_precision(tmp_path: Path) -> None:
    # 500 Hz stamps at a 2026 epoch: as absolute float seconds they would be off by up to 2.4e-7 s
    n = 1000
    t0_ns = 1_766_000_000_123_456_789
    t = (t0_ns + np.arange(n) * 2_000_000) / 1e9  # the writer rounds to the ns again
    q = np.column_stack([np.linspace(0, 1, n)] * 3)
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="mcap")
    rec = read_recording(path)
    assert abs(rec.time_origin_ns - t0_ns) < 300  # the writer's float input, not the reader, limits this
    np.testing.assert_allclose(np.diff(rec.t), 0.002, rtol=0, atol=1e-9)
    assert any("time_origin_ns" in note for note in rec.notes)


def test_robot_none_with_a_joint_map_keeps_only_the_mapped_joints(tmp_path: Path) -> None:
    t, q = _stream(120)
    names = ["arm/a", "arm/b", "arm/c", "finger_left", "finger_right"]
    qb = np.column_stack([q, np.zeros((len(t), 2))])
    path = write_joint_bag(tmp_path / "b", t, qb, names, kind="mcap")
    rec = read_recording(path, joint_map={"arm/c": "wrist", "arm/a": "shoulder"})
    assert rec.joint_names == ("shoulder", "wrist")  # in the bag's order, named by the map
    np.testing.assert_allclose(rec.q, q[:, [0, 2]])
    assert any("dropped joint(s) arm/b, finger_left, finger_right: not joints of the joint map" in n
               for n in rec.notes)
    with pytest.raises(RecordingError, match="names none of the bag's joints"):
        read_recording(path, joint_map={"nope": "x"})


def test_continuous_joints_are_unwrapped_not_refused(tmp_path: Path) -> None:
    n = 400
    t = 1_700_000_000.0 + np.arange(n) / 200.0
    winding = np.linspace(0.0, 6 * 2 * np.pi, n)  # six turns of a continuous wrist
    wrapped = np.angle(np.exp(1j * winding))  # as an encoder reports it, in (-π, π]
    q = np.column_stack([np.zeros(n), np.sin(np.arange(n) * 0.01), wrapped])
    path = write_joint_bag(tmp_path / "b", t, q, NAMES, kind="mcap")
    rec = read_recording(path, joint_names=NAMES, continuous=("wrist",))
    np.testing.assert_allclose(rec.q[:, 2], winding, atol=1e-9)  # beyond four turns, kept
    np.testing.assert_allclose(rec.q[:, 1], q[:, 1])  # other joints untouched
    assert any("unwrapped continuous joint(s) wrist" in note for note in rec.notes)
    plain = read_recording(path, joint_names=NAMES)  # not said to be continuous: as recorded
    np.testing.assert_allclose(plain.q[:, 2], wrapped, atol=1e-12)


def test_a_csv_continuous_joint_is_unwrapped_too(tmp_path: Path) -> None:
    n = 300
    t = np.arange(n) / 100.0
    winding = np.linspace(0.0, 5 * 2 * np.pi, n)
    path = tmp_path / "wrist.csv"
    np.savetxt(path, np.column_stack([t, np.zeros(n), np.angle(np.exp(1j * winding))]), delimiter=",",
               header="t,shoulder,wrist", comments="")
    rec = read_recording(path, continuous=("wrist",))
    np.testing.assert_allclose(rec.q[:, 1], winding, atol=1e-9)
    assert any("unwrapped continuous joint(s) wrist" in note for note in rec.notes)
    with pytest.raises(RecordingError, match="four turns.*a continuous joint\\? give the robot"):
        np.savetxt(path, np.column_stack([t, np.zeros(n), winding]), delimiter=",", header="t,shoulder,wrist",
                   comments="")
        read_recording(path)
    assert read_recording(path, continuous=("wrist",)).q[-1, 1] == pytest.approx(winding[-1])
