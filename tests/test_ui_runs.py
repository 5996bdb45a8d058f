"""The runs side of the review loop (issue 10) on a real dashboard (real
viser server, real SQLite file, no browser): Table-1 numbers cached in the
store rows, analysis runs kept out of the runs table and of "latest run",
the status line after a restart, and picking trade-off points (runs and
sweep points) to load them in this tab."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.test_store import make_primitive
from tests.test_ui_review import ridge_runs
from tests.ui_helpers import make_dashboard, wait_for


def _analysis_runs(ds: Any, demo_id: int) -> tuple[int, int]:
    """A finished sweep and a finished ranking check on ``demo_id``, both with a primitive."""
    prim = ds.store.primitive_for_run(ds.store.list_runs()[-1].id)
    ids = []
    for method in ("sweep", "ranking-stability"):
        rid = ds.store.create_run(method, 0.01, 1e-6, [demo_id], {"sweep_method": "lsdp", "estimator": {}})
        ds.store.save_primitive(rid, prim)
        ds.store.update_run(rid, status="done")
        ids.append(rid)
    return ids[0], ids[1]


def test_table_numbers_are_cached_in_the_store_and_follow_a_trim(tmp_path: Path) -> None:
    from app.ui.common.run_metrics import background, compute, metrics_for

    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        view = ds.dash
        demo_id = view.current_demo_id()
        runs = ridge_runs(ds, demo_id, [1e-6, 1e-3, 1e-1, 1.0])
        compare = view.panels["compare"]
        compare.refresh()
        d = next(d for d in ds.store.list_demonstrations() if d.id == demo_id)
        for rid in runs:  # one refresh stored every run's numbers on its demonstration window
            entry = ds.store.get_run(rid).metrics[str(demo_id)]
            assert (entry["start"], entry["stop"]) == (d.start, d.stop)
            demo = ds.store.get_demonstration(demo_id)
            prim = ds.store.primitive_for_run(rid)
            assert entry["residual_norm"] == pytest.approx(float(np.linalg.norm(demo.q - prim.evaluate(demo.t))),
                                                           rel=1e-9)
        row = next(r for r in compare.rows if r["id"] == runs[0])
        assert row["residual_norm"] == ds.store.get_run(runs[0]).metrics[str(demo_id)]["residual_norm"]
        # a trimmed window gets its own numbers (the old ones are not shown for it)
        before = row["residual_norm"]
        ds.store.trim_demonstration(demo_id, d.start + 10, d.stop - 10)
        view.ctx.poll()
        compare.refresh()
        entry = ds.store.get_run(runs[0]).metrics[str(demo_id)]
        assert (entry["start"], entry["stop"]) == (d.start + 10, d.stop - 10)
        assert next(r for r in compare.rows if r["id"] == runs[0])["residual_norm"] != before
        # beyond SYNC_MAX a refresh leaves the rest to the background thread, which stores them
        more = ridge_runs(ds, demo_id, list(np.logspace(-5, 0, 12)))
        got = metrics_for(view.ctx, ds.store.list_runs(history=False), demo_id, sync_max=3)
        assert 3 + len(runs) <= len(got) < len(runs) + len(more)
        assert background(view.ctx).wait_idle(60)
        stored = {r.id: r.metrics.get(str(demo_id)) for r in ds.store.list_runs(history=False)}
        assert all(stored[r] is not None for r in more)
        d2 = next(d for d in ds.store.list_demonstrations() if d.id == demo_id)
        assert stored[more[5]]["residual_norm"] == compute(
            view.ctx, ds.store.get_run(more[5]), demo_id, (d2.start, d2.stop))["residual_norm"]
        # a primitive that cannot play the demonstration is cached as such, and shows "–"
        odd = ds.store.create_run("lsdp", 0.1, 1e-6, [demo_id], {})
        ds.store.save_primitive(odd, make_primitive(n=3))  # 3 joints: not the WAM's 7
        ds.store.update_run(odd, status="done")
        compare.refresh()
        assert ds.store.get_run(odd).metrics[str(demo_id)].get("none") is True
        assert next(r for r in compare.rows if r["id"] == odd)["residual_norm"] is None


def test_analysis_runs_stay_out_of_the_tables_and_are_never_the_latest_run(tmp_path: Path) -> None:
    from tests.test_ui_training import panel_of

    path = tmp_path / "s.sqlite"
    with make_dashboard(path, attach=True, with_jobs=False, start_player=False) as ds:
        view = ds.dash
        demo_id = view.current_demo_id()
        (train,) = ridge_runs(ds, demo_id, [1e-4])
        sweep, check = _analysis_runs(ds, demo_id)
        view.ctx.poll()
        compare = view.panels["compare"]
        compare.refresh()
        assert [r["id"] for r in compare.rows] == [train]
        assert all(rid != sweep and rid != check for rid in compare._run_labels.values())
        assert view.latest_run(demo_id) == train and view.ctx.latest_run(demo_id) == train
        panel = panel_of(ds)
        panel.refresh_runs()
        html = panel.runs_html.content
        assert f"<td>{train}</td>" in html and f"<td>{sweep}</td>" not in html and f"<td>{check}</td>" not in html
        assert "2 analysis run(s)" in html
        assert all(not o.startswith((f"#{sweep} ", f"#{check} ")) for o in panel.run_selector.options)
        assert panel.follow_selection() == train
        # a sweep or a ranking check running or finishing is not the Train tab's run
        before = (panel.active_run, panel.last_done_run, panel.live_line.content)
        panel._on_event({"run_id": sweep, "kind": "started", "progress": 0.0})
        panel._on_event({"run_id": check, "kind": "done", "primitive_id": 1})
        assert panel.wait_idle(10)
        assert (panel.active_run, panel.last_done_run, panel.live_line.content) == before
        assert panel.shown_run == train
    # a restart (defect 8): the status line names the stored training runs, never "No run yet."
    from app.jobs import JobManager

    with JobManager(path, warm_up=False, spare_workers=0) as jobs, \
            make_dashboard(path, attach=True, jobs=jobs, start_player=False) as ds:
        panel = panel_of(ds)
        line = panel.live_line.content
        assert line != "No run yet." and "1 run(s) stored" in line and f"run #{train} (ridge" in line, line
        assert panel.last_done_run == train


def test_trade_off_points_load_their_run_in_this_tab(tmp_path: Path) -> None:
    from tests.test_ui_training import panel_of

    with make_dashboard(tmp_path / "s.sqlite", attach=True, with_jobs=False, start_player=False) as ds:
        view = ds.dash
        demo_id = view.current_demo_id()
        runs = ridge_runs(ds, demo_id, [1e-6, 1e-2, 1.0])
        view.ctx.poll()
        compare = view.panels["compare"]
        compare.refresh()
        plot = compare.tradeoff
        picked = [p for p in plot.points if p[0] is None]
        assert sorted(p[2] for p in picked) == sorted(runs)
        assert [p[3] for p in plot.points] == sorted(p[3] for p in plot.points)  # listed by residual
        assert len(plot.pick.options) == len(plot.points)
        # nearest to a typed position (log axes) selects that point
        far = max(picked, key=lambda p: p[3])
        k = plot.nearest(far[3] * 1.05, far[4] * 0.95)
        assert plot.points[k][2] == far[2]
        plot.pick.value = plot.pick.options[k]
        plot.load_selected()
        panel = panel_of(ds)
        assert panel.wait_shown(far[2], 20) and view.ghost_runs()[0] == far[2]
        assert compare.selected_run() == far[2]

        # a sweep's point: the Tuning panel loads the stored run at exactly those λ's
        from app.ui.train import tuning

        if not any(p.name == "tuning" for p in ds.app.ctx.panels):
            tuning.register(ds.app)
        tune = view.panels["tuning"]
        lam1, lam2 = 0.02, 3e-6
        point_run = ds.store.create_run("lsdp", lam1, lam2, [demo_id], {})
        ds.store.save_primitive(point_run, ds.store.primitive_for_run(runs[1]))
        ds.store.update_run(point_run, status="done")
        rows = [{"kind_of_entry": "sweep row", "kind": "fit", "status": "ok", "lambda1": l1, "lambda2": l2,
                 "residual_norm": r, "acceleration_norm": a, "n_features": 5.0, "relative_residual": r / 10}
                for l1, l2, r, a in ((0.01, 1e-6, 0.02, 900.0), (lam1, lam2, 0.05, 300.0), (0.04, 1e-5, 0.2, 80.0))]
        sweep = ds.store.create_run("sweep", 0.01, 1e-6, [demo_id], {"sweep_method": "lsdp", "estimator": {}})
        ds.store.update_run(sweep, status="done", history=rows)
        tune.show_sweep(sweep)
        assert len(tune.points) == 3
        sweep_pts = [k for k, p in enumerate(plot.points) if p[0] == "sweep"]
        assert len(sweep_pts) == 3
        k = plot.nearest(0.05, 300.0)
        assert plot.points[k][0] == "sweep" and math.isclose(tune.points[plot.points[k][1]]["lambda1"], lam1)
        plot.load_point(k)
        assert wait_for(lambda: tune.loaded_run == point_run, 10)
        assert panel.wait_shown(point_run, 20)
        tune.close()
