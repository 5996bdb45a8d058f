"""Dashboard figures (``make bench``; run with ``-s`` to see them).

- start-up: server start -> dashboard built -> page ready in headless Chromium
  (Play button present and the 3D canvas showing the robot);
- server-side cost of one playback frame (robot + ghost + markers, traces
  on), and of the plot-cursor update the player makes at 10 Hz;
- CPU of the server process while playing with a browser connected, and
  while paused (``time.process_time`` over a wall-clock window).

``LSDP_SCREENSHOT=docs/img/dashboard.png`` also saves a screenshot there.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from tests.ui_helpers import (
    canvas_is_not_uniform,
    chromium,
    make_dashboard,
    open_page,
    require_chromium,
    wait_for,
)

REPO = Path(__file__).resolve().parents[2]


def _ghost(ds) -> None:
    """Show a quickly fitted primitive for the playing demonstration."""
    from app.core.baselines import RidgeRBF

    demo = ds.store.get_demonstration(ds.dash.current_demo_id())
    prim = RidgeRBF(n_features=10).fit(demo.t, demo.q).primitive_
    ds.dash.show_primitive(prim)


def _stats(seconds: list[float]) -> str:
    a = 1e3 * np.asarray(seconds)
    return f"mean {a.mean():.2f} ms, median {np.median(a):.2f} ms, p95 {np.percentile(a, 95):.2f} ms (n={a.size})"


def test_frame_cost(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        dash = ds.dash
        _ghost(ds)
        dash.show_all.value = True
        dash._update_all_traces()
        assert dash._clip.q_ghost is not None
        times = np.linspace(0.0, dash._clip.duration, 300)
        frame, cursor = [], []
        for t in times:
            t0 = time.perf_counter()
            dash._render(float(t))
            frame.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dash.plots.set_cursor(float(t))
            cursor.append(time.perf_counter() - t0)
        print(f"\n[ui] playback frame, robot + ghost + markers (traces shown): {_stats(frame)}")
        print(f"[ui] plot cursor update (8 uPlots, sent at 10 Hz while playing): {_stats(cursor)}")
        at30 = 30 * np.mean(frame) + 10 * np.mean(cursor)
        print(f"[ui] => server time per second of playback at 30 Hz: {1e3 * at30:.0f} ms "
              f"({100 * at30:.1f} % of one core)")


def _bare_viser_page_ready() -> float:
    """Seconds from browser launch to a bare viser page with one Play button
    and a box on the canvas (no environment map, like the dashboard): the
    floor set by viser and software WebGL."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        server.scene.configure_environment_map(None)  # as the dashboard (the HDRI stalls software GL)
        server.scene.add_box("/box", dimensions=(1.0, 1.0, 1.0), color=(200, 80, 30))
        server.gui.add_button("Play")
        with chromium() as ctx:
            t0 = time.perf_counter()
            page = open_page(ctx, f"http://127.0.0.1:{server.get_port()}/")
            assert wait_for(lambda: canvas_is_not_uniform(page), 30, period=0.1)
            return time.perf_counter() - t0
    finally:
        server.stop()


def test_startup_and_cpu_in_browser(tmp_path: Path) -> None:
    require_chromium()
    print()
    t_start = time.perf_counter()
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        t_built = time.perf_counter()
        with chromium() as ctx:
            t_browser = time.perf_counter()
            page = open_page(ctx, ds.url)
            t_controls = time.perf_counter()
            assert wait_for(lambda: canvas_is_not_uniform(page), 30, period=0.1)
            t_ready = time.perf_counter()
            print(f"[ui] server start -> dashboard built (robot, store, built-in session): "
                  f"{t_built - t_start:.2f} s")
            print(f"[ui] page opened -> controls shown: {t_controls - t_browser:.2f} s; "
                  f"-> robot on the canvas: {t_ready - t_browser:.2f} s")
            print(f"[ui] server start -> page ready (excluding the {t_browser - t_built:.2f} s "
                  f"browser launch): {t_ready - t_start - (t_browser - t_built):.2f} s")

            _ghost(ds)
            ds.dash.show_all.value = True
            ds.dash._update_all_traces()
            window = 5.0
            # paused
            time.sleep(1.0)
            c0, w0 = time.process_time(), time.perf_counter()
            time.sleep(window)
            idle = (time.process_time() - c0) / (time.perf_counter() - w0)
            # playing
            ds.dash.player.play()
            time.sleep(0.5)
            f0 = ds.dash.player.frames
            c0, w0 = time.process_time(), time.perf_counter()
            time.sleep(window)
            wall = time.perf_counter() - w0
            busy = (time.process_time() - c0) / wall
            fps = (ds.dash.player.frames - f0) / wall
            ds.dash.player.pause()
            print(f"[ui] server CPU, paused: {100 * idle:.1f} % of one core; playing (robot + ghost "
                  f"+ traces + 8 plots, 1 browser): {100 * busy:.1f} % at {fps:.1f} frames/s")

            shot = os.environ.get("LSDP_SCREENSHOT")
            if shot:
                out = (REPO / shot) if not Path(shot).is_absolute() else Path(shot)
                out.parent.mkdir(parents=True, exist_ok=True)
                toast = page.locator(".mantine-Notification-root", has_text="Software WebGL")
                try:
                    toast.first.wait_for(timeout=5000)
                    toast.first.locator("button").first.click(timeout=2000)
                except Exception:
                    pass
                page.get_by_role("tab", name="Plots").click()
                ds.dash.player.seek(0.45)
                time.sleep(1.5)
                page.screenshot(path=str(out))
                print(f"[ui] screenshot: {out}")
    bare = _bare_viser_page_ready()
    print(f"[ui] baseline: a bare viser page (one button, one box) is ready {bare:.2f} s after it is opened")


if __name__ == "__main__":
    raise SystemExit(pytest.main([__file__, "-s", "-q"]))


# --------------------------------------------------------------------------- page ready (issue 24, item 16)

#: Seconds the studio is given after it starts, to train its built-in primitive (as the issue measured).
STUDIO_SETTLE_S = float(os.environ.get("LSDP_BENCH_SETTLE", "8"))
#: Alternating runs of each page (the figure is the ratio of the medians).
PAGE_RUNS = int(os.environ.get("LSDP_BENCH_PAGE_RUNS", "5"))
#: The target: the studio's page is ready within this factor of a bare viser page.
PAGE_READY_TARGET = 1.3

_BARE_SERVER = r"""
import sys, time, viser
server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
server.gui.add_button("Play")
print("PORT", server.get_port(), flush=True)
while True:
    time.sleep(1)
"""


def _page_ready(context: object, url: str) -> float:
    """Seconds from ``goto`` until the Play button is visible, in a fresh browser tab."""
    page = context.new_page()  # type: ignore[attr-defined]
    try:
        t0 = time.perf_counter()
        page.goto(url)
        page.get_by_role("button", name="Play").first.wait_for(state="visible", timeout=120_000)
        return time.perf_counter() - t0
    finally:
        page.close()


def test_page_ready_against_a_bare_viser_page(tmp_path: Path) -> None:
    """The real ``lsdp serve`` (first start: built-in session, its primitive trained for
    STUDIO_SETTLE_S) against a viser server with one button, both in their own process, one
    browser, alternating runs, each in a fresh tab; from goto until Play is visible."""
    import subprocess
    import sys

    from tests.serve_helpers import ENV, serving

    require_chromium()
    bare = subprocess.Popen([sys.executable, "-c", _BARE_SERVER], env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        line = ""
        while not line.startswith("PORT"):
            line = bare.stdout.readline()  # type: ignore[union-attr]
            assert line, "the bare viser server did not start"
        bare_url = f"http://127.0.0.1:{int(line.split()[1])}/"
        with serving(tmp_path / "s.sqlite") as (_proc, port):
            time.sleep(STUDIO_SETTLE_S)
            studio_url = f"http://127.0.0.1:{port}/"
            times: dict[str, list[float]] = {"bare": [], "studio": []}
            with chromium() as ctx:
                _page_ready(ctx, bare_url)  # (warm the browser once: its first tab pays for its start-up)
                for _ in range(PAGE_RUNS):
                    times["bare"].append(_page_ready(ctx, bare_url))
                    times["studio"].append(_page_ready(ctx, studio_url))
    finally:
        bare.kill()
        bare.wait()
    med = {k: float(np.median(v)) for k, v in times.items()}
    ratio = med["studio"] / med["bare"]
    print(f"\n[ui] page ready (goto -> Play visible), medians of {PAGE_RUNS} alternating runs: studio "
          f"{med['studio']:.2f} s ({', '.join(f'{x:.2f}' for x in times['studio'])}), bare viser "
          f"{med['bare']:.2f} s ({', '.join(f'{x:.2f}' for x in times['bare'])}): {ratio:.2f}x "
          f"(target <= {PAGE_READY_TARGET}x)")
