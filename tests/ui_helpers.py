"""Helpers shared by the dashboard tests (ui part 1 and part 2).

- :func:`make_dashboard` / :class:`DashboardServer`: a real viser server on a
  free port with a temporary store, the WAM, and the Dashboard.
- :func:`chromium`: the system Chromium via Playwright (skips when absent).
- :func:`row` / :func:`slider_value` / :func:`wait_for`: viser widget locators.
"""

from __future__ import annotations

import contextlib
import os
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path(os.environ.get("LSDP_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]


def require_chromium() -> None:
    """Skip the test when headless Chromium or Playwright is missing."""
    if not CHROMIUM.exists():
        pytest.skip(f"headless browser tests need Chromium at {CHROMIUM} (apt-get install chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("headless browser tests need the 'playwright' Python package")


class DashboardServer:
    """A running dashboard: ``server``, ``store``, ``robot``, ``app`` (the
    Dashboard), ``dash`` (a view), ``url``."""

    def __init__(
        self, store_path: Path, *, jobs: Any = None, attach: bool = False, with_jobs: bool | None = None,
        robot: Any = None, per_client: bool = False, **kw: Any,
    ) -> None:
        """``with_jobs`` (default: ``attach``) starts a real JobManager on the
        store (shut down in :meth:`close`); ``attach`` adds the part-2 panels;
        ``robot`` (default: our WAM) is the robot the dashboard shows.

        ``per_client`` False: one headless view on the server-wide GUI is
        ``dash`` (no browser needed). True (browser tests): every tab gets its
        own view, and ``dash`` is the first tab's (waits for it)."""
        import viser

        from app.robots import get_robot
        from app.store import Store
        from app.ui.server import Dashboard, attach_part2

        self.store_path = Path(store_path)
        self.store = Store(self.store_path)
        self.robot = get_robot() if robot is None else robot
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self._own_jobs = False
        if jobs is None and (attach if with_jobs is None else with_jobs):
            from app.ui.server import make_jobs

            jobs = make_jobs(self.store_path)
            self._own_jobs = jobs is not None
        self.jobs = jobs
        self.app = Dashboard(self.server, self.store, self.robot, jobs, per_client=per_client, **kw)
        if attach:
            attach_part2(self.app)
        self._headless = None if per_client else self.app.headless_view()
        self.url = f"http://127.0.0.1:{self.server.get_port()}/"

    @property
    def dash(self) -> Any:
        """The headless view, or (per_client) the first browser tab's view."""
        if self._headless is not None:
            return self._headless
        views = self.app.wait_views(1)
        assert views, "no browser tab connected"
        return views[0]

    def close(self) -> None:
        self.app.close()
        if self._own_jobs:
            with contextlib.suppress(Exception):
                self.jobs.shutdown()
        self.server.stop()
        with contextlib.suppress(Exception):
            self.store.close()


@contextlib.contextmanager
def make_dashboard(store_path: Path, **kw: Any) -> Iterator[DashboardServer]:
    """Context manager: a real dashboard on a free port, closed afterwards."""
    ds = DashboardServer(store_path, **kw)
    try:
        yield ds
    finally:
        ds.close()


@contextlib.contextmanager
def chromium(viewport: tuple[int, int] = (1400, 900)) -> Iterator[Any]:
    """A headless Chromium browser (Playwright); yields ``new_page()``-able context."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(
                viewport={"width": viewport[0], "height": viewport[1]}, accept_downloads=True
            )
            yield context
        finally:
            browser.close()


def open_page(context: Any, url: str, timeout_s: float = 30.0) -> Any:
    """Open the dashboard and wait until its controls are there."""
    page = context.new_page()
    page.goto(url)
    # the playback button reads Play, or Pause when another tab is playing
    page.get_by_role("button", name=re.compile(r"^(Play|Pause)$")).first.wait_for(timeout=timeout_s * 1000)
    page.locator("canvas").first.wait_for(timeout=timeout_s * 1000)
    return page


def row(page: Any, label: str) -> Any:
    """The row (label + input) of a labelled viser input."""
    return page.locator(
        f"xpath=//label[normalize-space(.)='{label}']"
        "/ancestor::div[contains(@class,'mantine-Flex-root')][1]"
    )


def slider_value(page: Any, label: str) -> float:
    """Number shown in the editable box next to a viser slider."""
    return float(row(page, label).locator("input.mantine-NumberInput-input").first.input_value())


def by_uuid(page: Any, handle: Any) -> Any:
    """Locator of a GUI handle's DOM element (its id is the handle's uuid)."""
    return page.locator(f'[id="{handle._impl.uuid}"]')


def wait_for(cond: Callable[[], bool], timeout_s: float = 10.0, period: float = 0.05) -> bool:
    """Poll ``cond`` until true (returns True) or ``timeout_s`` passes (False)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(period)
    return bool(cond())


def canvas_is_not_uniform(page: Any) -> bool:
    """True when the 3D canvas shows something (its pixels vary)."""
    import io

    import numpy as np

    png = page.locator("canvas").first.screenshot()
    try:
        from PIL import Image

        img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    except ImportError:
        import imageio.v3 as iio

        img = np.asarray(iio.imread(png), dtype=np.int16)[..., :3]
    return float(img.reshape(-1, 3).std(axis=0).max()) > 5.0
