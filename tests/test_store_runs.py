"""Store side of the review loop's speed and of partial models (issue 10):
cached Table-1 numbers per run, light listings, training vs analysis runs."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from app.store import ANALYSIS_METHODS, SCHEMA_VERSION, Store
from app.store.schema import MIGRATIONS
from tests.test_store import make_primitive, make_recording


@pytest.fixture
def store(tmp_path: Path) -> Store:
    with Store(tmp_path / "s.sqlite") as s:
        yield s


def _done(store: Store, method: str, demo_ids: list[int], history: list | None = None) -> int:
    rid = store.create_run(method, 0.1, 1e-6, demo_ids, {})
    store.save_primitive(rid, make_primitive())
    store.update_run(rid, status="done", history=history or [])
    return rid


def test_metrics_merge_per_demonstration_and_survive_a_reopen(store: Store, tmp_path: Path) -> None:
    rec = store.add_recording(make_recording())
    d1, d2 = store.add_demonstrations(rec, [(0, 40), (40, 80)])
    rid = _done(store, "clsdp", [d1, d2])
    assert store.get_run(rid).metrics == {}
    v = store.data_version
    store.set_run_metrics({rid: {d1: {"start": 0, "stop": 40, "residual_norm": 0.5}}})
    store.set_run_metrics({rid: {d2: {"start": 40, "stop": 80, "none": True}}, 999: {d1: {"start": 0}}})
    assert store.data_version > v  # other views see the numbers
    m = store.get_run(rid).metrics
    assert m == {str(d1): {"start": 0, "stop": 40, "residual_norm": 0.5},
                 str(d2): {"start": 40, "stop": 80, "none": True}}
    # a newer window's numbers replace that demonstration's entry only
    store.set_run_metrics({rid: {d1: {"start": 5, "stop": 40, "residual_norm": 0.25}}})
    path = store.path
    store.close()
    with Store(path) as again:
        m = again.list_runs()[0].metrics
        assert m[str(d1)]["start"] == 5 and m[str(d2)]["none"] is True


def test_light_listing_and_training_vs_analysis_runs(store: Store) -> None:
    rec = store.add_recording(make_recording())
    (d1,) = store.add_demonstrations(rec, [(0, 60)])
    train = _done(store, "lsdp", [d1], history=[{"iteration": k, "cost": 1.0 / (k + 1)} for k in range(50)])
    sweep = _done(store, "sweep", [d1], history=[{"kind_of_entry": "sweep row"}] * 100)
    check = _done(store, "ranking-stability", [d1])
    assert set(ANALYSIS_METHODS) == {"sweep", "ranking-stability"}
    full = store.list_runs()
    assert [len(r.history) for r in full] == [50, 100, 0]
    light = store.list_runs(history=False)
    assert [r.history for r in light] == [[], [], []]
    # everything else is the same
    assert [(r.id, r.method, r.status, r.primitive_id, r.metrics) for r in light] == [
        (r.id, r.method, r.status, r.primitive_id, r.metrics) for r in full]
    assert [r.id for r in store.list_runs(kind="training")] == [train]
    assert [r.id for r in store.list_runs("done", kind="analysis", history=False)] == [sweep, check]
    assert [r.kind for r in full] == ["training", "analysis", "analysis"]
    with pytest.raises(ValueError, match="kind must be"):
        store.list_runs(kind="sweeps")
    # the newest *training* run is the latest run, though both analyses are newer and have primitives
    assert store.latest_training_run(d1) == train
    assert store.latest_training_run(d1 + 100) is None
    newer = _done(store, "ridge", [d1])
    assert store.latest_training_run(d1) == newer


def test_a_cancelled_run_with_a_primitive_is_partial(store: Store) -> None:
    rec = store.add_recording(make_recording())
    (d1,) = store.add_demonstrations(rec, [(0, 60)])
    rid = store.create_run("lsdp", 0.1, 1e-6, [d1], {})
    store.update_run(rid, status="running")
    store.save_primitive(rid, make_primitive())
    store.update_run(rid, status="cancelled", error="cancelled by the user; partial model kept")
    run = store.get_run(rid)
    assert run.is_partial and run.primitive_id is not None
    plain = store.create_run("lsdp", 0.1, 1e-6, [d1], {})
    store.update_run(plain, status="cancelled")
    assert not store.get_run(plain).is_partial
    assert store.latest_training_run(d1) is None  # a partial model is never "the latest run"


def test_version_2_store_gains_the_metrics_column(tmp_path: Path) -> None:
    path = tmp_path / "v2.sqlite"
    with Store(path, _migrations=MIGRATIONS[:2]) as old:
        rec = old.add_recording(make_recording())
        (d1,) = old.add_demonstrations(rec, [(0, 60)])
        rid = old.create_run("lsdp", 0.1, 1e-6, [d1], {})
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 2
    conn.close()
    with Store(path) as s:
        assert s.schema_version == SCHEMA_VERSION >= 3
        assert s.get_run(rid).metrics == {} and s.list_runs(history=False)[0].id == rid


def test_listings_are_parsed_once_per_change_and_see_every_writer(store: Store, tmp_path: Path) -> None:
    """The light listings are kept until the next write, by this Store, another
    connection or a transaction, and never show a rolled-back write."""
    rec = store.add_recording(make_recording())
    d1, d2 = store.add_demonstrations(rec, [(0, 40), (40, 80)])
    a, b = _done(store, "lsdp", [d1]), _done(store, "ridge", [d2])
    first = store.list_runs(history=False)
    again = store.list_runs(history=False)
    assert [r.id for r in again] == [a, b] and all(x is y for x, y in zip(first, again, strict=True))
    store.pin_run(a, True)  # a write here: a's row is read again, b's kept as parsed
    after = store.list_runs(history=False)
    assert after[0].pinned and after[0] is not first[0] and after[1] is first[1]
    assert store.latest_training_run(d1) == a and store.get_run(a, history=False).pinned
    with Store(tmp_path / "s.sqlite") as other:  # another connection (a worker, another process)
        other.rename_run(b, "from the worker")
        c = other.create_run("lsdp", 0.1, 1e-6, [d1], {})
        other.save_primitive(c, make_primitive())
        other.update_run(c, status="done")
        other.flag_demonstration(d2, "reject", "shaky")
    assert store.get_run(b, history=False).name == "from the worker"
    assert [r.id for r in store.list_runs("done", history=False, kind="training")] == [a, b, c]
    assert store.latest_training_run(d1) == c
    assert [(d.id, d.flag, d.note) for d in store.list_demonstrations(rec)][1] == (d2, "reject", "shaky")
    with pytest.raises(RuntimeError), store.transaction():
        store.rename_recording(rec, "inside")
        assert store.list_recordings()[0].name == "inside"  # the transaction's own write
        raise RuntimeError("roll back")
    assert store.list_recordings()[0].name != "inside"
    store.delete_run(c)
    assert [r.id for r in store.list_runs(history=False)] == [a, b] and store.latest_training_run(d1) == a
    with pytest.raises(KeyError):
        store.get_run(c)
