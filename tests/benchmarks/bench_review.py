"""Review-loop figures (issue 10; ``make bench``, run with ``-s``):

- server frame work with four ghosts at 30 fps (robot + 4 ghosts + markers;
  target <= 2 ms mean);
- page ready in headless Chromium with a store of 50 recordings and 500 runs
  against an empty store (target <= 1.5x; the median of
  ``LSDP_BENCH_REPEATS`` interleaved loads, default 3, with ``uptime``), and
  the GUI callbacks on that store, p50 / p95 / max (select a recording, pick /
  show a run, four ghosts, sort, pin, rename, a trade-off point, the Train
  tab's table, a store change seen by every panel; target < 100 ms).

``LSDP_SCREENSHOT=docs/img/dashboard.png`` saves the README screenshot (Compare
tab, four ghosts) from the large-store page.
"""

from __future__ import annotations

import os
import subprocess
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


def _history(k: int, n: int = 30) -> list[dict[str, Any]]:
    """What an LSDP run's history looks like in the store (one entry per iteration)."""
    return [{"iteration": i + 1, "cost": 1.0 / (i + 1 + k), "residual": 0.01 / (i + 1), "n_features": 40 - i,
             "seconds": 0.02 * (i + 1), "progress": 100.0 * (i + 1) / n} for i in range(n)]


def _big_store(ds: Any, n_recordings: int = 50, n_runs: int = 500, *, every_analysis: int = 25,
               cache_metrics: bool = True) -> None:
    """Fill the dashboard's store to ``n_recordings`` recordings (two demonstrations
    each) and ``n_runs`` runs: trainings with a primitive and a 30-entry history, and
    every ``every_analysis``-th a λ sweep (100 rows) or a ranking check. With
    ``cache_metrics`` the Table-1 numbers are stored as a dashboard stores them when
    a run finishes (computed once, by the same code)."""
    from app.data.recording import Recording
    from app.ui.common.run_metrics import background, metrics_for
    from tests.test_ui_training import small_movement

    store = ds.store
    t, q = small_movement(ds.robot, 500)
    have = len(store.list_recordings())
    demos = [d.id for d in store.list_demonstrations()]
    with store.transaction():
        for k in range(n_recordings - have):
            rid = store.add_recording(Recording(t=t, q=q + 0.001 * k, joint_names=tuple(ds.robot.joint_names),
                                                sample_rate=500.0, name=f"serve_{k:02d}.txt"))
            demos += store.add_demonstrations(rid, [(0, 250), (250, 500)])
    first = store.list_demonstrations()[0].id
    base = ridge_runs(ds, first, [1e-4])[0]
    prim_json = store.primitive_json_for_run(base)
    rows = [{"kind_of_entry": "sweep row", "kind": "fit", "status": "ok", "lambda1": 0.01, "lambda2": 10.0 ** -e,
             "residual_norm": 0.01 * e, "acceleration_norm": 100.0 / e, "n_features": 10.0} for e in range(1, 101)]
    with store.transaction():
        for k in range(n_runs - 1):
            analysis = (k + 1) % every_analysis == 0
            method = ("sweep" if (k // every_analysis) % 2 else "ranking-stability") if analysis else "ridge"
            rid = store.create_run(method, 0.0, 10 ** (-6 + 6 * k / n_runs), [demos[k % len(demos)]],
                                   {"n_features": 8} if not analysis else {"sweep_method": "lsdp"})
            store.save_primitive(rid, prim_json)
            store.update_run(rid, status="done", progress=100.0,
                             history=rows if method == "sweep" else _history(k),
                             timings={"fit": 0.5, "total": 0.6})
    if cache_metrics:
        ctx = ds.app.ctx
        metrics_for(ctx, store.list_runs(history=False, kind="training"), None, sync_max=0)
        assert background(ctx).wait_idle(600)


def _page_ready(url: str) -> float:
    """Seconds from ``goto`` until the robot is on the canvas, in a fresh browser."""
    with chromium() as ctx:
        t0 = time.perf_counter()
        page = open_page(ctx, url, timeout_s=120)
        assert wait_for(lambda: canvas_is_not_uniform(page), 120, period=0.1)
        return time.perf_counter() - t0


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except Exception:  # pragma: no cover
        return "uptime: n/a"


def _pct(seconds: list[float]) -> str:
    a = 1e3 * np.asarray(seconds)
    return (f"p50 {np.percentile(a, 50):.1f} ms, p95 {np.percentile(a, 95):.1f} ms, max {a.max():.1f} ms "
            f"(n={a.size})")


def test_page_ready_and_callbacks_with_a_large_store(tmp_path: Path) -> None:
    if not CHROMIUM.exists():
        print(f"\n[review] page-ready figures skipped: no Chromium at {CHROMIUM}")
        return
    repeats = int(os.environ.get("LSDP_BENCH_REPEATS", "3"))
    print(f"\n[review] load before: {_uptime()}")
    with make_dashboard(tmp_path / "empty.sqlite", per_client=True, attach=True, load_builtin=False) as small, \
            make_dashboard(tmp_path / "big.sqlite", per_client=True, attach=True) as big:
        for ds in (small, big):
            assert ds.jobs is None or ds.jobs.wait_ready(120)
        t0 = time.perf_counter()
        _big_store(big)
        print(f"[review] stores: empty {len(small.store.list_recordings())} recording(s), "
              f"{len(small.store.list_runs())} runs; large {len(big.store.list_recordings())} recordings, "
              f"{len(big.store.list_demonstrations())} demonstrations, {len(big.store.list_runs())} runs "
              f"({len(big.store.list_runs(kind='analysis'))} of them sweeps / ranking checks), metrics cached "
              f"(built in {time.perf_counter() - t0:.1f} s)")
        ready: dict[str, list[float]] = {"empty": [], "large": []}
        for _ in range(repeats):  # interleaved: a load spike hits both alike
            ready["empty"].append(_page_ready(small.url))
            ready["large"].append(_page_ready(big.url))
        e, b = float(np.median(ready["empty"])), float(np.median(ready["large"]))
        print(f"[review] page ready (robot on the canvas), median of {repeats}: empty store {e:.2f} s "
              f"{[round(x, 2) for x in ready['empty']]}, 50 recordings + 500 runs {b:.2f} s "
              f"{[round(x, 2) for x in ready['large']]} = {b / e:.2f}x (target <= 1.5x); {_uptime()}")

        ds = big
        with chromium() as ctx:
            page = open_page(ctx, ds.url, timeout_s=120)
            view = ds.app.wait_views(1)[0]
            compare = view.panels["compare"]
            training = view.training_panel
            recs = ds.store.list_recordings()
            trainings = [r.id for r in ds.store.list_runs(history=False, kind="training")]
            ghosts = trainings[-4:]
            lat: dict[str, list[float]] = {}

            def timed(name: str, fn: Any) -> None:
                t0 = time.perf_counter()
                fn()
                lat.setdefault(name, []).append(time.perf_counter() - t0)

            def pick(run_id: int) -> None:  # the Run dropdown's callback
                compare.run_pick.value = next(k for k, v in compare._run_labels.items() if v == run_id)
                compare._on_pick(None)

            def sort(label: str) -> None:   # the Sort by dropdown's callback
                compare.sort_by.value = label
                compare.refresh_table()

            def shown(name: str, rid: int, start: Any) -> None:
                """A run loaded on the Train panel's result thread: the callback, then
                the time until its ghost plays and until every tab shows it."""
                training.timeline.pop(rid, None)
                t_mono = time.monotonic()  # the panel's timeline is in monotonic seconds
                t0 = time.perf_counter()
                start()
                lat.setdefault(f"{name}: the callback", []).append(time.perf_counter() - t0)
                assert training.wait_shown(rid, 60)
                tl = training.timeline[rid]
                lat.setdefault(f"{name}: until the ghost plays", []).append(tl["ghost"] - t_mono)
                extra.setdefault(f"{name}: until Ranking and Export show it", []).append(tl["shown"] - t_mono)

            extra: dict[str, list[float]] = {}
            for k in range(10):
                rid = trainings[(37 * k) % len(trainings)]
                timed("select a recording", lambda: view.select(recs[(7 * k + 1) % len(recs)].id, None,
                                                                 first_demo=True))
                timed("pick a run (Compare)", lambda: pick(rid))
                shown("show a run (Train selector)", rid, lambda: training.show_run_later(rid))
                timed("four ghosts", lambda: view.set_ghosts(ghosts))
                timed("sort the runs table", lambda: sort(("res. norm", "λ2", "newest first", "acc. norm")[k % 4]))
                timed("pin / unpin", lambda: compare.run_action("Pin"))
                compare.run_name.value = f"name {k}"
                timed("rename", lambda: compare.run_action("Rename"))
                pts = compare.tradeoff.points
                if pts and pts[0][2] is not None:
                    shown("load a trade-off point", pts[0][2], lambda: compare.tradeoff.load_point(0))
                timed("Train tab runs table", training.refresh_runs)
                ds.store.note_run(rid, f"note {k}")
                timed("store changed (every view and panel)", view.ctx.poll)
                training.wait_idle(30)
            every: list[float] = []
            for name, v in lat.items():
                every += v
                print(f"[review] callback '{name}': {_pct(v)}")
            print(f"[review] all GUI callbacks (50 recordings, 500 runs): {_pct(every)} (target < 100 ms); "
                  f"{_uptime()}")
            for name, v in extra.items():  # not the store's size: the path of one primitive, per show
                print(f"[review] {name}: {_pct(v)} (the Ranking tab's path; independent of the store)")
            shot = os.environ.get("LSDP_SCREENSHOT")
            if shot:
                out = (REPO / shot) if not Path(shot).is_absolute() else Path(shot)
                page.get_by_role("tab", name="Compare").first.click()
                view.player.seek(0.45)
                time.sleep(2.0)
                page.screenshot(path=str(out))
                print(f"[review] screenshot: {out}")
