"""Several recordings in one upload (a .zip) and bag uploads in the dashboard."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from app.data.formats import write_npz
from app.data.recording import Recording
from tests.bag_helpers import write_joint_bag
from tests.live_helpers import moves_with_rests
from tests.ui_helpers import make_dashboard


def test_zip_of_recordings_and_bags_is_one_upload(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", load_builtin=False) as ds:
        names = tuple(ds.robot.joint_names)
        base, _ = moves_with_rests(1, n_joints=len(names), rate=500.0)
        rec = Recording(t=base.t, q=base.q, joint_names=names, sample_rate=500.0)
        write_npz(tmp_path / "a.npz", rec)
        write_joint_bag(tmp_path / "folder", base.t[:400], base.q[:400], names, kind="sqlite3")
        single = write_joint_bag(tmp_path / "single", base.t[:300], base.q[:300], list(names)[::-1], kind="bare-mcap")
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.write(tmp_path / "a.npz", "session/a.npz")
            for f in (tmp_path / "folder").iterdir():
                zf.write(f, f"session/folder/{f.name}")
            zf.writestr("session/bad.csv", "t,x\n0,1\n")
            zf.writestr("session/readme.md", "not a recording")
            zf.writestr("__MACOSX/._a.npz", "junk")
        rid = ds.dash.recordings.handle_upload("session.zip", buf.getvalue())
        recs = {r.name: r for r in ds.store.list_recordings()}
        assert set(recs) == {"a", "folder"} and rid == recs["folder"].id
        assert recs["folder"].n_samples == 400
        titles = [m[0] for m in ds.app.messages]
        assert "Recordings uploaded" in titles and "Refused" in titles
        # a bare .mcap upload: joints matched to the robot by name (published in reverse order)
        rid = ds.dash.recordings.handle_upload("single.mcap", single.read_bytes())
        got = ds.store.get_recording(rid)
        np.testing.assert_allclose(got.q, base.q[:300][:, ::-1])
        assert ds.dash.recordings.handle_upload("junk.zip", b"PK not a zip") is None
