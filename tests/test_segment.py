"""Segmentation of continuous streams (app.data.segment)."""

from __future__ import annotations

import numpy as np
import pytest

from app.data.recording import Recording
from app.data.segment import SegmentationError, find_movements, joint_speed, segment
from app.data.synthetic import SESSION_MOVES, _minjerk, teach_in_session


@pytest.fixture(scope="module")
def session() -> Recording:
    return teach_in_session(0)


def _overlap(a: tuple[int, int], b: tuple[int, int]) -> int:
    return max(0, min(a[1], b[1]) - max(a[0], b[0]))


@pytest.mark.parametrize("seed", [0, 1])
def test_finds_the_session_moves_where_they_were_put(seed: int) -> None:
    rec = teach_in_session(seed)
    moves = find_movements(rec, len(SESSION_MOVES))
    assert len(moves) == len(SESSION_MOVES)
    for found, put in zip(moves, SESSION_MOVES, strict=True):
        assert abs(found.onset - put.start_index) <= 25  # 50 ms
        assert abs(found.offset - put.stop_index) <= 50  # the min-jerk tails are below the noise
        assert found.stop - found.start == 500
        assert found.start <= put.start_index and found.stop >= put.stop_index - 20
        assert found.start <= found.peak < found.stop


def test_segment_returns_demonstrations_pointing_back(session: Recording) -> None:
    demos = segment(session, 8, recording_id=42)
    assert [d.start for d in demos] == sorted(d.start for d in demos)
    for d in demos:
        assert d.n_samples == 500 and d.stop - d.start == 500
        assert d.t[0] == 0.0 and d.t[-1] == pytest.approx(0.998)
        np.testing.assert_array_equal(d.q, session.q[d.start : d.stop])
        assert d.joint_names == session.joint_names
        assert d.recording_id == 42 and d.source == "synthetic"


def test_deterministic(session: Recording) -> None:
    a = [(d.start, d.stop) for d in segment(session, 6)]
    b = [(d.start, d.stop) for d in segment(teach_in_session(0), 6)]
    assert a == b


def test_fewest_fastest_first(session: Recording) -> None:
    """Asking for fewer movements gives the fastest ones."""
    all_moves = find_movements(session, 8)
    top3 = find_movements(session, 3)
    fastest = sorted(all_moves, key=lambda m: -m.peak_speed)[:3]
    assert sorted(m.peak for m in top3) == sorted(m.peak for m in fastest)


def test_duration_and_gap_parameters(session: Recording) -> None:
    demos = segment(session, 8, duration=1.5, min_gap=2.0)
    for d, put in zip(demos, SESSION_MOVES, strict=True):
        assert d.n_samples == 750
        assert d.start <= put.start_index and d.stop >= put.stop_index


def test_too_few_movements_is_a_clear_error(session: Recording) -> None:
    with pytest.raises(SegmentationError, match=r"synthetic: found \d+ movements .* asked for 20"):
        segment(session, 20)
    still = Recording(t=0.002 * np.arange(3000), q=np.zeros((3000, 7)), joint_names=tuple("abcdefg"),
                      sample_rate=500.0, source="still.npz")
    with pytest.raises(SegmentationError, match="still.npz: found 0 movements"):
        segment(still, 1)
    assert issubclass(SegmentationError, ValueError)


def test_bad_parameters(session: Recording) -> None:
    with pytest.raises(ValueError, match="positive integer"):
        segment(session, 0)
    with pytest.raises(ValueError, match="duration"):
        segment(session, 1, duration=-1)
    with pytest.raises(ValueError, match="threshold"):
        segment(session, 1, threshold=2.0)
    short = Recording(t=0.002 * np.arange(100), q=np.zeros((100, 2)), joint_names=("a", "b"),
                      sample_rate=500.0, source="short.csv")
    with pytest.raises(SegmentationError, match="short.csv: .* shorter than the 1 s window"):
        segment(short, 1)


def test_joint_speed_of_a_ramp() -> None:
    t = 0.01 * np.arange(200)
    q = np.column_stack([3.0 * t, 4.0 * t])
    rec = Recording(t=t, q=q, joint_names=("a", "b"), sample_rate=100.0)
    np.testing.assert_allclose(joint_speed(rec), 5.0, rtol=1e-9)
    np.testing.assert_allclose(joint_speed(rec, smooth=0), 5.0, rtol=1e-9)
    assert joint_speed(rec).shape == (200,)


def _stream_of_serves(serves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[Recording, list[tuple[int, int]]]:
    """The real serves joined by rests and slow 3 s repositioning moves, with encoder noise."""
    rng = np.random.default_rng(0)
    ramp = _minjerk(np.linspace(0.0, 1.0, 1500))[:, None]
    parts = [np.repeat(serves[0][1][:1], 750, axis=0)]
    where = []
    k = 750
    for j, (_, q) in enumerate(serves):
        where.append((k, k + q.shape[0]))
        nxt = serves[j + 1][1][0] if j + 1 < len(serves) else q[-1]
        parts += [q, np.repeat(q[-1:], 250, axis=0), q[-1] + (nxt - q[-1]) * ramp, np.repeat(nxt[None], 250, axis=0)]
        k += q.shape[0] + 2000
    stream = np.vstack(parts) + rng.normal(0.0, 3e-5, size=(k, serves[0][1].shape[1]))
    rec = Recording(t=np.arange(k) / 500.0, q=stream, joint_names=tuple(f"q{i + 1}" for i in range(stream.shape[1])),
                    sample_rate=500.0, source="serves-stream")
    return rec, where


def test_real_serves_stream_windows_contain_the_serves(serves: list[tuple[np.ndarray, np.ndarray]]) -> None:
    rec, where = _stream_of_serves(serves)
    demos = segment(rec, len(serves), duration=1.2)
    for d, (a, b) in zip(demos, where, strict=True):
        assert d.start <= a and d.stop >= b, (d.start, d.stop, a, b)
    # with the paper's 1.0 s windows (as long as the serves) nearly all of each serve is inside
    demos = segment(rec, len(serves))
    for d, (a, b) in zip(demos, where, strict=True):
        assert _overlap((d.start, d.stop), (a, b)) >= 0.9 * (b - a)
