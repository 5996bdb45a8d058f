"""``lsdp doctor``: integrity, orphaned rows, runs left running; repairs after a backup copy."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from app.core.baselines import RidgeRBF
from app.data.recording import Recording
from app.store import Store
from app.store.doctor import examine
from app.store.lock import StoreLock
from test_cli import assert_user_error, run_here


def _store(path: Path) -> dict[str, int]:
    """A store with a recording, demonstrations, a done run with its primitive, and a running run."""
    t = np.arange(200) / 100.0
    q = np.column_stack([np.sin(t + k) for k in range(7)])
    with Store(path) as s:
        rec = s.add_recording(Recording(t=t, q=q, joint_names=tuple("abcdefg"), sample_rate=100.0,
                                        source="test", name="r"))
        demos = s.add_demonstrations(rec, [(0, 100), (100, 200)])
        done = s.create_run("ridge", 0.0, 1e-6, [demos[0]], {})
        s.update_run(done, status="running")
        s.save_primitive(done, RidgeRBF().fit(t[:100], q[:100]).primitive_)
        s.update_run(done, status="done", progress=100.0)
        live = s.create_run("ridge", 0.0, 1e-6, [demos[1]], {})
        s.update_run(live, status="running", progress=40.0)
        queued = s.create_run("ridge", 0.0, 1e-6, [demos[1]], {})
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()
    return {"rec": rec, "done": done, "live": live, "queued": queued, "demo": demos[1]}


def _orphans(path: Path) -> None:
    """A primitive of a deleted run and a demonstration of a deleted recording (foreign keys off)."""
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA foreign_keys = OFF")
    text = conn.execute("SELECT json FROM primitives LIMIT 1").fetchone()[0]
    conn.execute("INSERT INTO primitives (run_id, method, json, created) VALUES (999, 'ridge', ?, 0)", (text,))
    conn.execute("INSERT INTO demonstrations (recording_id, start, stop, name, created) VALUES (777, 0, 5, 'x', 0)")
    conn.commit()
    conn.close()


def test_a_healthy_store_is_healthy(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with Store(path) as s:
        s.create_run("lsdp", 0.1, 0.0, [], {})
        s.fail_interrupted_runs()
    res = run_here("doctor", "--store", str(path), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "integrity_check" in res.stdout and res.stdout.rstrip().endswith("healthy")
    assert not list(tmp_path.glob("*.backup-*"))  # nothing to repair: no backup


def test_doctor_repairs_interrupted_runs_and_orphans_after_a_backup(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    ids = _store(path)
    _orphans(path)
    before = path.read_bytes()
    report = examine(path)
    text = "\n".join(report.lines())
    assert report.healthy, text
    assert "2 run(s) left running/queued" in text and "1 primitive(s) of a deleted run" in text
    assert "1 demonstration(s) of a deleted recording" in text
    assert report.backup is not None and report.backup.read_bytes() == before
    with Store(path) as s:
        assert s.get_run(ids["live"]).status == "failed"
        assert "lsdp doctor" in (s.get_run(ids["live"]).error or "")
        assert s.get_run(ids["queued"]).status == "failed"
        assert s.get_run(ids["done"]).status == "done"  # terminal: untouched
        assert len(s.list_primitives()) == 2  # the orphaned model is kept
        assert {d.recording_id for d in s.list_demonstrations()} == {ids["rec"]}
    again = examine(path)
    assert again.healthy and not [f for f in again.findings if f.severity != "info"]


def test_doctor_never_repairs_a_store_a_server_holds(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    ids = _store(path)
    with StoreLock(path) as lock:
        lock.update(port=8765)
        report = examine(path)
        assert any(f.kind == "lock" and "port 8765" in f.message for f in report.findings)
        assert any(f"run {ids['live']} is running (a server holds the store" in f.message for f in report.findings)
        assert report.backup is None
    with Store(path) as s:
        assert s.get_run(ids["live"]).status == "running"


def test_check_only_reports_and_changes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _store(path)
    before = path.read_bytes()
    res = run_here("doctor", "--store", str(path), "--check-only", cwd=tmp_path)
    assert_user_error(res, str(path), "left running/queued")
    assert path.read_bytes() == before and not list(tmp_path.glob("*.backup-*"))


def test_damaged_tables_are_salvaged_into_a_new_file_leaving_the_original(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    t = np.arange(2000) / 500.0
    with Store(path) as s:
        for i in range(6):
            s.add_recording(Recording(t=t, q=np.full((2000, 7), float(i)), joint_names=tuple("abcdefg"),
                                      sample_rate=500.0, source="test", name=f"r{i}"))
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    page = conn.execute("PRAGMA page_size").fetchone()[0]
    try:  # one leaf page of the recordings table (not its root): the other leaves stay readable
        leaves = [r[0] for r in conn.execute(
            "SELECT pageno FROM dbstat WHERE name = 'recordings' AND pagetype = 'leaf' ORDER BY pageno")]
    except sqlite3.OperationalError:
        pytest.skip("this SQLite has no dbstat table")
    conn.close()
    assert len(leaves) >= 2
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(1)
    k = leaves[0] - 1
    data[k * page:(k + 1) * page] = rng.integers(0, 256, page, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))
    res = run_here("doctor", "--store", str(path), cwd=tmp_path)
    assert_user_error(res, "integrity_check")
    assert path.read_bytes() == bytes(data)  # the original is left as it was
    (salvaged,) = tmp_path.glob("s.salvaged-*.sqlite")
    assert "readable rows salvaged" in res.stdout and str(salvaged) in res.stdout
    with Store(salvaged) as s:
        assert 0 < len(s.list_recordings()) < 6
    assert list(tmp_path.glob("s.sqlite.backup-*"))


def test_reindex_cures_a_damaged_index(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _store(path)
    conn = sqlite3.connect(path)
    try:
        pages = [r[0] for r in conn.execute("SELECT pageno FROM dbstat WHERE name = 'demonstrations_by_recording'")]
    except sqlite3.OperationalError:
        pytest.skip("this SQLite has no dbstat table")
    page = conn.execute("PRAGMA page_size").fetchone()[0]
    conn.close()
    data = bytearray(path.read_bytes())
    for pg in pages:
        data[(pg - 1) * page + 8:pg * page] = bytes(page - 8)  # keep the page header, wipe the cells
    path.write_bytes(bytes(data))
    report = examine(path)
    integrity = next(f for f in report.findings if f.kind == "integrity")
    assert integrity.repaired and "REINDEX" in integrity.message
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()


def test_empty_missing_and_foreign_files_are_said_plainly(tmp_path: Path) -> None:
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    assert_user_error(run_here("doctor", "--store", str(empty), cwd=tmp_path), "empty (0 bytes)")
    assert_user_error(run_here("doctor", "--store", str(tmp_path / "none.sqlite"), cwd=tmp_path), "no such store")
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database\n" * 100)
    assert_user_error(run_here("doctor", "--store", str(text), cwd=tmp_path), "not an SQLite database")


def test_a_stored_primitive_that_no_longer_loads_is_reported_and_kept(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    ids = _store(path)
    conn = sqlite3.connect(path)
    doc = json.loads(conn.execute("SELECT json FROM primitives LIMIT 1").fetchone()[0])
    doc["t_end"] = 1e7  # a domain of 115 days: refused by the bounds since issue 12
    conn.execute("UPDATE primitives SET json = ?", (json.dumps(doc),))
    conn.commit()
    conn.close()
    report = examine(path)
    bad = [f for f in report.findings if f.kind == "bad-primitive"]
    assert bad and "'t_end'" in bad[0].message and not bad[0].repaired
    assert not report.healthy
    with Store(path) as s:
        assert s.get_run(ids["done"]).primitive_id is not None


def test_a_fresh_install_has_no_store_yet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No --store and nothing at the default path: said once, exit 0 (issue 24, item 13)."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    from app.store import default_store_path

    res = run_here("doctor", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    assert res.stdout.count("no store yet") == 1 and str(default_store_path()) in res.stdout
    assert not default_store_path().exists()  # the doctor creates nothing


def test_a_missing_store_file_is_said_once(tmp_path: Path) -> None:
    res = run_here("doctor", "--store", str(tmp_path / "none.sqlite"), cwd=tmp_path)
    assert_user_error(res, "no such store file", "lsdp serve --store")
    assert res.stdout == "" and res.stderr.count("no such store") == 1


def test_a_damaged_row_is_named_and_the_exit_code_says_so(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    ids = _store(path)
    conn = sqlite3.connect(path)
    conn.execute("UPDATE runs SET timings = 'not json' WHERE id = ?", (ids["done"],))
    conn.commit()
    conn.close()
    res = run_here("doctor", "--store", str(path), "--check-only", cwd=tmp_path)
    assert res.returncode == 1
    assert f"runs row {ids['done']} is damaged: column 'timings' is not valid JSON" in res.stdout
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
