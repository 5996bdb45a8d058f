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
    from app.ui.plots import GHOST_STROKES
    from app.ui.scene import GHOST_COLORS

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


def test_tradeoff_plot_has_every_run_over_the_frontier(ds: Any) -> None:
    from app.ui.tradeoff import frontier_cache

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
    for i in np.flatnonzero(np.isfinite(ridge)):
        assert ridge[i] >= 0.98 * np.interp(np.log(x[i]), np.log(fr), fa)
    # another panel's points (a sweep) join the plot under their own label
    compare.tradeoff.set_points("sweep", [0.01, 0.02], [500.0, 300.0], label="λ sweep", color="rgb(0,0,0)")
    assert "λ sweep" in [s["label"] for s in plot.series]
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
    assert view.ghost_runs() == [a, b]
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
