"""The Compare tab: several ghosts with a legend, two or more runs' Table-1
numbers side by side, the trade-off plot, and the runs table (sortable;
rename, note, pin, delete with undo; CSV and LaTeX).

Registered as panel ``"compare"`` (tab "Compare"); one per browser tab.
Other panels reach the trade-off plot as ``view.panels["compare"].tradeoff``.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from app.ui.common.latest import Latest
from app.ui.common.run_metrics import demo_windows, metrics_for
from app.ui.common.scene import GHOST_COLORS, MAX_GHOSTS
from app.ui.common.text import _esc, _num, format_lambda
from app.ui.common.widgets import FORMATS, _clicked
from app.ui.compare.tradeoff import METHOD_COLORS, PointSeries, TradeoffPlot, frontier_cache

#: Sort orders of the runs table: label → (key, descending).
SORTS: dict[str, tuple[str, bool]] = {
    "newest first": ("id", True),
    "oldest first": ("id", False),
    "method": ("method", False),
    "λ1": ("lambda1", False),
    "λ2": ("lambda2", False),
    "parameters": ("n_parameters", False),
    "acc. norm": ("acceleration_norm", False),
    "res. norm": ("residual_norm", False),
    "status": ("status", False),
}
NONE = "—"
#: Rows of the runs table sent to the browser (the CSV and LaTeX files have all).
TABLE_SHOWN = 100


def _rgb(c: tuple[int, int, int]) -> str:
    return f"rgb({c[0]},{c[1]},{c[2]})"


class ComparePanel:
    """Widgets of the Compare tab of one view. Build inside the tab's context."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self.ctx = view.ctx
        self.store = view.store
        gui = view.gui
        self._lock = threading.RLock()
        self._run_labels: dict[str, int] = {}
        self.rows: list[dict[str, Any]] = []  # the runs table as shown (sorted)
        #: the training runs and demonstration windows of the last store read
        #: (refresh() runs on every store change, so a redraw or a sort never reads again)
        self._runs: list[Any] | None = None
        self._windows: dict[int, tuple[int, int]] | None = None

        self.legend = gui.add_html("")
        self.run_pick = gui.add_dropdown("Run", (NONE,), hint="A finished run: add it as a ghost, or act on it below")
        self.ghost_actions = gui.add_button_group("Ghosts", ("Add", "Remove", "Clear"))
        self.side_by_side = gui.add_html("")
        self.tradeoff = TradeoffPlot(gui, guard=view.guard)
        self.tradeoff.on_point_click(None, lambda run_id, client=None: self.load_run(int(run_id), client=client))
        self.tradeoff_download = gui.add_button_group("Trade-off figure", ("Download CSV", "SVG", "PNG"))
        with gui.add_folder("Runs table", expand_by_default=True):
            self.sort_by = gui.add_dropdown("Sort by", tuple(SORTS), initial_value="newest first")
            self.table = gui.add_html("")
            self.run_name = gui.add_text("Run name", "")
            self.run_note = gui.add_text("Run note", "")
            self.run_actions = gui.add_button_group("Selected run", ("Rename", "Note", "Pin", "Delete run"))
            self.undo_button = gui.add_button("Undo delete", disabled=True)
            self.table_download = gui.add_button_group("Runs table file", ("Download CSV", "LaTeX"))

        guard = view.guard
        self.ghost_actions.on_click(guard(self._on_ghost_action, title="Ghosts not changed"))
        self.run_pick.on_update(guard(self._on_pick))
        self.sort_by.on_update(guard(lambda _e: self.resort()))
        self.run_actions.on_click(guard(self._on_run_action, title="Run not changed"))
        self.undo_button.on_click(guard(lambda e: self.undo(client=e.client), title="Nothing undone"))
        self.tradeoff_download.on_click(guard(self._on_tradeoff_download, title="No figure"))
        self.table_download.on_click(guard(self._on_table_download, title="No table"))
        #: legend, side-by-side numbers and trade-off points follow the clip on their own thread
        self._later = Latest(f"lsdp-compare-{id(self):x}")
        view.on_clip(self._redraw_soon)
        self._version = -1  # data_version the table was last read at
        self._unsubscribe = self.ctx.subscribe(self._on_store_change)
        self.refresh()

    # ------------------------------------------------------------ reading
    def selected_run(self) -> int | None:
        """The run picked in the Run dropdown (None: none)."""
        return self._run_labels.get(str(self.run_pick.value))

    def _label(self, run: Any) -> str:
        name = f" {run.name}" if run.name else ""
        return f"#{run.id}{name} {run.method} λ1={format_lambda(run.lambda1)} λ2={format_lambda(run.lambda2)}"

    def _runs_of_demo(self, demo_id: int | None, runs: list[Any]) -> list[Any]:
        if demo_id is None:
            return []
        ghosts = self.view.ghost_runs()
        return [r for r in runs if r.status == "done" and r.primitive_id is not None
                and (demo_id in r.demo_ids or (not r.demo_ids and r.id in ghosts))]

    def _read_runs(self) -> list[Any]:
        """The training runs, without their histories (one query); analysis runs
        (λ sweeps, ranking checks) are not trainings and stay out of the table."""
        return self.store.list_runs(history=False, kind="training")

    # ------------------------------------------------------------ drawing
    def refresh(self) -> None:
        """Re-read the runs (store changed): dropdown, table, points."""
        if self.view.closed:  # (view's hook: the tab is gone, its poller callback may still come)
            return
        with self.view.gui_batch():
            self._refresh()

    def _on_store_change(self) -> None:
        """The poller saw a write: re-read, unless this panel read that version already
        (its own pin / rename / note refreshed it in the callback)."""
        if self.ctx.data_version() != self._version:
            self.refresh()

    def _refresh(self) -> None:
        self._version = self.ctx.data_version()  # (before reading: a write meanwhile reads again)
        runs = self._read_runs()
        windows = demo_windows(self.store)
        self._runs, self._windows = runs, windows
        done = [r for r in runs if r.status == "done" and r.primitive_id is not None]
        labels = {self._label(r): int(r.id) for r in reversed(done)}
        with self._lock:
            picked = self._run_labels.get(str(self.run_pick.value))
            self._run_labels = labels
            options = tuple(labels) or (NONE,)
            if tuple(self.run_pick.options) != options:
                self.run_pick.options = options
            again = next((lab for lab, rid in labels.items() if rid == picked), None)
            if again is not None and self.run_pick.value != again:  # the same run, renamed or not
                self.run_pick.value = again
        undo = self.store.list_trash()
        self.undo_button.disabled = not undo
        self.undo_button.label = f"Undo delete of {undo[0].label}" if undo else "Undo delete"
        self.refresh_table(runs, windows)
        self.redraw(runs, windows)

    def _redraw_soon(self) -> None:
        """The view shows a new clip: redraw after the callback returned (the newest clip wins)."""
        def later() -> None:
            self.ctx.wait_quiet(0.0)  # after the callback that changed the clip returned
            if not self.view.closed:
                self.redraw()

        self._later.submit(later)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the redraws asked for are done (tests); False on timeout."""
        return self._later.wait_idle(timeout)

    def redraw(self, runs: list[Any] | None = None, windows: dict[int, tuple[int, int]] | None = None) -> None:
        """Legend, side-by-side numbers and trade-off points for the view's clip
        (under the view's lock: a late redraw never shows an older clip)."""
        with self.view.lock:
            self._redraw(self._runs if runs is None else runs, self._windows if windows is None else windows)

    def _redraw(self, runs: list[Any] | None, windows: dict[int, tuple[int, int]] | None = None) -> None:
        view = self.view
        legend = view.ghost_legend()
        items = "".join(
            f"<span style='display:inline-block;margin-right:8px'><span style='display:inline-block;width:10px;"
            f"height:10px;border-radius:5px;background:{_rgb(c)};margin-right:3px'></span>{_esc(lab)}</span>"
            for lab, c in legend
        )
        note = "" if len(legend) > 1 else " · no ghost (pick a run and Add)"
        self.legend.content = (f"<div style='font-size:0.8em'>{items}<br><span style='opacity:0.7'>solid: the "
                               f"demonstration; translucent: the ghosts (primitives){_esc(note)}</span></div>")
        demo_id = view.current_demo_id()
        ghosts = [r for r in view.ghost_runs() if r is not None]
        self.side_by_side.content = self.side_by_side_html(ghosts, demo_id)
        self._draw_tradeoff(demo_id, ghosts, runs, windows)

    def side_by_side_html(self, run_ids: list[int], demo_id: int | None) -> str:
        """Table-1 numbers of ``run_ids`` (recomputed on ``demo_id``) in columns."""
        if not run_ids:
            return ""
        known = {int(r.id): r for r in (self._runs or [])}
        runs: list[tuple[int, Any]] = []  # (ghost index: its colour, run)
        for k, rid in enumerate(run_ids):
            run = known.get(int(rid))
            if run is None:  # not read yet (or an upload shown from another tab): one lookup
                try:
                    run = self.store.get_run(rid, history=False)
                except KeyError:
                    continue
            runs.append((k, run))
        numbers = metrics_for(self.ctx, [r for _, r in runs], demo_id, self._windows)
        cols = [(k, run, numbers.get(int(run.id), {})) for k, run in runs]
        # A fixed layout inside the panel's padding (the scroll bar overlays the last few
        # pixels): the label column and up to four run columns share the width, and a long
        # cell (a set's name) wraps instead of pushing the last column out of the panel.
        head = "".join(f"<th style='color:{_rgb(GHOST_COLORS[k])}'>#{run.id} {_esc(run.method)}</th>"
                       for k, run, _ in cols)

        def line(title: str, cells: list[str]) -> str:
            return f"<tr><td style='text-align:left'>{title}</td>{''.join(f'<td>{c}</td>' for c in cells)}</tr>"
        rows = [
            line("λ1", [_esc(format_lambda(r.lambda1)) for _, r, _ in cols]),
            line("λ2", [_esc(format_lambda(r.lambda2)) for _, r, _ in cols]),
            line("param.", [_esc(m.get("parameters", "–")) for _, _, m in cols]),
            line("acc. norm", [_num(m.get("acceleration_norm")) for _, _, m in cols]),
            line("res. norm", [_num(m.get("residual_norm")) for _, _, m in cols]),
            line("data", [_esc(self._data_text(r)) for _, r, _ in cols]),
            *self._on_robot_lines(line, [r for _, r, _ in cols]),
        ]
        label_width = 22 if len(cols) > 2 else 28  # percent
        return ("<div class='lsdp-side' style='padding:0 0.75em 0 0.75em;box-sizing:border-box;width:100%'>"
                "<style>.lsdp-side td,.lsdp-side th{padding:1px 2px;overflow-wrap:anywhere;word-break:break-word}"
                "</style><table style='width:100%;table-layout:fixed;font-size:0.75em;text-align:right;"
                f"border-collapse:collapse'><colgroup><col style='width:{label_width}%'></colgroup>"
                f"<tr><th></th>{head}</tr>{''.join(rows)}</table></div>")

    def _on_robot_lines(self, line: Any, runs: list[Any]) -> list[str]:
        """The "on the robot" rows: tracking RMS / max and peak effort on the simulated robot
        (:func:`app.execute.figures.on_robot_figures`, offline, cached)."""
        try:
            from app.execute.figures import on_robot_figures
        except ImportError:  # an installation without the simulated robot (mujoco)
            return []
        figs = []
        for run in runs:
            prim = self.store.primitive_for_run(int(run.id))
            figs.append({"error": "no primitive"} if prim is None else on_robot_figures(prim, self.view.robot))

        def cell(f: dict[str, Any], key: str, scale: float, digits: int) -> str:
            v = f.get(key)
            return _esc(f"{scale * v:.{digits}f}") if isinstance(v, float) and math.isfinite(v) else "–"
        return [
            line("<i>on the robot (sim)</i>", ["" for _ in runs]),
            line("track RMS mrad", [cell(f, "rms", 1e3, 2) for f in figs]),
            line("track max mrad", [cell(f, "max", 1e3, 2) for f in figs]),
            line("peak effort / limit", [cell(f, "effort_ratio", 1.0, 2) for f in figs]),
        ]

    def _data_text(self, run: Any) -> str:
        opts = run.options or {}
        if opts.get("set_name"):
            return f"set {opts['set_name']}"
        if opts.get("source") == "upload":
            return "uploaded"
        ids = list(run.demo_ids)
        return f"demo {ids[0]}" if len(ids) == 1 else f"{len(ids)} demos"

    def _draw_tradeoff(self, demo_id: int | None, ghosts: list[int], runs: list[Any] | None,
                       windows: dict[int, tuple[int, int]] | None = None) -> None:
        if demo_id is None:
            self.tradeoff.set_runs([])
            self.tradeoff.set_frontier(None, None)
            return
        runs = self.store.list_runs("done", history=False, kind="training") if runs is None else runs
        mine = self._runs_of_demo(demo_id, runs)
        numbers = metrics_for(self.ctx, mine, demo_id, windows)
        by_method: dict[str, list[tuple[float, float, int]]] = {}
        ghost_pts: dict[int, tuple[float, float]] = {}
        for r in mine:
            m = numbers.get(int(r.id))
            if not m:
                continue
            pt = (m["residual_norm"], m["acceleration_norm"])
            if r.id in ghosts:
                ghost_pts[r.id] = pt
            by_method.setdefault(str(r.method), []).append((*pt, int(r.id)))
        series = [
            PointSeries(method, np.array([p[0] for p in pts]), np.array([p[1] for p in pts]),
                        METHOD_COLORS.get(method, "rgb(90,90,90)"), 6.0, tuple(p[2] for p in pts))
            for method, pts in sorted(by_method.items())
        ]
        for k, rid in enumerate(ghosts[:MAX_GHOSTS]):
            if rid in ghost_pts:
                r, a = ghost_pts[rid]
                series.append(PointSeries(f"ghost {k + 1} (run #{rid})", np.array([r]), np.array([a]),
                                          _rgb(GHOST_COLORS[k]), 11.0, (int(rid),)))
        self.tradeoff.set_runs(series)
        clip = self.view._clip
        if clip.demo_id != demo_id or clip.t.size < 3:
            return
        window = (windows or demo_windows(self.store)).get(demo_id, (None, None))
        key = ("frontier", demo_id, *window)
        fc = frontier_cache(self.ctx).get(key, clip.t, clip.q, lambda: self._frontier_ready(demo_id),
                                          wanted=lambda: not self.view.closed and self.view.current_demo_id() == demo_id)
        if fc is not None:
            self.tradeoff.set_frontier(fc.residual, fc.acceleration)
        else:
            self.tradeoff.set_frontier(None, None)

    def _frontier_ready(self, demo_id: int) -> None:
        if not self.view.closed and self.view.current_demo_id() == demo_id:  # (view's hook: a closed tab stays still)
            self.redraw()

    # ------------------------------------------------------------ runs table
    def table_rows(self, runs: list[Any] | None = None,
                   windows: dict[int, tuple[int, int]] | None = None) -> list[dict[str, Any]]:
        """Rows of the runs table (sorted as chosen, pinned first): text and numbers.

        The numbers come from the runs' cached metrics (one query); a run whose
        numbers are not known yet shows "–" until the background thread has them."""
        runs = self._read_runs() if runs is None else runs
        demo_id = self.view.current_demo_id()
        numbers = metrics_for(self.ctx, [r for r in runs if r.status == "done"], demo_id, windows)
        rows = []
        for r in runs:
            m = numbers.get(int(r.id), {})
            rows.append({
                "id": int(r.id), "label": f"#{r.id}" + (f" {r.name}" if r.name else ""), "name": r.name,
                "method": str(r.method), "demonstrations": self._data_text(r), "lambda1": float(r.lambda1),
                "lambda2": float(r.lambda2), "status": str(r.status), "pinned": bool(r.pinned),
                "note": r.note, "n_parameters": m.get("n_parameters"), "parameters": m.get("parameters"),
                "acceleration_norm": m.get("acceleration_norm"), "residual_norm": m.get("residual_norm"),
                "time": r.timings.get("fit") if isinstance(r.timings, dict) else None,
            })
        return self.sorted_rows(rows)

    def sorted_rows(self, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """``rows`` in the chosen order (missing numbers last), pinned first."""
        key, desc = SORTS.get(str(self.sort_by.value), ("id", True))

        def sort_key(row: dict[str, Any]) -> Any:
            v = row.get(key)
            missing = v is None or (isinstance(v, float) and not math.isfinite(v))
            return (missing, v if not missing else 0)

        rows = sorted(rows, key=sort_key, reverse=desc)
        if desc:  # keep "missing" last when descending
            rows.sort(key=lambda row: row.get(key) is None)
        rows.sort(key=lambda row: not row["pinned"])
        return rows

    def resort(self) -> None:
        """The Sort by callback: the rows already read, in the new order (no store read)."""
        if not self.rows:
            self.refresh_table()
            return
        self.rows = self.sorted_rows(self.rows)
        self._send_table()

    def refresh_table(self, runs: list[Any] | None = None,
                      windows: dict[int, tuple[int, int]] | None = None) -> None:
        with self.view.gui_batch():
            self.rows = self.table_rows(runs, windows)  # runs None: read them now
            self._send_table()

    def _send_table(self) -> None:
        content = self.table_html(self.rows)
        if self.table.content != content:  # an unchanged table is not sent again
            self.table.content = content

    def table_html(self, rows: list[dict[str, Any]]) -> str:
        if not rows:
            return "<p style='font-size:0.85em;opacity:0.7'>No runs yet.</p>"
        shown = set(self.view.ghost_runs())
        head = ("<tr><th></th><th>run</th><th>method</th><th>data</th><th>λ1</th><th>λ2</th><th>param.</th>"
                "<th>acc.</th><th>res.</th><th>status</th></tr>")
        body = []
        for row in rows[:TABLE_SHOWN]:
            style = " style='font-weight:700'" if row["id"] in shown else ""
            note = f" title='{_esc(row['note'])}'" if row["note"] else ""
            body.append(
                f"<tr{style}><td>{'📌' if row['pinned'] else ''}</td><td{note}>{_esc(row['label'])}"
                f"{' ✎' if row['note'] else ''}</td><td>{_esc(row['method'])}</td>"
                f"<td>{_esc(row['demonstrations'])}</td><td>{_esc(format_lambda(row['lambda1']))}</td>"
                f"<td>{_esc(format_lambda(row['lambda2']))}</td><td>{_num(row['n_parameters'], '.0f')}</td>"
                f"<td>{_num(row['acceleration_norm'])}</td><td>{_num(row['residual_norm'])}</td>"
                f"<td>{_esc(row['status'])}</td></tr>"
            )
        more = (f"<p style='font-size:0.7em;opacity:0.7'>{TABLE_SHOWN} of {len(rows)} runs shown (sort to see "
                "others; the CSV and LaTeX files have all)</p>" if len(rows) > TABLE_SHOWN else "")
        return ("<div style='max-height:300px;overflow:auto'><table style='width:100%;font-size:0.7em;"
                f"border-collapse:collapse;text-align:right;white-space:nowrap'>{head}{''.join(body)}</table></div>"
                + more)

    # ------------------------------------------------------------ actions
    def load_run(self, run_id: int, client: Any = None) -> None:
        """Load run ``run_id`` in this tab (what picking its trade-off point does):
        the Train panel shows it (ghost, plots, ranking, export; ``wait_shown``
        tells when), else the ghost alone."""
        training = self.view.panels.get("training") or getattr(self.view, "training_panel", None)
        if self.ctx.primitive(run_id) is None:
            raise ValueError(f"run #{run_id} has no primitive")
        if training is not None and hasattr(training, "show_run"):
            # on the Train panel's result thread, as its run selector does: the ghost comes
            # first (tens of ms), the Ranking and Export tabs after it; the callback returns now
            training.show_run_later(run_id, client=client)
        else:
            self.view.set_ghosts([run_id])
        label = next((lab for lab, rid in self._run_labels.items() if rid == run_id), None)
        if label is not None:
            self.run_pick.value = label

    def add_ghost(self, run_id: int) -> None:
        """Add run ``run_id`` to the ghosts (at most four)."""
        ghosts = [r for r in self.view.ghost_runs() if r is not None]
        if run_id in ghosts:
            return
        if len(ghosts) >= MAX_GHOSTS:
            raise ValueError(f"at most {MAX_GHOSTS} ghosts: remove one first")
        self.view.set_ghosts([*ghosts, int(run_id)])

    def remove_ghost(self, run_id: int) -> None:
        ghosts = [r for r in self.view.ghost_runs() if r is not None and r != run_id]
        self.view.set_ghosts(ghosts)

    def _on_ghost_action(self, event: Any) -> None:
        self.ghost_action(_clicked(event, self.ghost_actions))

    def ghost_action(self, action: str) -> None:
        """"Add" / "Remove" the picked run as a ghost, or "Clear" them."""
        if action == "Clear":
            self.view.set_ghosts([])
            return
        run_id = self.selected_run()
        if run_id is None:
            raise ValueError("pick a run first")
        self.add_ghost(run_id) if action == "Add" else self.remove_ghost(run_id)

    def _on_pick(self, event: Any) -> None:
        run_id = self.selected_run()
        if run_id is None:
            return
        run = self.store.get_run(run_id, history=False)
        self.run_name.value = run.name
        self.run_note.value = run.note

    def _on_run_action(self, event: Any) -> None:
        self.run_action(_clicked(event, self.run_actions), client=event.client)

    def run_action(self, action: str, client: Any = None) -> None:
        """"Rename", "Note", "Pin" (toggles) or "Delete run" (asks first) the picked run."""
        run_id = self.selected_run()
        if run_id is None:
            raise ValueError("pick a run first")
        if action == "Rename":
            self.store.rename_run(run_id, self.run_name.value)
        elif action == "Note":
            self.store.note_run(run_id, self.run_note.value)
        elif action == "Pin":
            self.store.pin_run(run_id, not self.store.get_run(run_id, history=False).pinned)
        elif action in ("Delete run", "Delete"):
            self._confirm_delete(run_id, client)
            return
        self.refresh()

    def _confirm_delete(self, run_id: int, client: Any) -> None:
        target = client if client is not None else self.view.client
        if target is None:  # headless: no dialog to ask in
            self.delete_run(run_id)
            return
        with target.gui.add_modal(f"Delete run #{run_id}?") as modal:
            target.gui.add_markdown("Its primitive goes with it. **Undo delete** brings both back.")
            yes = target.gui.add_button("Delete", color="red")
            no = target.gui.add_button("Keep it")

        def _yes(_e: Any) -> None:
            modal.close()
            self.view.run_guarded(lambda: self.delete_run(run_id), client)

        yes.on_click(_yes)
        no.on_click(lambda _e: modal.close())

    def delete_run(self, run_id: int) -> None:
        """Delete run ``run_id`` (undoable); its ghost goes."""
        self.store.delete_run(run_id)
        self.ctx.forget_run(run_id)
        if run_id in self.view.ghost_runs():
            self.remove_ghost(run_id)
        self.view.notify_all("Run deleted", f"run #{run_id} (Undo delete brings it back)")
        self.refresh()

    def undo(self, client: Any = None) -> None:
        back = self.store.undo_delete()
        self.view.notify("Restored", back.label, color="green", client=client)
        self.refresh()

    # ------------------------------------------------------------ downloads
    def _on_tradeoff_download(self, event: Any) -> None:
        self.download_tradeoff(FORMATS[_clicked(event, self.tradeoff_download)], client=event.client)

    def download_tradeoff(self, fmt: str, client: Any = None) -> None:
        """Send the trade-off plot as ``fmt`` ("csv", "svg", "png")."""
        from app.export import figures

        fig = self.tradeoff.figure()
        data = figures.to_csv(fig).encode() if fmt == "csv" else figures.to_image(fig, fmt)
        self.view.download(f"tradeoff.{fmt}", data, client=client)

    def _on_table_download(self, event: Any) -> None:
        self.download_table("tex" if _clicked(event, self.table_download) == "LaTeX" else "csv", client=event.client)

    def download_table(self, fmt: str, client: Any = None) -> None:
        """Send the runs table as CSV (``"csv"``) or as a Table-1 LaTeX table (``"tex"``)."""
        from app.export import figures

        rows = self.rows or self.table_rows()
        text = figures.runs_table_latex(rows) if fmt == "tex" else figures.runs_table_csv(rows)
        self.view.download(f"runs.{fmt}", text.encode(), client=client)

    def close(self) -> None:
        self._later.close()
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None


def attach(view: Any) -> ComparePanel:
    """Factory for ``register_panel("compare", "Compare", attach)``."""
    return ComparePanel(view)
