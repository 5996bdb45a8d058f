"""A store whose text is not UTF-8 (a damaged file) gives a StoreError naming the file
(a listing leaves the unreadable row out, warns naming it, and lists the rest)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from app.data.recording import Recording
from app.store import Store, StoreError
from app.store.base import StoreWarning


def _store_with_bad_text(path: Path) -> None:
    with Store(path) as s:
        t = np.arange(50) * 0.01
        for name in ("damaged", "fine"):
            s.add_recording(Recording(t=t, q=np.zeros((50, 2)), joint_names=("a", "b"), sample_rate=100.0,
                                      name=name))
    conn = sqlite3.connect(path)
    conn.execute("UPDATE recordings SET name = CAST(X'80ff' AS TEXT) WHERE id = 1")
    conn.commit()
    conn.close()


def test_undecodable_text_in_a_table_is_a_store_error_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _store_with_bad_text(path)
    with Store(path) as s:
        with pytest.warns(StoreWarning, match="recordings row 1 is damaged") as seen:
            listed = s.list_recordings()
        assert str(path) in str(seen[0].message)
        assert [r.name for r in listed] == ["fine"]        # the rest of the table still reads
        assert ("recordings", 1) in s.damaged
        with pytest.raises(StoreError, match=str(path)) as info:
            s.get_recording(1)
        assert "damaged" in str(info.value)
        assert s.get_recording(2).name == "fine"
        s.list_runs()                      # the rest of the store still reads


def test_undecodable_schema_text_is_refused_at_open(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path):
        pass
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA writable_schema = ON")
    conn.execute("UPDATE sqlite_master SET sql = CAST(X'80ff' AS TEXT) WHERE name = 'meta'")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match=str(path)):
        with Store(path) as s:
            s.list_runs()


def test_publish_takes_training_runs_only(tmp_path: Path) -> None:
    """`lsdp publish` without run ids hands off trained primitives, not analysis runs' results."""
    from app.core.lsdp import LSDP
    from app.export.publish import runs_from_store

    t = np.linspace(0.0, 1.0, 200)
    q = np.column_stack([np.sin(2 * np.pi * t), np.cos(3 * t)])
    prim = LSDP(compute_ranking=False).fit(t, q).primitive_
    with Store(tmp_path / "s.sqlite") as s:
        rec = s.add_recording(Recording(t=t, q=q, joint_names=("a", "b"), sample_rate=200.0, name="m"))
        (demo,) = s.add_demonstrations(rec, [(0, 200)])
        ids = {}
        for method in ("lsdp", "ranking-stability"):
            rid = s.create_run(method, 0.1, 0.0, [demo], {})
            s.save_primitive(rid, prim)
            s.update_run(rid, status="done")
            ids[method] = rid
        published = runs_from_store(s)
    assert [p.key for p in published] == [f"run-{ids['lsdp']}"]
