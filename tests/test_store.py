"""The session store on real SQLite files: round trips, reopen, migrations, errors, threads."""

from __future__ import annotations

import json
import sqlite3
import threading
from pathlib import Path

import numpy as np
import pytest

from app.core.model.primitive import Primitive
from app.data.recording import Recording
from app.store import (
    INTERRUPTED_QUEUED,
    INTERRUPTED_RUNNING,
    SCHEMA_VERSION,
    Store,
    StoreError,
    StoreVersionError,
    default_store_path,
)
from app.store.schema import MIGRATIONS, migrate, run_script, user_version


def make_recording(n: int = 300, joints: int = 7, seed: int = 0, balls: bool = True) -> Recording:
    rng = np.random.default_rng(seed)
    t = 0.002 * np.arange(n)
    q = rng.standard_normal((n, joints))
    q[0, 0] = np.nextafter(1.0, 2.0)  # a value that a text round trip could lose
    q[1, 1] = -0.0
    q[2, 2] = 1e-310  # subnormal
    return Recording(
        t=t,
        q=q,
        joint_names=tuple(f"wam_j{i + 1}" for i in range(joints)),
        sample_rate=500.0,
        source="/data/robot_14.txt",
        name="serve session",
        notes=("assumed 500 Hz",),
        balls=rng.standard_normal((12, 4)) if balls else None,
    )


def make_primitive(n: int = 7, k: int = 4) -> Primitive:
    rng = np.random.default_rng(1)
    centers = np.tile(np.linspace(0.0, 1.0, k), (n, 1))
    return Primitive(
        method="lsdp",
        joint_names=tuple(f"wam_j{i + 1}" for i in range(n)),
        t_start=0.0,
        t_end=1.0,
        lambda1=0.3,
        lambda2=3e-6,
        centers=centers,
        widths=np.full((n, k), 0.01),
        theta=rng.standard_normal((k, n)),
        intercepts=rng.standard_normal((n, 1)),
        coupling="joint",
        metrics={"n_parameters": k * n, "residual_norm": 0.5},
        demonstrations=[{"source": "x", "recording_id": 1, "start": 0, "stop": 300,
                         "n_samples": 300}],
    )


@pytest.fixture
def store(tmp_path: Path):
    with Store(tmp_path / "session.sqlite") as s:
        yield s


def test_default_store_path_is_under_the_user_data_dir() -> None:
    path = default_store_path()
    assert path.name == "session.sqlite"
    assert path.parent.name == "lsdp-studio"


def test_recording_arrays_round_trip_exactly(store: Store) -> None:
    rec = make_recording()
    rec_id = store.add_recording(rec)
    back = store.get_recording(rec_id)
    for name in ("t", "q", "balls"):
        a, b = getattr(rec, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()  # bit for bit, incl. -0.0 and subnormals
    assert back.joint_names == rec.joint_names
    assert back.sample_rate == rec.sample_rate
    assert (back.source, back.name, back.notes) == (rec.source, rec.name, rec.notes)
    # other dtypes and no balls
    rec32 = Recording(t=rec.t.astype(np.float32), q=rec.q.astype(np.float32),
                      joint_names=rec.joint_names, sample_rate=500.0)
    back32 = store.get_recording(store.add_recording(rec32))
    assert back32.q.dtype == np.float32 and np.array_equal(back32.q, rec32.q)
    assert back32.balls is None
    assert back32.name.startswith("recording ")


def test_list_rename_delete_recordings_and_demonstrations(store: Store) -> None:
    r1 = store.add_recording(make_recording(seed=1), name="first")
    r2 = store.add_recording(make_recording(seed=2, balls=False))
    d = store.add_demonstrations(r1, [(0, 100), (100, 250)])
    store.add_demonstrations(r2, [(10, 60)], names=["only"])
    infos = store.list_recordings()
    assert [i.id for i in infos] == [r1, r2]
    assert infos[0].name == "first" and infos[0].n_demonstrations == 2
    assert (infos[0].n_samples, infos[0].n_joints, infos[0].sample_rate) == (300, 7, 500.0)
    assert infos[0].has_balls and not infos[1].has_balls
    demo = store.get_demonstration(d[1])
    rec = store.get_recording(r1)
    assert demo.t[0] == 0.0 and demo.q.shape == (150, 7)
    assert np.array_equal(demo.q, rec.q[100:250])
    assert np.allclose(demo.t, rec.t[100:250] - rec.t[100])
    assert (demo.start, demo.stop, demo.recording_id) == (100, 250, r1)
    assert [x.name for x in store.list_demonstrations(r2)] == ["only"]
    store.rename_recording(r1, "renamed")
    assert store.list_recordings()[0].name == "renamed"
    # accept a new segmentation: old windows replaced atomically
    new = store.replace_demonstrations(r1, [(5, 50), (50, 95), (95, 140)])
    assert [x.id for x in store.list_demonstrations(r1)] == new
    with pytest.raises(ValueError, match=r"window 1 \[50, 400\)"):
        store.replace_demonstrations(r1, [(0, 10), (50, 400)])
    assert [x.id for x in store.list_demonstrations(r1)] == new  # unchanged
    store.delete_recording(r1)  # cascades its demonstrations
    assert [x.recording_id for x in store.list_demonstrations()] == [r2]
    with pytest.raises(KeyError):
        store.get_demonstration(new[0])
    with pytest.raises(KeyError):
        store.get_recording(r1)


def test_set_balls_round_trip_is_transactional(store: Store) -> None:
    rec_id = store.add_recording(make_recording(balls=False))
    assert not store.list_recordings()[0].has_balls
    tb = np.linspace(7.3, 8.5, 40)
    balls = np.column_stack([tb, -0.7 + 0.01 * tb, -2.0 + tb, -0.4 * np.ones_like(tb)])
    version = store.data_version
    store.set_balls(rec_id, balls, note="balls from ball_0.txt")
    assert store.data_version > version
    back = store.get_recording(rec_id)
    assert back.balls is not None and back.balls.tobytes() == balls.tobytes()
    assert back.notes == ("assumed 500 Hz", "balls from ball_0.txt")
    assert store.list_recordings()[0].has_balls
    # bad balls: refused, nothing written
    version = store.data_version
    for bad, match in ((np.zeros((5, 3)), r"shape \(5, 3\); expected \(M, 4\)"),
                       (np.array([[0.0, 1.0, np.nan, 2.0]]), "NaN or inf"),
                       (np.array([["a", "b", "c", "d"]]), "must be numbers")):
        with pytest.raises(ValueError, match=match):
            store.set_balls(rec_id, bad)
    with pytest.raises(KeyError, match="no recording with id 999"):
        store.set_balls(999, balls)
    assert store.data_version == version
    assert store.get_recording(rec_id).balls.tobytes() == balls.tobytes()
    # None removes them
    store.set_balls(rec_id, None)
    assert store.get_recording(rec_id).balls is None and not store.list_recordings()[0].has_balls


def test_bad_input_names_the_field(store: Store) -> None:
    r = store.add_recording(make_recording())
    with pytest.raises(ValueError, match="window 0"):
        store.add_demonstrations(r, [(10, 5)])
    with pytest.raises(ValueError, match="expected"):
        store.add_recording(Recording(t=np.zeros(3), q=np.zeros((4, 2)),
                                      joint_names=("a", "b"), sample_rate=1.0))
    with pytest.raises(ValueError, match=r"demonstration with id\(s\) \[99\]"):
        store.create_run("lsdp", 1.0, 0.0, [99], {})
    with pytest.raises(ValueError, match="lambda1"):
        store.create_run("lsdp", -1.0, 0.0, [], {})
    with pytest.raises(ValueError, match="status"):
        store.update_run(store.create_run("lsdp", 1.0, 0.0, [], {}), status="exploded")
    with pytest.raises(ValueError, match="name must not be empty"):
        store.rename_recording(r, "  ")


def test_runs_and_primitives(store: Store) -> None:
    r = store.add_recording(make_recording())
    (d,) = store.add_demonstrations(r, [(0, 300)])
    run_id = store.create_run("lsdp", 0.3, 3e-6, [d], {"tol": 1e-4, "warm_start_run": None})
    run = store.get_run(run_id)
    assert run.status == "queued" and run.progress == 0 and run.primitive_id is None
    assert run.options == {"tol": 1e-4, "warm_start_run": None}
    assert store.primitive_for_run(run_id) is None
    store.update_run(run_id, status="running", progress=42.0,
                     history=[{"iteration": 1, "cost": 2.0}])
    run = store.get_run(run_id)
    assert run.status == "running" and run.started is not None and run.finished is None
    prim = make_primitive()
    prim_id = store.save_primitive(run_id, prim)
    store.update_run(run_id, status="done", progress=100, timings={"fit": 0.25})
    run = store.get_run(run_id)
    assert run.status == "done" and run.finished is not None and run.primitive_id == prim_id
    assert run.timings == {"fit": 0.25} and run.history == [{"iteration": 1, "cost": 2.0}]
    assert store.primitive_for_run(run_id) == prim
    assert store.get_primitive(prim_id) == prim
    with pytest.raises(ValueError, match="primitive for run"):
        store.save_primitive(run_id, '{"format": "something else"}')
    assert [x.id for x in store.list_runs(status="done")] == [run_id]
    assert store.list_runs(status=("queued", "running")) == []
    store.delete_run(run_id)
    assert store.list_runs() == [] and store.list_primitives() == []


def test_transaction_groups_writes_all_or_nothing(store: Store, tmp_path: Path) -> None:
    prim = make_primitive()
    v0 = store.data_version
    with store.transaction():
        run_id = store.create_run("lsdp", 0.1, 2.7e-6, [], {"source": "upload"})
        store.save_primitive(run_id, prim)
        store.update_run(run_id, status="done", progress=100.0)
        # reads inside the transaction see its writes
        assert store.get_run(run_id).status == "done" and store.primitive_for_run(run_id) == prim
        # a failed write inside it undoes only itself (replace_demonstrations stays atomic)
        rec_id = store.add_recording(make_recording())
        demo_ids = store.add_demonstrations(rec_id, [(0, 10)])
        with pytest.raises(ValueError):
            store.replace_demonstrations(rec_id, [(20, 30), (5, 3)])
        assert [d.id for d in store.list_demonstrations(rec_id)] == demo_ids
        # another connection sees nothing until the commit
        with Store(tmp_path / "session.sqlite", read_only=True) as other:
            assert other.list_runs() == []
    assert store.data_version == v0 + 1
    assert store.get_run(run_id).status == "done" and store.primitive_for_run(run_id) == prim
    n_runs = len(store.list_runs())
    with pytest.raises(RuntimeError):
        with store.transaction():
            store.create_run("lsdp", 0.1, 2.7e-6, [], {})
            raise RuntimeError("interrupted half-way")
    assert len(store.list_runs()) == n_runs and store.data_version == v0 + 1


def test_everything_survives_reopen(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    rec = make_recording()
    prim = make_primitive()
    with Store(path) as s:
        r = s.add_recording(rec)
        demos = s.add_demonstrations(r, [(0, 100), (100, 300)])
        run_id = s.create_run("clsdp", 3.0, 3e-6, demos, {"max_iter": 5})
        s.update_run(run_id, status="done", progress=100, history=[{"iteration": 1}],
                     timings={"total": 1.5})
        s.save_primitive(run_id, prim)
        before = (s.list_recordings(), s.list_demonstrations(), s.list_runs(),
                  s.list_primitives(), s.data_version)
    with Store(path) as s:
        after = (s.list_recordings(), s.list_demonstrations(), s.list_runs(),
                 s.list_primitives(), s.data_version)
        assert after == before
        assert s.get_recording(r).q.tobytes() == rec.q.tobytes()
        assert s.primitive_for_run(run_id) == prim
        assert s.schema_version == SCHEMA_VERSION


def test_data_version_is_bumped_by_every_write_and_seen_by_other_connections(
    tmp_path: Path,
) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path) as a, Store(path) as b:
        v0 = b.data_version
        r = a.add_recording(make_recording())
        assert b.changed_since(v0) and b.data_version == v0 + 1
        v1 = b.data_version
        a.add_demonstrations(r, [(0, 10)])
        a.rename_recording(r, "x")
        assert b.data_version == v1 + 2
        assert not a.changed_since(a.data_version)
        with pytest.raises(ValueError):  # a failed write rolls back and does not bump
            a.add_demonstrations(r, [(0, 10), (5, 1)])
        assert b.data_version == v1 + 2
        assert len(b.list_demonstrations()) == 1


def test_writes_from_another_process_are_seen(tmp_path: Path) -> None:
    import subprocess
    import sys

    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        r = s.add_recording(make_recording(n=20))
        v0 = s.data_version
        code = (
            "import sys; from app.store import Store\n"
            "with Store(sys.argv[1]) as s:\n"
            "    s.add_demonstrations(int(sys.argv[2]), [(0, 10)]); s.rename_recording(int(sys.argv[2]), 'other')\n"
        )
        subprocess.run([sys.executable, "-c", code, str(path), str(r)], check=True,
                       cwd=Path(__file__).resolve().parents[1], timeout=60)
        assert s.data_version == v0 + 2
        assert s.list_recordings()[0].name == "other"
        assert len(s.list_demonstrations(r)) == 1


def test_read_only_store_reads_and_refuses_writes(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        r = s.add_recording(make_recording())
    with Store(path, read_only=True) as ro:
        assert ro.get_recording(r).n_samples == 300
        with pytest.raises(StoreError, match="read-only"):
            ro.rename_recording(r, "x")
    with pytest.raises(StoreError, match="no such store file"):
        Store(tmp_path / "missing.sqlite", read_only=True)


def test_not_a_database_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "notes.sqlite"
    path.write_text("this is a text file, not a database\n" * 50)
    with pytest.raises(StoreError, match=r"notes\.sqlite.*not an lsdp-studio store"):
        Store(path)
    assert path.read_text().startswith("this is a text file")  # left untouched
    with pytest.raises(StoreError, match="is a directory"):
        Store(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(StoreError, match=r"file/s\.sqlite: cannot open the store file"):
        Store(blocker / "s.sqlite")  # its directory cannot be created


def test_foreign_sqlite_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.db"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE invoices (id INTEGER)")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match=r"other\.db.*foreign tables \['invoices'\]"):
        Store(path)


def test_a_version_0_file_is_migrated(tmp_path: Path) -> None:
    path = tmp_path / "v0.sqlite"
    sqlite3.connect(path).close()  # an empty SQLite file: user_version 0
    with Store(path) as s:
        assert s.schema_version == SCHEMA_VERSION == len(MIGRATIONS)
        s.add_recording(make_recording())
    conn = sqlite3.connect(path)
    assert user_version(conn) == SCHEMA_VERSION
    conn.close()


def _v1_to_v2(conn: sqlite3.Connection) -> None:
    run_script(conn, "ALTER TABLE runs ADD COLUMN label TEXT NOT NULL DEFAULT 'unlabelled';")
    conn.execute("UPDATE runs SET label = 'run ' || id")


def _broken(conn: sqlite3.Connection) -> None:
    conn.execute("ALTER TABLE runs ADD COLUMN half_done TEXT")
    raise RuntimeError("migration bug")


def test_migration_mechanism_and_newer_version_error(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        run_id = s.create_run("lsdp", 1.0, 0.0, [], {})
    # a failing migration leaves the file at the old version, unchanged
    with pytest.raises(RuntimeError, match="migration bug"):
        Store(path, _migrations=(*MIGRATIONS, _broken))
    conn = sqlite3.connect(path, isolation_level=None)
    assert user_version(conn) == SCHEMA_VERSION
    assert "half_done" not in [r[1] for r in conn.execute("PRAGMA table_info(runs)")]
    # a future lsdp-studio migrates it one version further, keeping the data
    assert migrate(conn, where=str(path), migrations=(*MIGRATIONS, _v1_to_v2)) == SCHEMA_VERSION + 1
    assert conn.execute("SELECT label FROM runs WHERE id = ?", (run_id,)).fetchone() == (
        f"run {run_id}",)
    conn.close()
    with Store(path, _migrations=(*MIGRATIONS, _v1_to_v2)) as s2:
        assert s2.get_run(run_id).method == "lsdp"
    # this version cannot read it
    with pytest.raises(StoreVersionError, match="store was written by a newer lsdp-studio"):
        Store(path)
    with pytest.raises(StoreVersionError, match="newer lsdp-studio"):
        Store(path, read_only=True)


def test_concurrent_writes_from_threads(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    shared = Store(path)
    other = Store(path)  # a second connection writing at the same time
    r = shared.add_recording(make_recording(n=50))
    v0 = shared.data_version
    errors: list[BaseException] = []
    n_threads, n_each = 8, 15

    def work(k: int) -> None:
        s = shared if k % 2 else other
        try:
            for i in range(n_each):
                run_id = s.create_run("lsdp", float(k), float(i), [], {"k": k, "i": i})
                s.update_run(run_id, status="running", progress=50,
                             history=[{"iteration": j} for j in range(i)])
                s.add_demonstrations(r, [(i, i + 2)])
                s.list_runs()
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    runs = shared.list_runs()
    assert len(runs) == n_threads * n_each
    assert {(r_.options["k"], r_.options["i"]) for r_ in runs} == {
        (k, i) for k in range(n_threads) for i in range(n_each)}
    assert all(len(r_.history) == r_.options["i"] for r_ in runs)
    assert len(shared.list_demonstrations(r)) == n_threads * n_each
    assert shared.data_version == v0 + 3 * n_threads * n_each
    other.close()
    shared.close()


def test_fail_interrupted_runs(store: Store) -> None:
    a = store.create_run("lsdp", 1.0, 0.0, [], {})
    b = store.create_run("lsdp", 1.0, 0.0, [], {})
    c = store.create_run("lsdp", 1.0, 0.0, [], {})
    store.update_run(a, status="running")
    store.update_run(c, status="done")
    assert store.fail_interrupted_runs() == [a, b]
    assert (store.get_run(a).status, store.get_run(a).error) == ("failed", INTERRUPTED_RUNNING)
    assert (store.get_run(b).status, store.get_run(b).error) == ("failed", INTERRUPTED_QUEUED)
    assert store.get_run(c).status == "done"


def test_schema_is_plain_sqlite(tmp_path: Path) -> None:
    """Other tools can read the file: arrays are .npy blobs, the rest JSON / columns."""
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        r = s.add_recording(make_recording())
    conn = sqlite3.connect(path)
    blob, names = conn.execute("SELECT q, joint_names FROM recordings WHERE id = ?",
                               (r,)).fetchone()
    conn.close()
    assert blob[:6] == b"\x93NUMPY"
    assert json.loads(names)[0] == "wam_j1"
