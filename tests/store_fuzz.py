"""The damaged-store property (issue 24, item 11), shared by tests/test_fuzz.py
(bounded, derandomized) and tests/benchmarks/bench_store_fuzz.py (long, random).

A small store with every kind of row (a recording, demonstrations, runs with a
history and a primitive, a set, a trash entry) is copied with bytes flipped;
using the copy gives results or the store's own errors (StoreError, KeyError for
an id that is gone), never anything else; every row is either listed or reported
damaged (the rest stays usable); and ``lsdp doctor`` names each row the store
reported."""

from __future__ import annotations

import sqlite3
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from app.core import RidgeRBF
from app.data.recording import Recording
from app.store import Store, StoreError
from app.store.doctor import examine

#: Tables whose listing must account for every row (listed or reported damaged).
LISTED = ("recordings", "demonstrations", "runs", "primitives", "sets", "trash")


def store_bytes() -> bytes:
    """The bytes of a small store holding one row of every kind (no journal)."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.sqlite"
        t = np.linspace(0.0, 1.0, 40)
        q = np.column_stack([np.sin(t), np.cos(t)])
        with Store(path) as s:
            rec = s.add_recording(Recording(t=t, q=q, joint_names=("a", "b"), sample_rate=39.0,
                                            source="fuzz", name="rec"))
            demos = s.add_demonstrations(rec, [(0, 20), (20, 40)])
            run = s.create_run("ridge", 0.1, 0.0, demos, {"a": 1})
            s.update_run(run, status="running", progress=50, history=[{"cost": 1.0}], timings={"fit": 1.0})
            s.update_run(run, status="done")
            s.save_primitive(run, RidgeRBF(n_features=4).fit(t[:20], q[:20]).primitive_)
            s.create_set("kept", demos)
            s.create_run("lsdp", 0.2, 0.0, demos[:1], {})
            s.delete_set(s.create_set("gone", demos[:1]))
        conn = sqlite3.connect(path)
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        conn.execute("PRAGMA journal_mode = DELETE")
        conn.close()
        return path.read_bytes()


def _ours(call: Callable[[], Any]) -> Any:
    try:
        return call()
    except (StoreError, KeyError) as exc:
        assert str(exc).strip(), f"{type(exc).__name__} without a message"
        return None


def _ids(path: Path, table: str) -> set[int] | None:
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            return {int(r[0]) for r in conn.execute(f"SELECT id FROM {table}")}
        finally:
            conn.close()
    except (sqlite3.Error, UnicodeDecodeError):
        return None


def check_damaged_copy(path: Path) -> None:
    """Use the (damaged) store at ``path`` as the dashboard and the CLI do; see the module doc."""
    damaged: dict[tuple[str, int | None], str] = {}
    listed: dict[str, set[int]] = {}
    every: dict[str, set[int] | None] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            s = Store(path)
        except StoreError:
            s = None
        if s is not None:
            with s:
                lists = {"recordings": s.list_recordings, "demonstrations": s.list_demonstrations,
                         "runs": s.list_runs, "primitives": s.list_primitives, "sets": s.list_sets,
                         "trash": s.list_trash}
                for table, call in lists.items():
                    rows = _ours(call)
                    if rows is not None:
                        listed[table] = {r.id for r in rows}
                        every[table] = _ids(path, table)
                _ours(lambda: s.list_runs(history=False))
                for call in (lambda: s.get_recording(1), lambda: s.get_demonstration(1), lambda: s.get_run(1),
                             lambda: s.get_run(1, history=False), lambda: s.primitive_for_run(1),
                             lambda: s.set_demo_ids(1), lambda: s.latest_training_run(1), lambda: s.data_version,
                             lambda: s.create_run("lsdp", 0.1, 0.0, [], {}), lambda: s.add_demonstrations(1, [(0, 5)]),
                             lambda: s.update_run(2, status="failed"), lambda: s.undo_delete(),
                             lambda: s.delete_run(1)):
                    _ours(call)
                damaged = dict(s.damaged)
    for table, ids in listed.items():  # every row of a listed table: listed, or reported damaged
        if (all_ids := every[table]) is not None:
            reported = {i for (t, i) in damaged if t == table}
            assert all_ids <= ids | reported, f"{table} rows {sorted(all_ids - ids - reported)} vanished unreported"
    report = examine(path, repair=False)
    text = "\n".join(report.lines())
    if not any(f.kind in ("integrity", "file") for f in report.findings):  # (the doctor read every row)
        for table, rid in damaged:
            if table in LISTED and rid is not None:
                assert f"{table} row {rid}" in text, f"lsdp doctor does not name {table} row {rid}:\n{text}"
    assert examine(path, repair=True).lines()
