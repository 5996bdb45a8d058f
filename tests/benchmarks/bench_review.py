"""Review-loop figures (issue 10; ``make bench``, run with ``-s``):

- server frame work with four ghosts at 30 fps (robot + 4 ghosts + markers;
  target <= 2 ms mean);
- page ready in headless Chromium with a store of 50 recordings and 500 runs
  against an empty store (target <= 1.5x), and the GUI callbacks on that store
  (select, ghosts, sort, refresh; target < 100 ms).

``LSDP_SCREENSHOT=docs/img/dashboard.png`` saves the README screenshot (Compare
tab, four ghosts) from the large-store page.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from tests.test_ui_review import ridge_runs
from tests.ui_helpers import CHROMIUM, canvas_is_not_uniform, chromium, make_dashboard, open_page, wait_for

REPO = Path(__file__).resolve().parents[2]


def _ms(seconds: list[float]) -> str:
    a = 1e3 * np.asarray(seconds)
    return f"mean {a.mean():.2f} ms, median {np.median(a):.2f} ms, p95 {np.percentile(a, 95):.2f} ms (n={a.size})"


def test_four_ghosts_frame_work(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        view = ds.dash
        runs = ridge_runs(ds, view.current_demo_id(), [1e-6, 1e-4, 1e-2, 1.0])
        view.set_ghosts(runs)
        assert sum(g.frame.visible for g in view.scene.ghosts) == 4
        dur = view._clip.duration
        times = np.linspace(0.0, dur, 300)
        for t in times[:30]:
            view._render(float(t))  # warm up
        frame = []
        for t in times:
            t0 = time.perf_counter()
            view._render(float(t))
            frame.append(time.perf_counter() - t0)
        print(f"\n[review] frame work, robot + 4 ghosts + markers (30 fps needs < 33 ms): {_ms(frame)} "
              "(target <= 2 ms mean)")


def _big_store(ds: Any, n_recordings: int = 50, n_runs: int = 500) -> None:
    from app.data.recording import Recording
    from tests.test_ui_training import small_movement

    store = ds.store
    t, q = small_movement(ds.robot, 500)
    demos = []
    with store.transaction():
        for k in range(n_recordings - 1):
            rid = store.add_recording(Recording(t=t, q=q + 0.001 * k, joint_names=tuple(ds.robot.joint_names),
                                                sample_rate=500.0, name=f"serve_{k:02d}.txt"))
            demos += store.add_demonstrations(rid, [(0, 250), (250, 500)])
    first = store.list_demonstrations()[0].id
    base = ridge_runs(ds, first, [1e-4])[0]
    prim_json = store.primitive_json_for_run(base)
    with store.transaction():
        for k in range(n_runs - 1):
            rid = store.create_run("ridge", 0.0, 10 ** (-6 + 6 * k / n_runs), [demos[k % len(demos)]], {})
            store.save_primitive(rid, prim_json)
            store.update_run(rid, status="done", progress=100.0)


def _page_ready(ds: Any) -> tuple[float, Any, Any]:
    with chromium() as ctx:
        t0 = time.perf_counter()
        page = open_page(ctx, ds.url)
        assert wait_for(lambda: canvas_is_not_uniform(page), 60, period=0.1)
        ready = time.perf_counter() - t0
        return ready, None, None


def test_page_ready_and_callbacks_with_a_large_store(tmp_path: Path) -> None:
    if not CHROMIUM.exists():
        print(f"\n[review] page-ready figures skipped: no Chromium at {CHROMIUM}")
        return
    with make_dashboard(tmp_path / "empty.sqlite", per_client=True, load_builtin=True) as ds:
        empty = _page_ready(ds)[0]
    with make_dashboard(tmp_path / "big.sqlite", per_client=True) as ds:
        _big_store(ds)
        print(f"\n[review] store: {len(ds.store.list_recordings())} recordings, {len(ds.store.list_runs())} runs")
        big = _page_ready(ds)[0]
        print(f"[review] page ready (robot on the canvas): built-in store {empty:.2f} s, large store {big:.2f} s "
              f"= {big / empty:.2f}x (target <= 1.5x)")
        with chromium() as ctx:
            page = open_page(ctx, ds.url)
            view = ds.app.wait_views(1)[0]
            compare = view.panels["compare"]
            recs = ds.store.list_recordings()
            runs = [r.id for r in ds.store.list_runs()][:4]
            lat: dict[str, list[float]] = {"select a recording": [], "four ghosts": [], "sort runs table": [],
                                           "store changed (refresh)": []}
            for k in range(8):
                t0 = time.perf_counter()
                view.select(recs[k % len(recs)].id, None, first_demo=True)
                lat["select a recording"].append(time.perf_counter() - t0)
                view.select(recs[0].id, None, first_demo=True)
                t0 = time.perf_counter()
                view.set_ghosts(runs)
                lat["four ghosts"].append(time.perf_counter() - t0)
                compare.sort_by.value = ("res. norm", "λ2", "newest first")[k % 3]
                t0 = time.perf_counter()
                compare.refresh_table()
                lat["sort runs table"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                view.refresh()
                compare.refresh()
                lat["store changed (refresh)"].append(time.perf_counter() - t0)
            for name, v in lat.items():
                print(f"[review] callback '{name}' (50 recordings, 500 runs): {_ms(v)} (target < 100 ms)")
            shot = os.environ.get("LSDP_SCREENSHOT")
            if shot:
                out = (REPO / shot) if not Path(shot).is_absolute() else Path(shot)
                page.get_by_role("tab", name="Compare").first.click()
                view.player.seek(0.45)
                time.sleep(2.0)
                page.screenshot(path=str(out))
                print(f"[review] screenshot: {out}")
