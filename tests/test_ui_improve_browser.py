"""The Improve tab in headless Chromium (skipped without /usr/bin/chromium): open it, place the via-point.

The search, the curve, the ghost and Accept are driven without a browser in tests/test_ui_improve.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.test_ui_training import RUN_TIMEOUT, add_small_demo, fast_lsdp_settings, panel_of
from tests.test_ui_training_browser import open_tab
from tests.ui_helpers import chromium, make_dashboard, open_page, require_chromium, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]


def test_improve_tab_in_browser(tmp_path: Path) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", attach=True, per_client=True) as ds, chromium() as ctx:
        page = open_page(ctx, ds.url)
        panel = panel_of(ds)
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        add_small_demo(ds)
        fast_lsdp_settings(panel)
        panel.log_l1.value = -2.0
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT)
        views = [v for v in ds.app.views() if v.client is not None]
        assert views
        tab = views[0].panels["improve"]
        open_tab(page, "Improve")
        assert wait_for(lambda: (tab.refresh() or True) and not tab.start.disabled, 30)
        page.get_by_role("button", name="Place via-point at the racket").first.click()
        page.get_by_text("via-point: (").first.wait_for(timeout=15_000)
        page.get_by_text("searched").first.wait_for(timeout=15_000)       # the ranked list's header
        assert not tab.start.disabled and tab.choice.point != [0.0, 0.0, 0.0]
