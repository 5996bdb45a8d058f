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
