"""Executions in the store (schema v4): a recording linked to its primitive, commanded kept, undoable delete."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from app.data.recording import Recording
from app.store import Store
from app.store.schema import MIGRATIONS, migrate, user_version


def _rec(n: int = 50) -> Recording:
    t = np.arange(n) / 500.0
    q = np.outer(np.sin(t), np.arange(1, 4))
    return Recording(t=t, q=q, joint_names=("a", "b", "c"), sample_rate=500.0, source="sim", name="exec 1")


def test_execution_round_trip_and_delete_undo(tmp_path) -> None:
    store = Store(tmp_path / "s.db")
    rec = _rec()
    q_cmd = rec.q + 1e-3
    phase = np.repeat(np.array([0, 1, 2], dtype=np.int8), [10, 30, 10])
    eid, rid = store.add_execution(rec, primitive_id=None, q_cmd=q_cmd, phase=phase, speed=0.5, target="sim",
                                   status="done", method="lsdp", effort=np.ones_like(rec.q),
                                   metrics={"rms": 1e-3})
    got = store.get_execution(eid)
    np.testing.assert_array_equal(got.q_cmd, q_cmd)
    np.testing.assert_array_equal(got.phase, phase)
    assert (got.recording_id, got.speed, got.status, got.metrics) == (rid, 0.5, "done", {"rms": 1e-3})
    np.testing.assert_array_equal(store.get_recording(rid).q, rec.q)  # playable like any recording
    assert store.execution_for_recording(rid).id == eid
    assert [e.id for e in store.list_executions()] == [eid]
    store.delete_recording(rid)
    assert store.list_executions() == []
    store.undo_delete()
    assert store.execution_for_recording(rid).id == eid
    with pytest.raises(ValueError, match="must match"):
        store.add_execution(rec, primitive_id=None, q_cmd=q_cmd[:5], phase=phase, speed=1.0, target="sim",
                            status="done")
    assert len(store.list_recordings()) == 1  # the refused one left no recording behind


def test_a_v3_store_is_migrated_keeping_its_data(tmp_path) -> None:
    path = tmp_path / "old.db"
    conn = sqlite3.connect(path, isolation_level=None)
    migrate(conn, where=str(path), migrations=MIGRATIONS[:3])
    conn.execute("INSERT INTO recordings (name, sample_rate, n_samples, n_joints, joint_names, t, q, created) "
                 "VALUES ('old', 500, 0, 0, '[]', x'', x'', 0)")
    conn.close()
    store = Store(path)
    assert [r.name for r in store.list_recordings()] == ["old"]
    assert store.list_executions() == []
    with sqlite3.connect(path) as c:
        assert user_version(c) == len(MIGRATIONS) == 4
