"""``lsdp serve --watch DIR`` (app.live.watch): new recordings are imported once they stop growing."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from app.data.formats import write_npz
from app.live.watch import FolderWatcher
from app.store.store import Store
from tests.bag_helpers import write_joint_bag
from tests.live_helpers import moves_with_rests


def test_new_files_are_imported_once_they_stop_growing(tmp_path: Path) -> None:
    folder = tmp_path / "incoming"
    folder.mkdir()
    rec, _ = moves_with_rests(1, n_joints=3, rate=100.0)
    write_npz(folder / "old.npz", rec)  # there before watching: not new
    events: list[tuple[str, int | None, str | None]] = []
    with Store(tmp_path / "s.sqlite") as store:
        w = FolderWatcher(folder, store, read_options={"rate": 100.0},
                          on_import=lambda p, i, e: events.append((p.name, i, e)))
        assert w.poll() == []
        # an SL dump written in two goes
        buf = io.StringIO()
        np.savetxt(buf, np.column_stack([rec.t, rec.q]), fmt="%.6f")
        lines = buf.getvalue().splitlines(keepends=True)
        dump = folder / "dump.txt"
        dump.write_text("".join(lines[:50]))
        assert w.poll() == []  # first sight
        with dump.open("a") as fh:
            fh.write("".join(lines[50:]))
        assert w.poll() == []  # it grew: wait
        (rid,) = w.poll()  # unchanged since the last look: taken
        assert store.get_recording(rid).n_samples == rec.n_samples
        assert w.poll() == [] and w.poll() == []  # once only
        # a bad file is reported once and not retried until it changes
        (folder / "bad.csv").write_text("t,a\n0,1\n0,2\n")
        w.poll()
        assert w.poll() == [] and w.poll() == []
        assert [e for e in events if e[0] == "bad.csv"][0][2] is not None
        assert len([e for e in events if e[0] == "bad.csv"]) == 1
        # a ROS 2 bag folder
        write_joint_bag(folder / "bagdir", rec.t, rec.q, ["a", "b", "c"], kind="sqlite3")
        w.poll()
        (bid,) = w.poll()
        assert store.get_recording(bid).joint_names == ("a", "b", "c")
        names = [r.name for r in store.list_recordings()]
        assert "old" not in names and names == ["dump", "bagdir"]


def test_watching_a_missing_folder_is_an_error(tmp_path: Path) -> None:
    with Store(tmp_path / "s.sqlite") as store, pytest.raises(ValueError, match="not a folder"):
        FolderWatcher(tmp_path / "nope", store)


def test_serve_options(tmp_path: Path) -> None:
    import argparse

    from app.live.serve import LiveSourceError, add_options, start

    p = argparse.ArgumentParser()
    add_options(p)
    assert p.parse_args([]).listen == "127.0.0.1:9870"
    with Store(tmp_path / "s.sqlite") as store:
        off = start(p.parse_args(["--listen", "none"]), store, ("a",))
        assert off.hub.addresses == [] and off.hub.status()["state"] == "off"
        off.close()
        with pytest.raises(LiveSourceError, match="expected HOST:PORT"):
            start(p.parse_args(["--listen", "9870"]), store, ("a",))
        with pytest.raises(LiveSourceError, match="--watch .*not a folder"):
            start(p.parse_args(["--listen", "127.0.0.1:0", "--watch", str(tmp_path / "nope")]), store, ("a",))
        with pytest.raises(LiveSourceError, match="--zmq udp://x: expected tcp"):
            start(p.parse_args(["--listen", "none", "--zmq", "udp://x"]), store, ("a",))
        on = start(p.parse_args(["--listen", "127.0.0.1:0", "--watch", str(tmp_path)]), store, ("a",))
        assert on.hub.addresses[0].startswith("udp://127.0.0.1:") and on.watcher is not None
        on.close()
