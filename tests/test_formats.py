"""Readers and writers of app.data.formats: every format, every bad-file case."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import pytest

from app.data.formats import (
    WAM_JOINT_NAMES,
    RecordingError,
    RecordingWarning,
    read_balls,
    read_balls_bytes,
    read_bytes,
    read_recording,
    write_csv,
    write_npz,
    write_recording,
    write_sl,
)
from app.data.recording import Demonstration, Recording


def _npz_bytes(**arrays: object) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def _sl_text(t: np.ndarray, q: np.ndarray, fmt: str = "%.6f") -> str:
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([t, q]), fmt=fmt, delimiter="\t")
    return buf.getvalue()


T10 = 0.002 * np.arange(10)
Q10 = np.column_stack([np.sin(T10 * k) for k in range(1, 4)])

# (file name, content, n_joints, fragments the message must contain)
BAD_CASES: list[tuple[str, bytes, int | None, tuple[str, ...]]] = [
    ("empty.txt", b"", None, ("empty",)),
    ("blank.txt", b"\n  \n# only a comment\n", None, ("empty",)),
    ("empty.csv", b"", None, ("empty",)),
    ("header_only.csv", b"t,a,b\n", None, ("no data rows",)),
    ("empty.npz", b"", None, ("empty",)),
    ("one.txt", b"0.0 1.0 2.0\n", None, ("line 1", "only one sample")),
    ("one.csv", b"t,a\n0.0,1.0\n", None, ("line 2", "only one sample")),
    ("one.npz", _npz_bytes(t=np.zeros(1), q=np.zeros((1, 2))), None, ("only one sample",)),
    ("text.txt", b"0.000 1.0 2.0\n0.002 abc 2.0\n", None, ("line 2", "column 2", "'abc'", "expected a number")),
    ("text.csv", b"# c\nt,a,b\n0.0,1,2\n0.1,1,x\n", None, ("line 4", "column 3 ('b')", "'x'")),
    ("nan.txt", b"0.000 1.0\n0.002 nan\n0.004 1.0\n", None, ("line 2", "NaN", "finite")),
    ("inf.csv", b"t,a\n0,1\n0.1,inf\n0.2,1\n", None, ("line 3", "inf", "'a'")),
    ("nan_time.csv", b"t,a\n0,1\nnan,1\n0.2,1\n", None, ("line 3", "time", "NaN")),
    ("nan.npz", _npz_bytes(t=T10, q=np.where(np.arange(30).reshape(10, 3) == 7, np.nan, Q10)), None,
     ("row 2", "NaN")),
    ("ragged.txt", b"0.000 1 2\n0.002 1 2\n0.004 1\n", None, ("line 3", "2 columns", "expected 3", "ragged")),
    ("ragged.csv", b"t,a,b\n0,1,2\n0.1,1,2,3\n", None, ("line 3", "4 columns", "expected 3")),
    ("backwards.csv", b"t,a\n0.0,1\n0.2,1\n0.1,1\n", None, ("line 4", "backwards")),
    ("repeated.csv", b"time,a\n0.0,1\n0.1,1\n0.1,1\n0.2,1\n", None, ("line 4", "repeated", "line 3")),
    ("backwards.txt", b"0.00 1\n0.10 1\n0.05 1\n", None, ("line 3", "backwards")),
    ("repeat_once.txt", _sl_text(np.r_[T10[:5], T10[4], T10[5:] + 0.0], np.zeros((11, 2))).encode(), None,
     ("line 6", "repeated")),
    ("backwards.npz", _npz_bytes(t=T10[::-1], q=Q10), None, ("array 't', row 1", "backwards")),
    ("repeated.npz", _npz_bytes(t=np.r_[0.0, 0.0, T10[2:]], q=Q10), None, ("array 't', row 1", "repeated")),
    ("six.txt", _sl_text(T10, np.zeros((10, 6))).encode(), 7, ("line 1", "time + 6 joints", "expected 8 columns")),
    ("six.csv", b"t,a,b,c,d,e,f\n0,1,1,1,1,1,1\n0.1,1,1,1,1,1,1\n", 7, ("6 joint columns", "expected 7")),
    ("six.npz", _npz_bytes(t=T10, q=np.zeros((10, 6))), 7, ("6 joint columns", "expected 7")),
    ("no_time.csv", b"a,b\n0,1\n1,2\n", None, ("line 1", "no time column", "'t' or 'time'")),
    ("no_header.csv", b"0,1\n0.1,2\n", None, ("line 1", "header")),
    ("no_q.npz", _npz_bytes(t=T10), None, ("no array 'q'",)),
    ("bad_shape.npz", _npz_bytes(t=T10, q=np.zeros((9, 2))), None, ("9 rows", "'t' has 10")),
    ("garbage.npz", b"this is not a zip file at all", None, ("not a readable .npz",)),
    ("binary.txt", b"\x00\x01\xff\xfe\x80abc", None, ("not a text file",)),
    ("commas.txt", b"0,1,2\n0.1,1,2\n", None, ("line 1", "commas")),
    ("time_only.txt", b"0.0\n0.1\n", None, ("line 1", "time column and at least one joint")),
]


# --------------------------------------------------------------------------- SL dumps


def test_sl_real_serve_degenerate_timestamps(serves_dir: Path) -> None:
    with pytest.warns(RecordingWarning, match="assumed a sample rate of 500 Hz"):
        rec = read_recording(serves_dir / "robot_14.txt")
    raw = np.loadtxt(serves_dir / "robot_14.txt")
    assert rec.q.shape == (501, 7)
    np.testing.assert_array_equal(rec.q, raw[:, 1:])
    np.testing.assert_allclose(rec.t, 0.002 * np.arange(501), atol=1e-12)
    assert rec.sample_rate == 500.0
    assert rec.joint_names == WAM_JOINT_NAMES
    assert rec.name == "robot_14" and rec.source.endswith("robot_14.txt")
    assert any("cannot be used as a time axis" in n for n in rec.notes)


def test_sl_repeated_timestamps_count_rows_of_the_file(tmp_path: Path) -> None:
    """Issue 10, defect 10: 501 rows whose stamps repeat in runs of 5 say "... of 501 rows", not 500."""
    stamps = np.repeat(np.arange(101) * 0.01, 5)[:501]
    stamps = np.concatenate([stamps, [stamps[-1]] * (501 - stamps.size)])
    path = tmp_path / "runs.txt"
    np.savetxt(path, np.column_stack([stamps, np.sin(np.arange(501) / 50.0)]))
    repeated = int(np.count_nonzero(np.diff(stamps) == 0))
    with pytest.warns(RecordingWarning, match=f"repeated on {repeated} of 501 rows"):
        rec = read_recording(path)
    assert rec.n_samples == 501


def test_sl_constant_timestamps_use_given_rate(serves_dir: Path) -> None:
    with pytest.warns(RecordingWarning, match="250 Hz"):
        rec = read_recording(serves_dir / "robot_0.txt", rate=250)
    assert rec.sample_rate == 250.0
    np.testing.assert_allclose(np.diff(rec.t), 0.004)
    assert "constant" in rec.notes[0]


def test_sl_valid_timestamps_are_used(tmp_path: Path) -> None:
    t = 3.0 + 0.01 * np.arange(50)
    q = np.column_stack([np.cos(t), np.sin(t)])
    path = tmp_path / "good.dat"
    path.write_text("# a comment\n\n" + _sl_text(t, q, fmt="%.8f"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rec = read_recording(path)
    assert rec.notes == ()
    assert rec.sample_rate == pytest.approx(100.0)
    np.testing.assert_allclose(rec.t, t, atol=1e-9)
    np.testing.assert_allclose(rec.q, q, atol=1e-8)
    assert rec.joint_names == ("q1", "q2")


def test_sl_joint_names_argument(tmp_path: Path) -> None:
    path = tmp_path / "x.txt"
    path.write_text(_sl_text(T10, Q10))
    rec = read_recording(path, joint_names=["a", "b", "c"])
    assert rec.joint_names == ("a", "b", "c")
    with pytest.raises(RecordingError, match="expected 3 columns"):
        read_recording(path, joint_names=["a", "b"])


# --------------------------------------------------------------------------- CSV


def test_csv_header_by_name(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    path.write_text("# from the robot\nb, time ,a\n" + "".join(
        f"{q[1]:.6f},{t:.3f},{q[0]:.6f}\n" for t, q in zip(T10, Q10, strict=True)))
    rec = read_recording(path)
    assert rec.joint_names == ("b", "a")
    np.testing.assert_allclose(rec.q, Q10[:, [1, 0]], atol=1e-6)
    np.testing.assert_allclose(rec.t, T10, atol=1e-12)
    sel = read_recording(path, joint_names=["a", "b"])
    assert sel.joint_names == ("a", "b")
    np.testing.assert_allclose(sel.q, Q10[:, :2], atol=1e-6)
    with pytest.raises(RecordingError, match=r"rec\.csv, line 2: no column 'zz'"):
        read_recording(path, joint_names=["a", "zz"])


def test_csv_semicolon_and_quotes() -> None:
    data = b'"t";"j1";"j2"\n0;1;2\n0.5;1.5;2.5\n1.0;2;3\n'
    rec = read_bytes("x.csv", data)
    assert rec.joint_names == ("j1", "j2") and rec.sample_rate == 2.0
    np.testing.assert_allclose(rec.q[:, 1], [2, 2.5, 3])


def test_irregular_sampling_is_resampled() -> None:
    t = np.array([0.0, 0.01, 0.025, 0.03, 0.05, 0.06, 0.08, 0.09, 0.1])
    q = np.column_stack([2.0 * t + 1.0, -t])  # linear: interpolation must be exact
    text = "t,a,b\n" + "".join(f"{a:.4f},{b:.6f},{c:.6f}\n" for a, b, c in zip(t, q[:, 0], q[:, 1], strict=True))
    with pytest.warns(RecordingWarning, match="resampled irregular"):
        rec = read_bytes("irr.csv", text.encode(), rate=100)
    assert rec.sample_rate == 100.0
    np.testing.assert_allclose(rec.t, 0.01 * np.arange(11), atol=1e-12)
    np.testing.assert_allclose(rec.q[:, 0], 2.0 * rec.t + 1.0, atol=1e-9)
    assert any("resampled" in n and "100 Hz" in n for n in rec.notes)
    assert np.allclose(np.diff(rec.t), 0.01)


def test_uniform_file_at_other_rate_is_resampled_to_rate() -> None:
    data = write_bytes_npz(T10, Q10)
    with pytest.warns(RecordingWarning):
        rec = read_bytes("x.npz", data, rate=1000)
    assert rec.sample_rate == 1000.0 and rec.n_samples == 19
    assert "resampled from 500 Hz to 1000 Hz" in rec.notes[0]


# --------------------------------------------------------------------------- NPZ


def write_bytes_npz(t: np.ndarray, q: np.ndarray, **extra: object) -> bytes:
    return _npz_bytes(t=t, q=q, **extra)


def test_npz_with_and_without_names(tmp_path: Path) -> None:
    p = tmp_path / "a.npz"
    p.write_bytes(write_bytes_npz(T10, Q10, joint_names=np.array(["x", "y", "z"])))
    rec = read_recording(p)
    assert rec.joint_names == ("x", "y", "z")
    np.testing.assert_array_equal(rec.q, Q10)
    p2 = tmp_path / "b.npz"
    p2.write_bytes(write_bytes_npz(T10, Q10[:, 0]))
    rec2 = read_recording(p2)
    assert rec2.q.shape == (10, 1) and rec2.joint_names == ("q1",)


def test_format_sniffed_from_content() -> None:
    npz = write_bytes_npz(T10, Q10)
    assert read_bytes("upload", npz).n_samples == 10
    assert read_bytes("upload.bin", b"t,a\n0,1\n0.1,2\n").joint_names == ("a",)
    assert read_bytes("upload", _sl_text(T10, Q10).encode()).n_joints == 3
    assert read_bytes("upload.csv", _sl_text(T10, Q10).encode(), format="sl").n_joints == 3


def test_read_bytes_matches_read_recording(tmp_path: Path) -> None:
    p = tmp_path / "s.csv"
    p.write_text("t,a,b,c\n" + "".join(f"{t},{a},{b},{c}\n" for t, (a, b, c) in zip(T10, Q10, strict=True)))
    before = sorted(tmp_path.iterdir())
    a = read_recording(p)
    b = read_bytes("s.csv", p.read_bytes())
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.t, b.t)
    assert a.joint_names == b.joint_names and b.source == "s.csv"
    assert sorted(tmp_path.iterdir()) == before  # nothing written


# --------------------------------------------------------------------------- balls


def test_read_balls_real(serves_dir: Path) -> None:
    balls = read_balls(serves_dir / "ball_0.txt")
    assert balls.shape[1] == 4 and 100 < balls.shape[0] < 136  # padding rows dropped
    assert np.all(np.diff(balls[:, 0]) >= 0)
    assert np.max(np.diff(balls[:, 0])) > 0.3  # the vision drop-out is kept, not filled


def test_read_balls_errors(tmp_path: Path) -> None:
    p = tmp_path / "ball.txt"
    p.write_text("0.0 1 2 3\n0.1 1 2 3\n0.05 1 2 4\n")
    with pytest.raises(RecordingError, match=r"ball\.txt, line 3: time goes backwards"):
        read_balls(p)
    p.write_text("0.0 1 2\n")
    with pytest.raises(RecordingError, match="expected 4 columns"):
        read_balls(p)


def test_read_balls_bytes_matches_file(serves_dir: Path) -> None:
    path = serves_dir / "ball_0.txt"
    np.testing.assert_array_equal(read_balls_bytes("ball_0.txt", path.read_bytes()), read_balls(path))


BAD_BALLS = [
    ("empty", b"", "no ball observations"),
    ("comments only", b"# t x y z\n\n", "no ball observations"),
    ("three columns", b"0.0 1 2\n0.1 1 2\n", "line 1: expected 4 columns (time, x, y, z), found 3"),
    ("joint dump", b"0 1 2 3 4 5 6 7\n0.002 1 2 3 4 5 6 7\n", "expected 4 columns (time, x, y, z), found 8"),
    ("ragged", b"0.0 1 2 3\n0.1 1 2\n", "line 2: 3 columns; expected 4"),
    ("text", b"0.0 1 2 3\n0.1 a 2 3\n", "line 2, column 2: 'a' is not a number"),
    ("nan", b"0.0 1 2 3\n0.1 1 nan 3\n", "line 2, column 3: NaN; expected a finite number"),
    ("backwards", b"0.0 1 2 3\n0.1 1 2 3\n0.05 1 2 4\n", "line 3: time goes backwards"),
    ("binary", b"PK\x03\x04\xff\xfe", "not a text file"),
]


@pytest.mark.parametrize(("kind", "content", "fragment"), BAD_BALLS, ids=[c[0] for c in BAD_BALLS])
def test_bad_ball_files_name_file_and_place(tmp_path: Path, kind: str, content: bytes, fragment: str) -> None:
    with pytest.raises(RecordingError) as info:
        read_balls_bytes("ball_x.txt", content)
    assert str(info.value).startswith("ball_x.txt") and fragment in str(info.value), str(info.value)
    path = tmp_path / "ball_x.txt"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=str(path)):
        read_balls(path)
    with pytest.raises(RecordingError, match="is a directory, expected a ball file"):
        read_balls(tmp_path)


def test_npz_balls_round_trip(tmp_path: Path, serves_dir: Path) -> None:
    balls = read_balls(serves_dir / "ball_0.txt")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        serve = read_recording(serves_dir / "robot_14.txt")
    assert serve.balls is None  # an SL dump has no ball positions
    from dataclasses import replace

    rec = replace(serve, balls=balls)
    back = read_recording(write_npz(tmp_path / "serve.npz", rec))
    assert back.balls is not None
    np.testing.assert_array_equal(back.balls, balls)
    np.testing.assert_array_equal(back.q, serve.q)
    from_memory = read_bytes("serve.npz", (tmp_path / "serve.npz").read_bytes())
    np.testing.assert_array_equal(from_memory.balls, balls)
    # without balls, none are written and none come back
    plain = read_recording(write_npz(tmp_path / "plain.npz", serve))
    assert plain.balls is None
    with np.load(tmp_path / "plain.npz") as z:
        assert "balls" not in z.files


BAD_NPZ_BALLS = [
    ("three columns", np.zeros((5, 3)), "array 'balls' has shape (5, 3); expected (M, 4)"),
    ("flat", np.zeros(8), "array 'balls' has shape (8,); expected (M, 4)"),
    ("text", np.array([["a", "b", "c", "d"]]), "array 'balls' is <U1; expected numbers"),
    ("inf", np.array([[0.0, 1, 2, 3], [0.1, np.inf, 2, 3]]), "array 'balls', row 1, column 2: inf"),
    ("backwards", np.array([[0.2, 1, 2, 3], [0.1, 1, 2, 3]]), "array 'balls', row 1: time goes backwards"),
]


@pytest.mark.parametrize(("kind", "balls", "fragment"), BAD_NPZ_BALLS, ids=[c[0] for c in BAD_NPZ_BALLS])
def test_npz_bad_balls_are_refused(kind: str, balls: np.ndarray, fragment: str) -> None:
    with pytest.raises(RecordingError) as info:
        read_bytes("rec.npz", write_bytes_npz(T10, Q10, balls=balls))
    assert str(info.value).startswith("rec.npz") and fragment in str(info.value), str(info.value)


def test_npz_empty_balls_mean_none() -> None:
    assert read_bytes("rec.npz", write_bytes_npz(T10, Q10, balls=np.zeros((0, 4)))).balls is None


# --------------------------------------------------------------------------- writers


def test_writers_round_trip(tmp_path: Path) -> None:
    rec = Recording(t=0.002 * np.arange(40), q=np.column_stack([np.linspace(-1, 1, 40)] * 7) * 1.2345678,
                    joint_names=WAM_JOINT_NAMES, sample_rate=500.0, source="unit")
    demo = Demonstration(t=rec.t[10:30] - rec.t[10], q=rec.q[10:30], joint_names=rec.joint_names,
                         start=10, stop=30, source="unit")
    back = read_recording(write_npz(tmp_path / "d.npz", demo))
    np.testing.assert_array_equal(back.q, demo.q)
    with np.load(tmp_path / "d.npz") as z:
        assert int(z["start"]) == 10 and int(z["stop"]) == 30
        assert tuple(z["joint_names"]) == WAM_JOINT_NAMES
    back = read_recording(write_csv(tmp_path / "r.csv", rec))
    np.testing.assert_allclose(back.q, rec.q, rtol=1e-7)
    assert back.joint_names == WAM_JOINT_NAMES and back.sample_rate == 500.0
    back = read_recording(write_sl(tmp_path / "r.txt", rec))
    np.testing.assert_allclose(back.q, rec.q, rtol=1e-4)
    assert back.sample_rate == 500.0
    assert write_recording(tmp_path / "x.dat", rec).suffix == ".dat"
    with pytest.raises(ValueError, match="expected .npz, .csv or .txt"):
        write_recording(tmp_path / "x.json", rec)


# --------------------------------------------------------------------------- bad files


@pytest.mark.parametrize(("name", "content", "n_joints", "fragments"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_files_name_file_and_place(tmp_path: Path, name: str, content: bytes, n_joints: int | None,
                                       fragments: tuple[str, ...]) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(RecordingError) as info:
        read_recording(path, n_joints=n_joints)
    msg = str(info.value)
    assert str(path) in msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    assert "\n" not in msg
    # the same from memory (a browser upload)
    with pytest.raises(RecordingError) as info2:
        read_bytes(name, content, n_joints=n_joints)
    assert str(info2.value).startswith(name)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "nope.txt")
    with pytest.raises(RecordingError, match="is a directory"):
        read_recording(tmp_path)


def test_recording_error_is_value_error() -> None:
    assert issubclass(RecordingError, ValueError)
    with pytest.raises(RecordingError, match="positive"):
        read_bytes("x.csv", b"t,a\n0,1\n1,2\n", rate=-3)


def test_default_wam_names_are_the_robot_files_names() -> None:
    """formats.WAM_JOINT_NAMES restates robots/wam7/robot.json (the one source): they must agree."""
    import json

    from app.data.formats import WAM_JOINT_NAMES
    from app.robots.registry import ROBOTS_DIR

    meta = json.loads((ROBOTS_DIR / "wam7" / "robot.json").read_text())
    assert tuple(meta["joint_names"]) == WAM_JOINT_NAMES
