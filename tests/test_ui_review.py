"""The review loop in the dashboard (issue 10), headless: several ghosts with
a legend, the trade-off plot, the runs table (sort, rename, note, pin,
delete + undo), figure downloads. Real viser server, real store."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.ui_helpers import make_dashboard, wait_for


def ridge_runs(ds: Any, demo_id: int, lambdas: list[float]) -> list[int]:
    """Finished RidgeRBF runs on ``demo_id`` (closed form, milliseconds each)."""
    from app.core import RidgeRBF

    demo = ds.store.get_demonstration(demo_id)
    ids = []
    for lam in lambdas:
        est = RidgeRBF(n_features=8, lambda2=lam).fit(demo.t, demo.q, joint_names=demo.joint_names)
        with ds.store.transaction():
            rid = ds.store.create_run("ridge", 0.0, lam, [demo_id], {"n_features": 8})
            ds.store.save_primitive(rid, est.primitive_)
            ds.store.update_run(rid, status="done", progress=100.0)
        ids.append(rid)
    return ids


@pytest.fixture
def ds(tmp_path: Path) -> Any:
    with make_dashboard(tmp_path / "s.sqlite", start_player=False) as ds:
        yield ds


def test_four_ghosts_with_legend_and_the_same_colours_on_the_plots(ds: Any) -> None:
    from app.ui.common.plots import GHOST_STROKES
    from app.ui.common.scene import GHOST_COLORS

    view = ds.dash
    demo_id = view.current_demo_id()
    runs = ridge_runs(ds, demo_id, [1e-6, 1e-4, 1e-2, 1.0, 10.0])
    view.ctx.poll()
    view.set_ghosts(runs[:4])
    assert view.ghost_runs() == runs[:4]
    scene = view.scene
    assert len(scene.ghosts) == 4 and all(g.frame.visible for g in scene.ghosts)
    assert sum(t.visible for t in scene.ghost_traces) == 4
    # the legend names the demonstration and every ghost, in the scene's colours
    legend = view.ghost_legend()
    assert legend[0][0].startswith("demonstration") and [c for _, c in legend[1:]] == list(GHOST_COLORS)
    assert view.panels["compare"].wait_idle(30)  # the Compare tab follows the clip after the callback
    html = view.panels["compare"].legend.content
    assert all(f"run #{r} ridge" in html for r in runs[:4]) and "rgb(30,160,70)" in html
    # the joint plots overlay the same runs in the same colours
    plots = view.plots
    assert plots.ghost_labels == [f"run #{r} ridge" for r in runs[:4]]
    strokes = [s["stroke"] for s in plots.joint_plots[0].series[2:6]]
    assert strokes == list(GHOST_STROKES)
    data = plots.joint_plots[3].data
    assert all(np.isfinite(np.asarray(data[k])).any() for k in range(1, 6))
    # positions and accelerations, every joint
    plots.quantity.value = "acceleration [rad/s²]"
    plots._retitle()
    assert plots.joint_plots[6].title.endswith("[rad/s²]")
    acc = np.asarray(plots.joint_plots[6].data[2])
    assert np.nanmax(np.abs(acc)) > 1e-3  # accelerations, not angles
    # a fifth is refused, one can be removed, Clear goes back to the stored one alone
    compare = view.panels["compare"]
    with pytest.raises(ValueError, match="at most 4 ghosts"):
        compare.add_ghost(runs[4])
    compare.remove_ghost(runs[1])
    assert view.ghost_runs() == [runs[0], runs[2], runs[3]] and not scene.ghosts[3].frame.visible
    view.set_ghosts([])
    assert view.ghost_runs() == [max(runs)]  # the newest run on this demonstration, as before
    # the frame loop applies every ghost's track
    view.set_ghosts(runs[:4])
    view._render(0.3)


def test_log_axis_ticks_label_decades_and_2_5_on_a_short_range() -> None:
    from app.ui.compare.tradeoff import MAX_DECADE_LABELS, log_ticks

    (lo, hi), splits, labels = log_ticks([120.0, 130.0])  # within one decade: 100, 200, 500, 1000
    assert (lo, hi) == (100.0, 1000.0) and [t for t in labels if t] == ["100", "200", "500", "1000"]
    assert splits == sorted(splits) and len(splits) == 10
    (lo, hi), splits, labels = log_ticks([3e-3, 0.0, np.nan, 800.0])  # six decades: each labelled once
    assert (lo, hi) == (1e-3, 1e3) and [t for t in labels if t] == ["0.001", "0.01", "0.1", "1", "10", "100", "1000"]
    (lo, hi), splits, labels = log_ticks([1e-12, 3e4])  # seventeen: grid at decades, few labels
    assert (lo, hi) == (1e-12, 1e5) and len(splits) == 18
    assert 2 <= sum(t is not None for t in labels) <= MAX_DECADE_LABELS + 1 and labels[-1] == "1e5"
    assert log_ticks([])[0] == (1.0, 10.0)


def test_tradeoff_plot_has_every_run_over_the_frontier(ds: Any) -> None:
    from app.ui.compare.tradeoff import frontier_cache

    view = ds.dash
    demo_id = view.current_demo_id()
    runs = ridge_runs(ds, demo_id, [1e-6, 1e-3, 1.0])
    view.ctx.poll()
    compare = view.panels["compare"]
    compare.redraw()
    assert frontier_cache(view.ctx).wait_idle(60)
    assert wait_for(lambda: compare.tradeoff.frontier is not None, 10)
    plot = compare.tradeoff.plot
    assert plot.title == "Trade-off and frontier"
    labels = [s["label"] for s in plot.series]
    assert labels[1] == "frontier" and "ridge" in labels
    data = [np.asarray(c, dtype=float) for c in plot.data]
    ridge = data[labels.index("ridge")]
    assert int(np.isfinite(ridge).sum()) == 3
    # no run beats the physical limit: each point sits on or above the frontier
    fr, fa = compare.tradeoff.frontier
    x = data[0]
    # the frontier line has a value at every x inside its range (runs' x too): no gap for the
    # browser to draw as a drop to the axis floor
    fcol = data[1]
    inside = (x >= fr[fa > 0].min()) & (x <= fr[fa > 0].max())
    assert np.all(np.isfinite(fcol[inside]))
    for i in np.flatnonzero(np.isfinite(ridge)):
        assert ridge[i] >= 0.98 * np.interp(np.log(x[i]), np.log(fr), fa)
    # the log acceleration axis: whole decades around every point and the frontier, a grid line
    # at each 1..9 x 10^k, labels at the decades only (uPlot's own labels every one of them)
    axis, (lo, hi) = plot.axes[1], plot.scales["y"]["range"]
    ys = np.concatenate([c[np.isfinite(c) & (c > 0)] for c in data[1:]])
    assert lo <= ys.min() and ys.max() <= hi and hi / lo >= 10 and np.log10(hi / lo) % 1 == 0
    assert len(axis["splits"]) == len(axis["values"]) and axis["splits"][0] == lo and axis["splits"][-1] == hi
    labelled = [v for v, text in zip(axis["splits"], axis["values"], strict=True) if text is not None]
    assert labelled and all(abs(np.log10(v) - round(np.log10(v))) < 1e-9 for v in labelled)
    # the status counts points, once each: a run drawn twice (e.g. highlighted as a ghost) is one run
    def counted() -> int:
        return int(compare.tradeoff.status.content.split(" run(s)")[0].split()[-1])

    before = counted()
    pairs = {(x[i], c[i]) for c in data[2:] for i in np.flatnonzero(np.isfinite(c))}
    assert before == len(pairs)
    rx = x[np.isfinite(ridge)]
    compare.tradeoff.set_points("again", rx, ridge[np.isfinite(ridge)], label="the same runs highlighted")
    assert counted() == before
    compare.tradeoff.set_points("again", [], [])
    # another panel's points (a sweep) join the plot under their own label
    compare.tradeoff.set_points("sweep", [0.01, 0.02], [500.0, 300.0], label="λ sweep", color="rgb(0,0,0)")
    assert "λ sweep" in [s["label"] for s in plot.series]
    assert counted() == before + 2
    # figure out: CSV and SVG through app.export.figures
    compare.download_tradeoff("csv")
    name, body = view.downloads[-1]
    assert name == "tradeoff.csv" and "frontier" in body.decode() and "λ sweep" in body.decode()
    compare.download_tradeoff("svg")
    name, body = view.downloads[-1]
    assert name == "tradeoff.svg" and body.lstrip().startswith(b"<?xml") and b"Trade-off and frontier" in body
    del runs


def test_runs_table_sorts_renames_pins_deletes_and_undoes(ds: Any) -> None:
    view = ds.dash
    demo_id = view.current_demo_id()
    a, b, c = ridge_runs(ds, demo_id, [1e-2, 1e-6, 1.0])
    view.ctx.poll()
    compare = view.panels["compare"]
    compare.sort_by.value = "λ2"
    compare.refresh_table()
    assert [r["id"] for r in compare.rows] == [b, a, c]
    compare.sort_by.value = "res. norm"
    compare.refresh_table()
    res = [r["residual_norm"] for r in compare.rows]
    assert res == sorted(res)
    # pick b: rename, note, pin (pinned first whatever the order)
    compare.run_pick.value = next(k for k, v in compare._run_labels.items() if v == b)
    compare.run_name.value = "smooth-ish"
    for action in ("Rename", "Pin"):
        compare.run_action(action)
    compare.run_note.value = "use this one"
    compare.run_action("Note")
    run = ds.store.get_run(b)
    assert (run.name, run.note, run.pinned) == ("smooth-ish", "use this one", True)
    assert compare.rows[0]["id"] == b and "smooth-ish" in compare.table.content
    assert "λ1" in compare.table.content and "demo " in compare.table.content  # which λ's and which data
    # the table as CSV and LaTeX
    compare.download_table("csv")
    rows = list(csv.DictReader(io.StringIO(view.downloads[-1][1].decode())))
    assert [int(r["label"].split()[0][1:]) for r in rows] == [r["id"] for r in compare.rows]
    compare.download_table("tex")
    tex = view.downloads[-1][1].decode()
    assert "\\begin{tabular}{lccc}" in tex and "smooth-ish" in tex
    # two runs side by side
    view.set_ghosts([a, b])
    assert view.ghost_runs() == [a, b] and compare.wait_idle(30)
    side = compare.side_by_side.content
    assert f"#{a} ridge" in side, side
    assert f"#{b} ridge" in side and "res. norm" in side, side
    # delete (headless: no dialog) and undo
    compare.delete_run(a)
    assert a not in [r.id for r in ds.store.list_runs()] and view.ghost_runs() == [b]
    assert not compare.undo_button.disabled and f"run {a}" in compare.undo_button.label
    compare.undo()
    assert ds.store.get_run(a).status == "done" and ds.store.primitive_for_run(a) is not None
    assert compare.undo_button.disabled


def test_joint_plots_download_as_csv_and_png(ds: Any) -> None:
    view = ds.dash
    demo_id = view.current_demo_id()
    (run,) = ridge_runs(ds, demo_id, [1e-4])
    view.set_ghosts([run])
    view.download_joint_plots("csv")
    name, body = view.downloads[-1]
    text = body.decode()
    header = text.splitlines()[0]
    assert name == "joint-plots.csv" and "demonstration" in header and f"run #{run} ridge" in header
    assert len(text.splitlines()) > 100
    view.download_joint_plots("png")
    name, body = view.downloads[-1]
    assert name == "joint-plots.png" and body[:8] == b"\x89PNG\r\n\x1a\n"


def add_recording(ds: Any, name: str, n: int = 400, windows: tuple[tuple[int, int], ...] = ((0, 200), (200, 400))) -> tuple[int, list[int]]:
    from app.data.recording import Recording
    from tests.test_ui_training import small_movement

    t, q = small_movement(ds.robot, n)
    rec_id = ds.store.add_recording(Recording(t=t, q=q, joint_names=tuple(ds.robot.joint_names),
                                              sample_rate=float(n), name=name))
    return rec_id, ds.store.add_demonstrations(rec_id, list(windows))


def test_trim_flag_and_sets_across_recordings_in_the_dashboard(ds: Any) -> None:
    view = ds.dash
    rec_a, (a1, a2) = add_recording(ds, "serve_a.txt")
    rec_b, (b1, b2) = add_recording(ds, "serve_b/with slash.txt")
    view.ctx.poll()
    view.select(rec_a, a1)
    cur = view.curation
    before = ds.store.get_recording(rec_a)
    # trim a1 to 0.05–0.60 s (its neighbour keeps its window; lengths differ now)
    cur.start.value, cur.stop.value = 0.05, 0.60
    cur.trim(0.05, 0.60)
    d = {x.id: x for x in ds.store.list_demonstrations(rec_a)}
    assert (d[a1].start, d[a1].stop) == (20, 240) and (d[a2].start, d[a2].stop) == (200, 400)
    assert view._clip.q.shape[0] == 220 and view._clip.duration == pytest.approx(219 / 400)
    assert np.array_equal(ds.store.get_recording(rec_a).q, before.q)  # the recording never changes
    assert cur.window.value == (0.05, 0.6)
    with pytest.raises(ValueError, match="stop must be at least"):
        cur.trim(0.3, 0.3)
    # flag a2 rejected with a note: the list shows it, training leaves it out
    view.select(rec_a, a2)
    cur.flag.value, cur.note.value = "reject", "racket slipped"
    cur.save()
    assert any("✗ reject" in o and "racket slipped" in o for o in view.recordings.demo.options)
    view.select(rec_a, a1)
    view.recordings.train_set.value = "all demonstrations of this recording"
    assert view.selected_demo_ids() == [a1]
    cur.include_rejected.value = True
    assert view.selected_demo_ids() == [a1, a2]
    cur.include_rejected.value = False
    # a set from two recordings (uploaded as separate files)
    cur.set_name.value = "pair"
    sid = cur.set_action("New")
    view.select(rec_b, b2)
    cur.set_action("Add demo")
    assert ds.store.get_set(sid).demo_ids == (a1, b2)
    assert "set: pair" in view.recordings.train_set.options
    view.recordings.train_set.value = "set: pair"
    assert view.selected_demo_ids() == [b2, a1]  # the playing one first
    sel = view.selection()
    assert (sel.set_id, sel.set_name, sel.demo_ids) == (sid, "pair", (b2, a1))
    assert f"demo {a1}" in cur.set_info.content and "serve\\_b/with slash.txt" in cur.set_info.content
    # one number per demonstration, everywhere
    assert view.recordings.demo.value.startswith(f"demo {b2} ") and f"demo {b2} of" in view.status.content
    # a run of the set says so in the runs table
    rid = ds.store.create_run("clsdp", 0.1, 1e-6, [b2, a1], {"set_id": sid, "set_name": "pair"})
    view.ctx.poll()
    assert next(r for r in view.panels["compare"].rows if r["id"] == rid)["demonstrations"] == "set pair"
    # delete the set, then undo from the Recordings tab
    cur.set_action("Delete")
    assert ds.store.list_sets() == []
    view.ctx.poll()
    assert not view.recordings.undo_button.disabled
    view.recordings.undo()
    assert ds.store.get_set(sid).demo_ids == (a1, b2)


def test_train_form_defects_tolerance_double_click_status_and_metrics(tmp_path: Path) -> None:
    """Defects 5 (tolerance 0 refused in the form), 7 (a double click queues one
    run), 8 (after a restart the status line tells of the stored runs), 6 (an
    uploaded model's table numbers are recomputed, not the file's)."""
    from app.core import RidgeRBF
    from app.ui.export.panel import store_uploaded
    from tests.test_ui_training import panel_of

    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        panel = panel_of(ds)
        view = ds.dash
        panel.method.value = "LSDP (selected demonstration)"
        panel.tol.value = 0.0
        n = len(ds.store.list_runs())
        assert panel.train() is None and len(ds.store.list_runs()) == n
        assert any("tolerance must be > 0" in body for _, body, _ in view.messages)
        panel.tol.value = 1e-3
        panel.n_init.value, panel.max_iter.value = 15, 2
        first = panel.train()
        assert panel.train() == first  # the second click of a double click
        assert len(ds.store.list_runs()) == n + 1
        assert any(t == "Already queued" for t, _, _ in view.messages)
        panel.cancel(first)
        # an uploaded model whose file claims wrong numbers
        demo = ds.store.get_demonstration(view.current_demo_id())
        prim = RidgeRBF(n_features=8, lambda2=1e-4).fit(demo.t, demo.q, joint_names=demo.joint_names).primitive_
        from dataclasses import replace

        liar = replace(prim, metrics={"n_parameters": 1, "residual_norm": 123.0, "acceleration_norm": 0.5})
        up = store_uploaded(ds.store, liar, "liar.json")
        n_par, acc, res = panel.table.row_metrics(ds.store.get_run(up))
        from app.core.model.metrics import n_parameters

        assert res != 123.0 and acc != 0.5 and n_par == n_parameters(prim)
        assert abs(res - float(np.linalg.norm(demo.q - prim.evaluate(demo.t)))) < 1e-6
    # a restart: the status line says what is stored
    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        panel = panel_of(ds)
        assert panel.live_line.content != "No run yet." and "run(s) stored" in panel.live_line.content
