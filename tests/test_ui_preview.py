"""Live λ preview (app.ui.train.preview): the ghost follows a λ slider while it is dragged.

A real dashboard (viser on port 0), a real worker process for the base run
and a real store. The preview fits on its own thread in the server process;
nothing is stored until the slider is released (then the usual warm re-fit
run replaces the preview). No timed assertions.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, fast_lsdp_settings, panel_of
from tests.ui_helpers import make_dashboard, wait_for

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Any:
    path = tmp_path_factory.mktemp("preview") / "s.sqlite"
    with make_dashboard(path, attach=True) as ds:
        assert ds.jobs is not None and ds.jobs.wait_ready(RUN_TIMEOUT)
        panel = panel_of(ds)
        add_small_demo(ds)
        fast_lsdp_settings(panel)
        panel.log_l1.value = -1.0
        panel.log_l2.value = -6.0
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT)
        yield ds, panel, run_id
        panel.close()


def test_dragging_a_slider_shows_unstored_previews_then_the_release_run(trained: Any) -> None:
    ds, panel, base = trained
    base_prim = ds.store.primitive_for_run(base)
    n_runs = len(ds.store.list_runs())
    panel.refit_box.value = True
    try:
        for v in np.linspace(-0.95, -0.5, 10):        # a drag: ten values, faster than the debounce
            panel.log_l1.value = float(v)
            panel.lambda_changed(from_user=True)
            time.sleep(0.01)
        # previews were shown while dragging: a pinned primitive that is no stored run
        assert wait_for(lambda: panel.preview.fits >= 1, 20)
        assert panel.preview.fits + panel.preview.dropped <= 10
        # the release run (300 ms after the last value) replaces the preview
        assert wait_for(lambda: len(ds.store.list_runs()) == n_runs + 1, 20)
        refit = max(ds.store.list_runs(), key=lambda r: r.id)
        assert refit.options.get("warm_start_run") == base
        assert panel.wait_shown(refit.id, RUN_TIMEOUT)
        assert ds.dash._pinned[1] == refit.id
        time.sleep(0.3)
        assert ds.dash._pinned[1] == refit.id         # no late preview overwrote the run
        assert len(ds.store.list_runs()) == n_runs + 1  # previews were never stored
    finally:
        panel.refit_box.value = False
    assert base_prim is not None


def test_a_preview_is_a_warm_lsdp_at_the_slider_value(trained: Any) -> None:
    from app.ui.train.preview import PreviewRequest

    ds, panel, base = trained
    shown: list[Any] = []
    demo_id = ds.store.get_run(base).demo_ids[0]
    req = PreviewRequest(demo_id, base, 0.3, 1e-6, {"tol": 1e-3})
    orig = panel.preview._show
    panel.preview._show = lambda prim, r, s: shown.append((prim, r, s))
    try:
        panel.preview.request(req)
        assert panel.preview.wait_idle(30)
    finally:
        panel.preview._show = orig
    assert len(shown) == 1
    prim, r, seconds = shown[0]
    assert r == req and seconds > 0
    assert prim.method == "lsdp" and prim.n_features > 0
    assert prim.ranking is None                        # previews skip the path
    # the λ's of the slider, as given (relative, LSDP's default), are the ones the preview used
    assert prim.penalties is not None and prim.penalties["mode"] == "relative"
    assert prim.penalties["lambda1_relative"] == pytest.approx(0.3)
    assert prim.penalties["lambda2_relative"] == pytest.approx(1e-6)


def test_a_bad_request_is_reported_and_the_thread_goes_on(trained: Any) -> None:
    from app.ui.train.preview import PreviewRequest

    ds, panel, base = trained
    demo_id = ds.store.get_run(base).demo_ids[0]
    panel.preview.request(PreviewRequest(demo_id, 10_000, 0.3, 1e-6))   # no such run
    assert panel.preview.wait_idle(30)
    assert "preview not fitted" in panel.lambda_line.content
    before = panel.preview.fits
    panel.preview.request(PreviewRequest(demo_id, base, 0.2, 1e-6))
    assert panel.preview.wait_idle(30)
    assert panel.preview.fits == before + 1


def test_no_preview_for_clsdp_or_without_a_finished_run(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        panel = panel_of(ds)
        add_small_demo(ds)
        panel.method.value = "LSDP (selected demonstration)"
        panel.refit_box.value = True
        try:
            panel.log_l1.value = -0.8
            panel.lambda_changed(from_user=True)       # no finished run to start from
            assert panel.preview.wait_idle(30)
            assert panel.preview.fits == 0
        finally:
            panel.refit_box.value = False
            panel.close()
