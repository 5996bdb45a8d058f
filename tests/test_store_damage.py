"""A damaged row (issue 24, item 11): the three failures the fuzz run found, each as
an explicit case. Reading the row by id is a DamagedRowError (a StoreError) naming the
file, the table, the row and the column; listings leave it out and warn; the rest of
the store stays usable; ``lsdp doctor`` names the row."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from app.core import RidgeRBF
from app.data.recording import Recording
from app.store import Store, StoreError
from app.store.base import StoreWarning
from app.store.doctor import examine
from app.store.parse import DamagedRowError, array

pytestmark = pytest.mark.filterwarnings("ignore::app.store.base.StoreWarning")


def _store(path: Path) -> tuple[list[int], list[int]]:
    t = np.linspace(0.0, 1.0, 30)
    q = np.column_stack([np.sin(t), t])
    with Store(path) as s:
        recs = [s.add_recording(Recording(t=t, q=q, joint_names=("a", "b"), sample_rate=29.0, name=f"r{i}"))
                for i in range(2)]
        demos = s.add_demonstrations(recs[0], [(0, 15), (15, 30)])
        runs = [s.create_run("ridge", 0.1 * (i + 1), 0.0, demos, {"k": i}) for i in range(3)]
        s.update_run(runs[0], status="running")
        s.update_run(runs[0], status="done")
        s.save_primitive(runs[0], RidgeRBF(n_features=4).fit(t, q).primitive_)
    return recs, runs


def _sql(path: Path, *statements: str) -> None:
    conn = sqlite3.connect(path)
    for st in statements:
        conn.execute(st)
    conn.commit()
    conn.close()


def _schema(path: Path, table: str, old: str, new: str) -> None:
    """Change a table's CREATE text in place (what flipped bytes in sqlite_master do)."""
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA writable_schema = ON")
    conn.execute("UPDATE sqlite_master SET sql = replace(sql, ?, ?) WHERE name = ?", (old, new, table))
    conn.commit()
    conn.close()


def test_a_null_in_a_number_column_names_the_run_and_the_rest_is_usable(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _, runs = _store(path)
    _schema(path, "runs", "lambda1   REAL    NOT NULL", "lambda1   REAL")  # (as a flipped header byte does)
    _sql(path, f"UPDATE runs SET lambda1 = NULL WHERE id = {runs[1]}")   # was: TypeError float(None)
    with Store(path) as s:
        with pytest.warns(StoreWarning, match=f"runs row {runs[1]}"):   # (once per row)
            assert [r.id for r in s.list_runs()] == [runs[0], runs[2]]
        assert [r.id for r in s.list_runs(history=False)] == [runs[0], runs[2]]
        with pytest.raises(DamagedRowError, match=rf"runs row {runs[1]} is damaged: column 'lambda1' is NULL") as e:
            s.get_run(runs[1])
        assert str(path) in str(e.value) and "lsdp doctor" in str(e.value)
        assert isinstance(e.value, StoreError) and (e.value.table, e.value.row_id) == ("runs", runs[1])
        assert s.get_run(runs[2]).lambda1 == pytest.approx(0.3)
        assert s.primitive_for_run(runs[0]) is not None
        new = s.create_run("lsdp", 0.1, 0.0, [], {})          # the store still writes
        assert s.get_run(new).status == "queued"
    report = examine(path, repair=False)
    bad = [f for f in report.findings if f.kind == "bad-row"]
    assert len(bad) == 1 and f"runs row {runs[1]}" in bad[0].message and "'lambda1'" in bad[0].message
    assert not report.healthy


def test_invalid_json_in_options_names_the_column(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _, runs = _store(path)
    _sql(path, f"UPDATE runs SET options = '{{\"k\": 1' WHERE id = {runs[2]}")   # was: json.JSONDecodeError
    with Store(path) as s:
        with pytest.raises(DamagedRowError, match="column 'options' is not valid JSON"):
            s.get_run(runs[2])
        assert [r.id for r in s.list_runs()] == runs[:2]
        assert ("runs", runs[2]) in s.damaged
    assert any(f"runs row {runs[2]}" in f.message and "'options'" in f.message
               for f in examine(path, repair=True).findings)


def test_a_damaged_check_constraint_is_a_store_error_and_reading_goes_on(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _, runs = _store(path)
    _schema(path, "runs", "'queued'", "'queuXd'")              # was: sqlite3.IntegrityError on create_run
    with Store(path) as s:
        with pytest.raises(StoreError, match="schema is damaged") as e:
            s.create_run("lsdp", 0.1, 0.0, [], {})
        assert str(path) in str(e.value)
        assert [r.id for r in s.list_runs()] == runs            # nothing was written, all still reads
        s.update_run(runs[1], status="failed")                  # other writes still work


def test_a_damaged_recording_is_left_out_and_its_blob_never_allocates_what_it_claims(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    recs, _ = _store(path)
    with Store(path) as s:
        blob = s._conn.execute("SELECT q FROM recordings WHERE id = ?", (recs[1],)).fetchone()[0]
    assert b"(30, 2)" in blob
    lying = blob.replace(b"(30, 2)", b"(99, 2)")
    _sql(path, f"UPDATE recordings SET q = X'{lying.hex()}' WHERE id = {recs[1]}")
    with Store(path) as s:
        assert [r.id for r in s.list_recordings()] == recs       # the summary is sound
        with pytest.raises(DamagedRowError, match=rf"recordings row {recs[1]} is damaged: column 'q'"):
            s.get_recording(recs[1])
        assert s.get_recording(recs[0]).q.shape == (30, 2)
        assert s.get_demonstration(s.list_demonstrations()[0].id).q.shape == (15, 2)
    # a header claiming 10^12 rows, a cut blob, a header numpy cannot tokenize: refused, nothing allocated
    end = blob.index(b"\n") + 1
    huge = blob[:end].replace(b"(30, 2)", b"(9**13,)".replace(b"9**13", b"9" * 13)).ljust(end, b" ")
    for damaged in (huge[:end - 1] + b"\n" + blob[end:], blob[:-8], blob[:10] + b"{'descr': (" + blob[21:]):
        with pytest.raises(ValueError, match="column 'q' is not a readable .npy array"):
            array(damaged, "q")
    assert array(blob, "q").shape == (30, 2)


def test_a_damaged_primitive_is_a_store_error_naming_its_row(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    _, runs = _store(path)
    _sql(path, "UPDATE primitives SET json = replace(json, 'squared exponential', 'squarFd exponential')")
    with Store(path) as s:
        with pytest.raises(DamagedRowError, match=r"primitives row 1 is damaged: column 'json' does not load"):
            s.primitive_for_run(runs[0])
        assert [p.id for p in s.list_primitives()] == [1]        # listed (not decoded)
        assert s.get_run(runs[0]).primitive_id == 1
    assert any("primitives row 1" in f.message for f in examine(path, repair=False).findings)
