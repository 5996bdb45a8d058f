"""The Tuning tab: start a λ sweep as a job, see its points, let a rule choose λ's, load a point.

- **Sweep**: method (LSDP on each selected demonstration, or cLSDP on them
  jointly), the λ1 and λ2 grids (``A:B:n`` log-spaced, or ``a,b,c``),
  cross-validation folds, parallel fits (joblib processes in the worker) or
  a Dask scheduler address, iterations per fit; **Start sweep** / **Cancel
  sweep**, a progress bar and a status line. The sweep is one run of the job
  method ``"sweep"`` (:func:`app.jobs.sweep.submit_sweep`): its history is
  the rows, its primitive the fit the knee chose.
- **Points**: every λ pair's fit (the mean over demonstrations for LSDP) goes
  to the Compare tab's trade-off plot as the series ``"sweep"`` (when that
  panel is there) and into the **Sweep point** list; **Load point** shows
  that λ pair's run on the ghost — the stored run when there is one, else a
  fit in the worker at exactly those λ's (deterministic: the sweep's point).
  A click on a point of the trade-off plot does the same when the plot
  offers clicks.
- **Choose λ's**: **Knee**, **Target residual** (with the tolerance, e.g.
  ``0.5%`` or ``0.01rad``) and **Cross-validation** (one-standard-error
  rule) pick a point from the sweep's rows and load it; the reason is shown.

No callback fits or computes: the sweep runs in the job worker, the rules
are :func:`app.jobs.sweep.choices`, and heavier store reads happen on one
private thread.
"""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from app.core.evaluate.selection import Choice

__all__ = ["TuningPanel", "attach", "register", "SWEEP_METHODS", "CV_LABELS"]

SWEEP_METHODS = {"LSDP (each selected demonstration)": "lsdp", "cLSDP (selected demonstrations jointly)": "clsdp"}
CV_LABELS = {"none": "none", "over demonstrations": "demos", "interleaved samples": "samples"}
RULES = ("Knee", "Target residual", "Cross-validation")
_RULE_KEYS = {"Knee": "knee", "Target residual": "target", "Cross-validation": "cv"}
#: Seconds between two reads of a running sweep's rows.
REFRESH_S = 0.5
_NONE = "—"


def _fmt(v: float) -> str:
    return f"{v:.3g}" if math.isfinite(v) else "?"


def _lambda_words() -> tuple[str, str]:
    import inspect

    from app.core.lsdp import LSDP

    if "penalty" in inspect.signature(LSDP.__init__).parameters:
        return "λ1 (rel. to λ1_max)", "λ2 (normalised time)"
    return "λ1 (eq. 1)", "λ2 (eq. 1)"


class TuningPanel:
    """The Tuning tab of one view (see the module docstring)."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self.store = view.store
        self.jobs = view.jobs
        self._lock = threading.RLock()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-tuning")
        self.run_id: int | None = None        # the sweep shown
        self.rows: list[dict[str, Any]] = []  # its rows so far
        self.points: list[dict[str, Any]] = []  # one per λ pair (means over demonstrations)
        self.pending_load: dict[int, str] = {}  # run id -> why it was started
        self.loaded_run: int | None = None
        self.last_choice: Choice | None = None
        self._last_read = 0.0
        self._closed = False
        self._hooked = False
        w1, w2 = _lambda_words()
        gui = view.gui
        self.intro = gui.add_markdown(
            "**λ sweep**: fit a grid of λ's in the worker (in parallel), see the points, "
            f"let a rule choose. λ's are the estimator's: {w1}, {w2}.")
        self.method = gui.add_dropdown("Sweep method", tuple(SWEEP_METHODS), initial_value=next(iter(SWEEP_METHODS)))
        self.grid1 = gui.add_text("λ1 grid", "1e-4:1e-1:6", hint=f"{w1}: LOW:HIGH:N on a log scale, or a,b,c")
        self.grid2 = gui.add_text("λ2 grid", "1e-8:1e-4:6", hint=f"{w2}: LOW:HIGH:N on a log scale, or a,b,c")
        self.cv = gui.add_dropdown("Cross-validation", tuple(CV_LABELS), initial_value="none",
                                   hint="over demonstrations: cLSDP leaves one out; LSDP scores each fit "
                                        "on the other demonstrations. Interleaved samples: 5 folds")
        with gui.add_folder("Where the fits run", expand_by_default=False):
            self.n_jobs = gui.add_number("Parallel fits", 2, min=1, max=64, step=1,
                                         hint="joblib worker processes inside the job worker")
            self.dask = gui.add_text("Dask scheduler", "", hint="tcp://host:8786 runs the fits on that "
                                                                "cluster; empty: this machine")
            self.max_iter = gui.add_number("Iterations per fit", 0, min=0, max=200, step=1,
                                           hint="0: the estimator's default")
        self.start = gui.add_button("Start sweep", hint="Queue the sweep as a job")
        self.cancel = gui.add_button("Cancel sweep", color="red", disabled=True)
        self.progress = gui.add_progress_bar(0.0, animated=False)
        self.status = gui.add_markdown("No sweep yet.")
        with gui.add_folder("Choose λ's", expand_by_default=True):
            self.tolerance = gui.add_text("Target residual", "0.5%",
                                          hint="'0.5%' of the signal norm, or '0.01rad' RMS")
            self.rule = gui.add_button_group("Choose", RULES)
            self.reason = gui.add_markdown("")
        self.point = gui.add_dropdown("Sweep point", (_NONE,), initial_value=_NONE)
        self.load = gui.add_button("Load point", hint="Show this λ pair's fit on the ghost")

        guard = view.guard
        self.start.on_click(guard(lambda e: self.start_sweep(client=e.client), title="Sweep not started"))
        self.cancel.on_click(guard(lambda _e: self.cancel_sweep(), title="Not cancelled"))
        self.rule.on_click(guard(lambda e: self.choose(_RULE_KEYS[self.rule.value], client=e.client),
                                 title="No choice"))
        self.load.on_click(guard(lambda e: self.load_selected(client=e.client), title="Not loaded"))
        self._unsub = self.jobs.subscribe(self._on_event) if self.jobs is not None else (lambda: None)
        self._hook_tradeoff()

    # ------------------------------------------------------------ sweep
    def start_sweep(self, client: Any = None) -> int:
        """Queue a sweep of the grids on the selected demonstrations; returns its run id."""
        from app.core.evaluate.selection import parse_grid
        from app.jobs.sweep import submit_sweep

        if self.jobs is None:
            raise ValueError("this dashboard has no job worker")
        demo_ids = self.view.selected_demo_ids()
        if not demo_ids:
            raise ValueError("select a demonstration first (Recordings tab)")
        method = SWEEP_METHODS[self.method.value]
        cv = CV_LABELS[self.cv.value]
        if cv == "demos" and len(demo_ids) < 2:
            raise ValueError("cross-validation over demonstrations needs at least 2 selected demonstrations")
        l1s, l2s = parse_grid(self.grid1.value), parse_grid(self.grid2.value)
        estimator: dict[str, Any] = {}
        if int(self.max_iter.value) > 0:
            estimator["max_iter"] = int(self.max_iter.value)
        dask = self.dask.value.strip() or None
        run_id = submit_sweep(self.jobs, demo_ids, method=method, lambda1s=l1s, lambda2s=l2s, cv=cv,
                              n_jobs=int(self.n_jobs.value), dask=dask, estimator=estimator,
                              tolerance=self.tolerance.value.strip() or None)
        with self._lock:
            self.run_id, self.rows, self.points = run_id, [], []
        self.progress.value = 0.0
        self.progress.animated = True
        self.cancel.disabled = False
        self.status.content = (f"Sweep run #{run_id} queued: {len(l1s)} × {len(l2s)} λ's on "
                               f"{len(demo_ids)} demonstration(s).")
        self._publish([])
        return run_id

    def cancel_sweep(self) -> None:
        if self.run_id is not None and self.jobs is not None:
            self.jobs.cancel(self.run_id)

    def show_sweep(self, run_id: int) -> None:
        """Show an earlier sweep run's points (e.g. after a restart)."""
        with self._lock:
            self.run_id = int(run_id)
        self._refresh(final=True)

    def _on_event(self, event: dict[str, Any]) -> None:
        """JobManager thread: only cheap GUI updates; reads go to the pool."""
        if self._closed:
            return
        run_id = event.get("run_id")
        kind = event.get("kind")
        if run_id in self.pending_load and kind == "done":
            self._pool.submit(self._show_loaded, int(run_id))
            return
        if run_id != self.run_id:
            return
        if kind == "progress":
            pct = event.get("progress")
            if isinstance(pct, (int, float)):
                self.progress.value = float(min(100.0, max(0.0, pct)))
            now = time.monotonic()
            if now - self._last_read >= REFRESH_S:
                self._last_read = now
                self._pool.submit(self._refresh, False)
        elif kind in ("done", "failed", "cancelled"):
            self._pool.submit(self._refresh, True)

    def _refresh(self, final: bool) -> None:
        from app.core.evaluate.selection import aggregate

        run_id = self.run_id
        if run_id is None or self._closed:
            return
        try:
            run = self.store.get_run(run_id)
        except KeyError:
            return
        rows = [dict(h) for h in run.history if h.get("kind_of_entry") == "sweep row"]
        for r in rows:  # the store keeps NaN as None
            for k, v in list(r.items()):
                if v is None:
                    r[k] = math.nan
        points = sorted(aggregate(rows), key=lambda p: (p["lambda2"], p["lambda1"]))
        with self._lock:
            if run_id != self.run_id:
                return
            self.rows, self.points = rows, points
        self._publish(points)
        if final or run.status in ("done", "failed", "cancelled"):
            self.progress.animated = False
            self.cancel.disabled = True
            if run.status == "done":
                self.progress.value = 100.0
                self.status.content = f"Sweep run #{run_id} done: {len(rows)} fits, {len(points)} λ pairs."
            else:
                self.status.content = (f"Sweep run #{run_id} {run.status}" + (f": {run.error}" if run.error else "")
                                       + f" ({len(rows)} fits kept).")
        else:
            self.status.content = f"Sweep run #{run_id}: {len(rows)} fits so far…"

    def _labels(self, points: list[dict[str, Any]]) -> list[str]:
        return [f"#{i + 1}  λ1 {_fmt(p['lambda1'])}  λ2 {_fmt(p['lambda2'])}  ·  "
                f"{_fmt(p.get('n_features', math.nan))} features  ·  res. {_fmt(100 * p.get('relative_residual', math.nan))} %"
                for i, p in enumerate(points)]

    def _publish(self, points: list[dict[str, Any]]) -> None:
        labels = self._labels(points)
        with self.view.atomic():
            current = self.point.value
            self.point.options = tuple(labels) or (_NONE,)
            self.point.value = current if current in labels else (labels[0] if labels else _NONE)
        self._hook_tradeoff()
        tradeoff = self._tradeoff()
        if tradeoff is not None:
            try:
                tradeoff.set_points("sweep", [p.get("residual_norm", math.nan) for p in points],
                                    [p.get("acceleration_norm", math.nan) for p in points],
                                    label="sweep", color="#e377c2")
            except Exception as exc:  # the plot is another panel's: never break the sweep for it
                self.view.notify("Trade-off plot", f"could not show the sweep: {exc}", color="yellow")

    # ------------------------------------------------------------ the trade-off plot (Compare tab)
    def _tradeoff(self) -> Any:
        compare = self.view.panels.get("compare")
        return getattr(compare, "tradeoff", None)

    def _hook_tradeoff(self) -> None:
        """Ask the trade-off plot for clicks on the sweep's points (once, when it offers them)."""
        if self._hooked:
            return
        tradeoff = self._tradeoff()
        on_click = getattr(tradeoff, "on_point_click", None)
        if callable(on_click):
            self._hooked = True
            on_click("sweep", lambda index, client=None: self.view.run_guarded(
                lambda: self.load_point(int(index), client=client), client, title="Not loaded"))

    # ------------------------------------------------------------ choosing and loading
    def choose(self, rule: str, client: Any = None) -> Choice:
        """Apply ``rule`` ("knee" | "target" | "cv") to the sweep's rows and load the point it picks."""
        from app.jobs.sweep import choices

        with self._lock:
            rows, points = list(self.rows), list(self.points)
        if not rows:
            raise ValueError("no sweep points yet: start a sweep first")
        tol = self.tolerance.value.strip() if rule == "target" else None
        if rule == "target" and not tol:
            raise ValueError("give a target residual, e.g. 0.5% or 0.01rad")
        picked = choices(rows, tolerance=tol)
        if rule not in picked:
            raise ValueError({"knee": "the trade-off front of this sweep has no bend; widen the grids",
                              "cv": "this sweep has no held-out scores; run it with cross-validation",
                              "target": "no choice"}[rule])
        c = picked[rule]
        self.last_choice = c
        self.reason.content = ("**" + {"knee": "Knee", "target": "Target residual", "cv": "Cross-validation"}[rule]
                               + f"**: {c.reason}")
        index = next((i for i, p in enumerate(points)
                      if math.isclose(p["lambda1"], c.lambda1) and math.isclose(p["lambda2"], c.lambda2)), None)
        if index is None:
            raise ValueError(f"the chosen λ's ({c.lambda1:.3g}, {c.lambda2:.3g}) are not a point of this sweep")
        self.point.value = self._labels(points)[index]
        self.load_point(index, client=client)
        return c

    def load_selected(self, client: Any = None) -> int | None:
        labels = self._labels(self.points)
        if self.point.value not in labels:
            raise ValueError("no sweep point selected")
        return self.load_point(labels.index(self.point.value), client=client)

    def load_point(self, index: int, client: Any = None) -> int | None:
        """Show the fit of sweep point ``index`` on the ghost; returns the run that holds (or will hold) it."""
        with self._lock:
            points, run_id = list(self.points), self.run_id
        if run_id is None or not (0 <= index < len(points)):
            raise ValueError("no such sweep point")
        sweep = self.store.get_run(run_id)
        opts = sweep.options
        method = str(opts.get("sweep_method", "lsdp"))
        l1, l2 = float(points[index]["lambda1"]), float(points[index]["lambda2"])
        demos = list(sweep.demo_ids)
        if method == "lsdp":
            playing = self.view.current_demo_id()
            demos = [playing if playing in demos else demos[0]]
        estimator = dict(opts.get("estimator") or {})
        for r in reversed(self.store.list_runs("done", history=False, kind="training")):
            if (r.method == method and list(r.demo_ids) == demos and r.status == "done"
                    and math.isclose(r.lambda1, l1) and math.isclose(r.lambda2, l2)
                    and {k: v for k, v in r.options.items() if k != "label"} == estimator):
                self._show(r.id)
                return int(r.id)
        if self.jobs is None:
            raise ValueError("this dashboard has no job worker to fit the point")
        new = int(self.jobs.train(method, l1, l2, demos, {**estimator, "label": f"sweep #{run_id} point"}))
        self.pending_load[new] = f"sweep #{run_id} point {index + 1}"
        self.status.content = f"Fitting sweep point {index + 1} (run #{new})…"
        return new

    def _show_loaded(self, run_id: int) -> None:
        self.pending_load.pop(run_id, None)
        self._show(run_id)

    def _show(self, run_id: int) -> None:
        training = self.view.panels.get("training")
        if training is not None and hasattr(training, "show_run_later"):
            if self.view.ctx.primitive(run_id) is None:
                raise ValueError(f"run #{run_id} has no primitive")
            training.show_run_later(run_id)  # the ghost first, the other tabs after (not in the callback)
        elif training is not None and hasattr(training, "show_run"):
            training.show_run(run_id)
        else:
            prim = self.store.primitive_for_run(run_id)
            if prim is None:
                raise ValueError(f"run #{run_id} has no primitive")
            self.view.show_primitive(prim, run_id=run_id)
        self.loaded_run = run_id
        self.status.content = f"Showing run #{run_id} (sweep point)."

    def close(self) -> None:
        self._closed = True
        self._unsub()
        self._pool.shutdown(wait=False, cancel_futures=True)


def attach(view: Any) -> TuningPanel:
    """Panel factory: the Tuning tab of ``view``."""
    return TuningPanel(view)


def register(dashboard: Any) -> None:
    """Give every tab of ``dashboard`` a Tuning tab (after Ranking, before Export)."""
    dashboard.register_panel("tuning", "Tuning", attach, icon="ADJUSTMENTS", order=45)
