"""Curation in the store (issue 10): trim, flag + note, named sets across
recordings, run name/note/pin, and undoable deletes (real SQLite files)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from app.store import SCHEMA_VERSION, Store
from app.store.schema import MIGRATIONS
from tests.test_store import make_primitive, make_recording


@pytest.fixture
def store(tmp_path: Path) -> Store:
    with Store(tmp_path / "s.sqlite") as s:
        yield s


def test_trim_moves_one_window_and_never_the_recording(store: Store) -> None:
    rec_id = store.add_recording(make_recording(n=300))
    a, b = store.add_demonstrations(rec_id, [(0, 100), (100, 200)])
    before = store.get_recording(rec_id)
    store.trim_demonstration(a, 10, 150)  # longer than its neighbour now: windows differ in length
    infos = {d.id: d for d in store.list_demonstrations(rec_id)}
    assert (infos[a].start, infos[a].stop, infos[a].n_samples) == (10, 150, 140)
    assert (infos[b].start, infos[b].stop) == (100, 200)
    demo = store.get_demonstration(a)
    assert demo.q.shape[0] == 140 and demo.t[0] == 0.0
    assert np.array_equal(demo.q, before.q[10:150])
    after = store.get_recording(rec_id)
    assert np.array_equal(after.q, before.q) and np.array_equal(after.t, before.t)
    for bad in ((-1, 50), (10, 301), (50, 52), (60, 40)):
        with pytest.raises(ValueError, match=f"demonstration {a}: window"):
            store.trim_demonstration(a, *bad)
    assert store.list_demonstrations(rec_id)[0].start == 10  # unchanged by the refused trims
    with pytest.raises(KeyError):
        store.trim_demonstration(9999, 0, 10)


def test_flag_and_note_and_sets_across_recordings(store: Store) -> None:
    r1 = store.add_recording(make_recording(seed=1), name="serve_1.txt")
    r2 = store.add_recording(make_recording(seed=2), name="serve_2.txt")
    (d1,) = store.add_demonstrations(r1, [(0, 100)])
    d2, d3 = store.add_demonstrations(r2, [(0, 80), (100, 260)])
    store.flag_demonstration(d2, "reject", "ball missed")
    store.flag_demonstration(d1, "keep")
    info = {d.id: d for d in store.list_demonstrations()}
    assert (info[d2].flag, info[d2].note) == ("reject", "ball missed")
    assert (info[d1].flag, info[d1].note, info[d3].flag) == ("keep", "", None)
    assert info[d3].recording_name == "serve_2.txt" and info[d3].recording_samples == 300
    store.note_demonstration(d2, "ball missed, late swing")
    assert {d.id: d for d in store.list_demonstrations()}[d2].flag == "reject"  # the note leaves the flag
    with pytest.raises(ValueError, match="flag must be one of"):
        store.flag_demonstration(d1, "maybe")

    sid = store.create_set("good serves", [d3, d1, d2])
    s = store.get_set(sid)
    assert s.name == "good serves" and s.demo_ids == (d3, d1, d2)  # the user's order, two recordings
    assert store.set_demo_ids(sid) == [d3, d1]  # rejected ones left out ...
    assert store.set_demo_ids(sid, include_rejected=True) == [d3, d1, d2]  # ... unless asked for
    with pytest.raises(ValueError, match="exists already"):
        store.create_set("good serves", [d1])
    with pytest.raises(ValueError, match=r"no demonstration with id\(s\) \[777\]"):
        store.create_set("other", [d1, 777])
    assert [x.name for x in store.list_sets()] == ["good serves"]  # the refused one wrote nothing
    store.set_members(sid, [d1])
    store.rename_set(sid, "only one")
    assert store.get_set(sid).demo_ids == (d1,) and store.get_set(sid).name == "only one"
    # a demonstration deleted leaves its sets
    store.set_members(sid, [d1, d3])
    store.delete_demonstration(d3)
    assert store.get_set(sid).demo_ids == (d1,)


def test_every_delete_can_be_undone_with_its_ids(store: Store) -> None:
    rec_id = store.add_recording(make_recording(n=300), name="session")
    d1, d2 = store.add_demonstrations(rec_id, [(0, 100), (100, 200)])
    store.flag_demonstration(d2, "keep", "nice")
    sid = store.create_set("pair", [d1, d2])
    run_id = store.create_run("lsdp", 0.1, 2.7e-6, [d1], {})
    store.save_primitive(run_id, make_primitive())
    store.rename_run(run_id, "baseline")
    store.note_run(run_id, "first try")
    store.pin_run(run_id)
    original = store.get_recording(rec_id)

    store.delete_recording(rec_id)  # takes its demonstrations and their set memberships along
    assert store.list_recordings() == [] and store.get_set(sid).demo_ids == ()
    assert store.list_trash()[0].kind == "recording" and "session" in store.list_trash()[0].label
    back = store.undo_delete()
    assert back.kind == "recording" and store.list_trash() == []
    rec = store.get_recording(rec_id)
    assert np.array_equal(rec.q, original.q) and np.array_equal(rec.t, original.t)
    assert np.array_equal(rec.balls, original.balls)
    info = {d.id: d for d in store.list_demonstrations(rec_id)}
    assert set(info) == {d1, d2} and (info[d2].flag, info[d2].note) == ("keep", "nice")
    assert store.get_set(sid).demo_ids == (d1, d2)

    store.delete_run(run_id)
    assert store.list_runs() == [] and store.list_primitives() == []
    store.undo_delete()
    run = store.get_run(run_id)
    assert (run.name, run.note, run.pinned) == ("baseline", "first try", True)
    assert store.primitive_for_run(run_id) == make_primitive()

    store.delete_set(sid)
    store.delete_demonstration(d1)
    assert [t.kind for t in store.list_trash()] == ["demonstration", "set"]  # newest first
    store.undo_delete()  # the demonstration
    store.undo_delete()  # then the set, with both members
    assert store.get_set(sid).demo_ids == (d1, d2)
    with pytest.raises(KeyError, match="nothing deleted"):
        store.undo_delete()
    store.delete_run(run_id)
    assert store.purge_trash() == 1 and store.list_trash() == []


def test_undo_refuses_what_no_longer_fits(store: Store) -> None:
    rec_id = store.add_recording(make_recording(n=300))
    (d1,) = store.add_demonstrations(rec_id, [(0, 100)])
    store.delete_demonstration(d1)
    store.delete_recording(rec_id)
    with pytest.raises(ValueError, match="cannot undo the delete of demonstration"):
        store.undo_delete(store.list_trash()[1].id)  # the demonstration, whose recording is gone
    # ... is refused in one piece: nothing half-restored, the entry stays
    assert len(store.list_trash()) == 2
    store.undo_delete()  # the recording first,
    store.undo_delete()  # then its demonstration fits again
    assert [d.id for d in store.list_demonstrations(rec_id)] == [d1]


def test_version_1_store_migrates_to_curation(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    with Store(path, _migrations=MIGRATIONS[:1]) as old:
        rec_id = old.add_recording(make_recording())
        (demo_id,) = old.add_demonstrations(rec_id, [(0, 50)])
        run_id = old.create_run("lsdp", 0.1, 1e-6, [demo_id], {})
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    conn.close()
    with Store(path) as s:
        assert s.schema_version == SCHEMA_VERSION == len(MIGRATIONS)
        d = s.list_demonstrations()[0]
        assert (d.id, d.flag, d.note) == (demo_id, None, "")
        r = s.get_run(run_id)
        assert (r.name, r.note, r.pinned) == ("", "", False)
        assert s.list_sets() == [] and s.list_trash() == []
