"""The Export tab with the collision check (headless view of a real dashboard): a model that drives the
arm through its mount is flagged in the background check, the playback jumps to the first contact, the
colliding links turn red, the contact and the limit violations are shaded on the joint plots, the
download needs a confirmation; an obstacle added in the editor is hit by a passing model."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from app.core import RidgeRBF
from app.data.synthetic import SESSION_MOVES, teach_in_session
from tests.ui_helpers import make_dashboard


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from app.store import Store

    path = tmp_path_factory.mktemp("safety") / "s.sqlite"
    rec = teach_in_session()
    with Store(path) as store:
        rec_id = store.add_recording(rec, "session")
        start = SESSION_MOVES[2].start_index
        store.add_demonstrations(rec_id, [(start, start + 500)])
    prim = RidgeRBF().fit(rec.t[start:start + 500] - rec.t[start], rec.q[start:start + 500]).primitive_
    prim = dataclasses.replace(prim, joint_names=rec.joint_names)
    with make_dashboard(path, attach=True, with_jobs=False) as ds:
        view = ds.dash
        view.select(rec_id, first_demo=True)
        yield ds, view, view.training_panel.safety, prim


def test_colliding_model_jumps_turns_red_and_needs_confirmation(setup: Any) -> None:
    ds, view, safety, prim = setup
    bad = dataclasses.replace(prim, theta=prim.theta * 8.0)
    run_id = safety.upload("x8.json", bad.to_json().encode(), None)
    assert run_id is not None
    report = safety.wait_checked()
    assert report is not None and not report.ok and not report.collisions_ok
    demo, first = report.first_contact()
    assert first.bodies == ("link3", "mount")
    # the playback paused at the contact, the links in contact are red there
    assert not view.player.playing
    assert view.playback_time() == pytest.approx(first.time, abs=1e-6)
    assert "link3" in safety.overlay.shown and safety.overlay.frame.visible
    # the contact and the violated limits are shaded on the joint plots
    spans = view.plots.shaded_spans()
    assert any(a <= first.time <= b for a, b in spans)
    assert any(span in spans for span in report.spans)
    html = safety.result_html.content
    assert "COLLISION" in html and "link3" in html and "mount" in html and "FAIL" in html
    # download: only after the confirmation
    safety.last_download = None
    assert safety.request_download(None) == "confirm"
    assert safety.pending_confirmation is not None and not safety.pending_confirmation.collisions_ok
    assert safety.last_download is None
    assert safety.confirm_download(None) == "sent"
    # scrubbing back to the contact works from the button too
    view.player.seek(0.0)
    assert safety.jump_to_contact() == pytest.approx(first.time)


def test_obstacle_editor_box_is_checked(setup: Any) -> None:
    ds, view, safety, prim = setup
    run_id = safety.upload("ok.json", prim.to_json().encode(), None)
    report = safety.wait_checked()
    assert report.ok, report.summary()
    assert not safety.overlay.frame.visible and "collision-free" in safety.result_html.content
    # a box where the racket passes lowest, added in the editor
    path = ds.robot.fk_path(prim.evaluate(np.linspace(prim.t_start, prim.t_end, 101)))
    low = path[np.argmin(path[:, 2])]
    editor = safety.obstacles
    editor.box_name.value = "lamp"
    editor.box_size.value = (0.3, 0.3, 0.05)
    editor.box_centre.value = tuple(float(v) for v in low)
    editor.apply(editor.with_box())
    report = safety.wait_checked()
    assert not report.ok and "lamp" in report.first_contact()[1].bodies
    assert "lamp" in editor.listing.content and "lamp" in editor.boxes.options
    # removed again: passes
    editor.boxes.value = "lamp"
    editor.apply(editor.without_box())
    assert safety.wait_checked().ok
    # a bad scene file is refused with the field named, nothing changes
    with pytest.raises(ValueError, match="shape 'cone' unknown"):
        editor.from_json(b'{"obstacles": [{"name": "x", "shape": "cone"}]}')
    _ = run_id
