"""The built-in teach-in session (app.data.synthetic)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.data.formats import WAM_JOINT_NAMES
from app.data.synthetic import LAB_LOWER, LAB_UPPER, SESSION_MOVES, quantise, teach_in_session

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def session():
    return teach_in_session(0)


def _velocity(q: np.ndarray, dt: float = 0.002) -> np.ndarray:
    from scipy.signal import savgol_filter

    return savgol_filter(q, 25, 2, deriv=1, delta=dt, axis=0)


def test_shape_rate_names(session) -> None:
    assert session.q.shape == (30000, 7)
    assert session.sample_rate == 500.0
    np.testing.assert_allclose(np.diff(session.t), 0.002)
    assert session.t[0] == 0.0
    assert session.joint_names == WAM_JOINT_NAMES
    assert session.source == "synthetic"
    assert np.all(np.isfinite(session.q))


def test_joint_names_are_the_robots() -> None:
    meta = REPO / "robots" / "wam7" / "robot.json"
    if not meta.is_file():
        pytest.skip("robots/wam7/robot.json not there")
    assert tuple(json.loads(meta.read_text())["joint_names"]) == WAM_JOINT_NAMES


def test_deterministic_and_seeded(session) -> None:
    again = teach_in_session(0)
    np.testing.assert_array_equal(session.q, again.q)
    other = teach_in_session(1)
    assert not np.array_equal(session.q, other.q)
    assert other.q.shape == session.q.shape


def test_moves_layout() -> None:
    assert len(SESSION_MOVES) >= 6
    for a, b in zip(SESSION_MOVES, SESSION_MOVES[1:], strict=False):
        assert b.start > a.stop + 3.0  # rests (and slow repositioning) between serves
    for m in SESSION_MOVES:
        assert m.start_index == round(m.start * 500) and m.stop_index == round(m.stop * 500)
        assert 0.8 <= m.stop - m.start <= 1.0
    assert SESSION_MOVES[-1].stop < 60.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_within_lab_limits(seed: int) -> None:
    q = teach_in_session(seed).q
    assert np.all(q >= LAB_LOWER + 0.05) and np.all(q <= LAB_UPPER - 0.05)


def test_serves_are_realistic(session) -> None:
    v = _velocity(session.q)
    starts = []
    for m in SESSION_MOVES:
        seg = v[m.start_index : m.stop_index]
        peak = np.abs(seg).max(axis=0)
        assert 2.0 <= peak.max() <= 5.0, peak
        assert np.sum(peak >= 2.0) >= 3  # several joints take part
        # the fastest wrist joint peaks in the last half of the serve (the flick)
        wrist = np.abs(seg[:, 4:7]).max(axis=1)
        assert np.argmax(wrist) > 0.5 * seg.shape[0]
        # shoulder swing and elbow move substantially
        span = np.ptp(session.q[m.start_index : m.stop_index], axis=0)
        assert span[0] > 0.2 and span[1] > 0.2 and span[3] > 0.3
        starts.append(session.q[m.start_index])
    starts = np.array(starts)
    dist = np.linalg.norm(starts[:, None] - starts[None], axis=2)
    assert np.all(dist[np.triu_indices(len(starts), 1)] > 0.1)  # different start postures


def test_rests_are_quiet_and_slow_moves_slower(session) -> None:
    speed = np.linalg.norm(_velocity(session.q), axis=1)
    inside = np.zeros(speed.size, dtype=bool)
    for m in SESSION_MOVES:
        inside[m.start_index - 15 : m.stop_index + 15] = True
    assert speed[~inside].max() < 1.0  # repositioning is slow
    before_first = speed[100 : SESSION_MOVES[0].start_index - 20]
    assert np.median(before_first) < 0.05  # at rest: noise and tremor only
    assert before_first.std() > 0  # ... but there is noise
    serves = [speed[m.start_index : m.stop_index].max() for m in SESSION_MOVES]
    assert min(serves) > 4 * speed[~inside].max()


def test_quantised_like_the_dumps(session) -> None:
    q = session.q
    np.testing.assert_array_equal(quantise(q), q)
    text = np.array([float(f"{x:.4e}") for x in q[::997].ravel()])
    np.testing.assert_array_equal(text, q[::997].ravel())
    assert quantise(np.array([0.0, 1.23456789, -0.000123456]))[2] == pytest.approx(-0.00012346, abs=0)
