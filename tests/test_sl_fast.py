"""The session-scale fast paths: SL tables split in place, checks without temporaries, blockwise speed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.signal import savgol_filter

from app.data.formats import RecordingError, read_bytes, read_recording
from app.data.formats.common import WAM_JOINT_NAMES
from app.data.formats.sl import _split_time
from app.data.movements import _SPEED_BLOCK, _sg_window, speed_of

QUICK = settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


@QUICK
@given(rows=st.integers(1, 3000), cols=st.integers(2, 66), seed=st.integers(0, 2**31))
def test_split_time_gives_the_columns_contiguous(rows: int, cols: int, seed: int) -> None:
    arr = np.random.default_rng(seed).normal(size=(rows, cols))
    want_t, want_q = arr[:, 0].copy(), arr[:, 1:].copy()
    t, q = _split_time(arr)
    np.testing.assert_array_equal(t, want_t)
    np.testing.assert_array_equal(q, want_q)
    assert q.flags.c_contiguous and t.flags.c_contiguous and q.shape == (rows, cols - 1)


def _dump(q: np.ndarray) -> bytes:
    lines = ["1.5351e+09\t" + "\t".join(f"{v:.4e}" for v in row) for row in q]
    return ("\n".join(lines) + "\n").encode()


@QUICK
@given(rows=st.integers(3, 400), joints=st.integers(1, 9), where=st.floats(0, 1), col=st.integers(0, 8),
       bad=st.sampled_from(["nan", "inf", "-inf", "1e3", "-40"]), seed=st.integers(0, 2**31))
def test_a_bad_value_is_named_by_line_and_joint_on_both_paths(
    tmp_path_factory: pytest.TempPathFactory, rows: int, joints: int, where: float, col: int, bad: str, seed: int,
) -> None:
    """NaN/inf and angles beyond four turns, found without a mask of q, still name their line and joint."""
    q = np.random.default_rng(seed).uniform(-3, 3, size=(rows, joints))
    r, c = min(rows - 1, int(where * rows)), col % joints
    text = _dump(q).decode().splitlines()
    fields = text[r].split("\t")
    fields[1 + c] = bad
    text[r] = "\t".join(fields)
    data = ("# a comment line first\n" + "\n".join(text) + "\n").encode()
    path = tmp_path_factory.mktemp("sl") / "x.txt"
    path.write_bytes(data)
    what = "finite number" if bad in ("nan", "inf", "-inf") else "four turns"
    for read in (lambda: read_recording(path), lambda: read_bytes("x.txt", data)):
        with pytest.raises(RecordingError) as err:
            read()
        name = WAM_JOINT_NAMES[c] if joints == 7 else f"q{c + 1}"
        assert f"line {r + 2}, joint {name!r}" in str(err.value)
        assert what in str(err.value)


def test_a_good_dump_reads_the_same_from_path_and_bytes(tmp_path: Path) -> None:
    q = np.round(np.random.default_rng(1).uniform(-2, 2, size=(2000, 7)), 4)
    data = _dump(q)
    path = tmp_path / "s.txt"
    path.write_bytes(data)
    with pytest.warns(UserWarning, match="assumed a sample rate of 500 Hz"):
        a = read_recording(path)
    with pytest.warns(UserWarning, match="assumed a sample rate of 500 Hz"):
        b = read_bytes("s.txt", data)
    np.testing.assert_array_equal(a.q, q)
    np.testing.assert_array_equal(b.q, q)
    assert a.q.flags.c_contiguous and a.joint_names == b.joint_names and a.n_samples == 2000


@pytest.mark.parametrize("extra", [0, 3, 24, 25, 1000])
def test_speed_in_blocks_equals_the_whole_stream(extra: int) -> None:
    """Every sample's speed is the whole stream's (bit for bit), across block edges and a short last block."""
    n = 2 * _SPEED_BLOCK + extra
    q = np.cumsum(np.random.default_rng(extra).normal(size=(n, 3)), axis=0) * 1e-3
    w = _sg_window(0.05, 1 / 500)
    v = savgol_filter(q, w, 2, deriv=1, delta=1 / 500, axis=0, mode="interp")
    np.testing.assert_array_equal(speed_of(q, 500.0), np.sqrt(np.einsum("ij,ij->i", v, v)))


def _defective(rows: int, cols: int, seed: int, defect: str, where: float) -> bytes:
    """An SL dump of ``rows`` x ``cols`` with one defect (or none) at about ``where`` of the way down."""
    rng = np.random.default_rng(seed)
    lines = ["\t".join(f"{v:.4e}" for v in row) for row in rng.uniform(-2, 2, size=(rows, cols))]
    lines[0] = f"{0.0:.4e}" + lines[0][lines[0].index("\t"):] if cols > 1 else lines[0]
    r = min(rows - 1, int(where * rows))
    if defect == "word":
        lines[r] = lines[r].replace("e", "x", 1)
    elif defect == "ragged":
        lines[r] = lines[r] + "\t1.0"
    elif defect == "comma-first":
        lines[0] = lines[0].replace("\t", ",")
    elif defect == "comments":
        lines[r : r] = ["# a comment", "", "   ", "# température (°)"]
    elif defect == "nan":
        lines[r] = "nan\t" + lines[r].split("\t", 1)[-1] if cols > 1 else "nan"
    text = "\n".join(lines) + "\n"
    if defect == "crlf":
        text = text.replace("\n", "\r\n")
    raw = text.encode("utf-8")
    if defect == "bom":
        raw = b"\xef\xbb\xbf" + raw
    if defect == "bad-byte":
        cut = raw.index(b"\n", min(len(raw) - 1, int(where * len(raw)))) + 1
        raw = raw[:cut] + b"\xff\n" + raw[cut:]
    return raw


def _outcome(data: bytes, block: int) -> tuple[str, object]:
    from app.data.formats.sl import _read_sl

    try:
        t, q, lines = _read_sl("x.txt", data, block=block)
    except RecordingError as exc:
        return "error", str(exc)
    return "ok", (t.tobytes(), q.shape, q.tobytes(), [lines[k] for k in range(len(lines))])


@QUICK
@given(rows=st.integers(1, 60), cols=st.integers(1, 5), seed=st.integers(0, 2**31), where=st.floats(0, 1),
       defect=st.sampled_from(["none", "word", "ragged", "comma-first", "comments", "nan", "crlf", "bom",
                               "bad-byte"]),
       block=st.integers(1, 400))
def test_blocks_read_as_the_whole_file_does(rows: int, cols: int, seed: int, where: float, defect: str,
                                            block: int) -> None:
    """Block by block (any block size) gives the whole-file parser's table, line numbers and messages."""
    data = _defective(rows, cols, seed, defect, where)
    assert _outcome(data, block) == _outcome(data, 1 << 30)


@pytest.mark.parametrize("how", ["path", "bytes"])
def test_a_bad_value_deep_in_a_large_file_is_named_by_its_line(tmp_path: Path, how: str) -> None:
    """Past the first blocks (≈ 3 MB): the line of a NaN and of time going backwards, counted across blocks."""
    rows = 40_000
    q = np.random.default_rng(3).uniform(-1, 1, size=(rows, 7))
    lines = [f"{0.002 * k:.6f}\t" + "\t".join(f"{v:.4e}" for v in row) for k, row in enumerate(q)]
    lines[20_000:20_000] = ["# a comment", "", "# another"]  # 3 lines that are not rows
    nan_row, back_row = 35_000, 38_000
    bad = lines.copy()
    fields = bad[nan_row + 3].split("\t")
    fields[3] = "nan"
    bad[nan_row + 3] = "\t".join(fields)
    data = ("\r\n".join(bad) + "\r\n").encode()
    path = tmp_path / "long.txt"
    path.write_bytes(data)
    read = (lambda: read_recording(path)) if how == "path" else (lambda: read_bytes("long.txt", data))
    with pytest.raises(RecordingError, match=f"line {nan_row + 4}, joint 'j3_upper_arm_twist': NaN"):
        read()
    back = lines.copy()
    back[back_row + 3] = f"{0.001:.6f}" + back[back_row + 3][back[back_row + 3].index("\t"):]
    data = ("\n".join(back) + "\n").encode()
    path.write_bytes(data)
    with pytest.raises(RecordingError, match=f"line {back_row + 4}, column 1 \\(time\\): time goes backwards"):
        read_recording(path) if how == "path" else read_bytes("long.txt", data)
