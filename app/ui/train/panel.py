"""The training panel of the dashboard (issue 6): λ sliders, runs, live tuning.

``attach(dashboard)`` adds three tabs to the dashboard built by
a browser tab's :class:`~app.ui.common.view.ClientView`:

- **Train** (this module): method (LSDP on the selected demonstration, cLSDP
  on the selected set, DMP, RidgeRBF), sliders **log10 λ1** and **log10 λ2**
  (the slider moves log10 λ; the line under them shows λ itself), an
  "Advanced" folder (initial centres and widths, tolerance, iteration cap,
  basis functions of the baselines), **Train** and **Cancel**, a viser
  progress bar and a live line (iteration, features left, cost, residual),
  "re-fit on release", the runs table (the paper's Table 1, one row per run)
  and a run selector.
- **Ranking** (:mod:`app.ui.ranking.panel`): the Elastic Net path and the ranked
  feature list of the shown primitive.
- **Export** (:mod:`app.ui.export.panel`): the limit check, **Download model** and
  **Upload model**.

Threading
---------
No callback fits anything. **Train** writes a run to the store
(``store.create_run``) and hands its id to the worker process
(``jobs.submit``); both take milliseconds. The :class:`~app.jobs.JobManager`
reports progress through ``subscribe``; progress events only set GUI
properties (viser batches them at 60 Hz). Results ("done", "failed",
"cancelled") are handled on one private thread, in order, so the JobManager's
event thread is never held up by loading a primitive or computing a path.

Detecting "slider released"
---------------------------
viser 1.1.1's slider sends every value while it is dragged and tells the
server nothing about the pointer (the browser knows when the drag ends, the
server does not). "Released" is therefore *no new value for*
:data:`RELEASE_DEBOUNCE_S` (300 ms): each user update of a λ slider restarts a
timer; when it fires, the warm-started re-fit is submitted (options
``{"warm_start_run": <last finished run>}``). A slow drag pauses longer than
that; a re-fit after which the slider moved again within :data:`DRAG_SETTLE_S`
was such a pause, so the next re-fit supersedes it: cancelled if it still runs
and deleted from the store (issue 24 #7), and one drag stores one run, the
last. A Train press while a run with the same settings is queued or running
joins that run instead of storing a second one.
Values set from the server (``event.client is None``) never trigger a re-fit.
"""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, Callable

from app.store import TERMINAL_STATUSES
from app.ui.train import preview
from app.ui.train.runs_table import TABLE_REFRESH_S, TABLE_ROWS, RunsTable, _run_seconds
from app.ui.train.settings import (
    LOG_L1_RANGE,
    LOG_L2_RANGE,
    METHODS,
    RELEASE_DEBOUNCE_S,
    TrainSettings,
    _esc,
    default_settings,
    _icon,
    format_lambda,
    method_defaults,
)
from app.ui.train.lambdas import LambdaControls
from app.ui.train.refit import RefitOnRelease
from app.ui.train.results import TrainingResults

if TYPE_CHECKING:  # pragma: no cover
    import viser


__all__ = [
    "METHODS",
    "TABLE_REFRESH_S",
    "TABLE_ROWS",
    "_run_seconds",
    "RELEASE_DEBOUNCE_S",
    "TrainingPanel",
    "TrainSettings",
    "attach",
    "format_lambda",
]

class TrainingPanel(LambdaControls, RefitOnRelease, TrainingResults):
    """The Train tab plus the Ranking and Export tabs it owns.

    Parameters
    ----------
    dashboard : app.ui.common.view.ClientView
        The browser tab's view (``gui``, ``store``, ``jobs``, ``robot``,
        ``add_tab``, ``selected_demo_ids``, ``on_selection``,
        ``show_primitive``, ``show_basis``, ``notify``, ``guard``).

    Notes
    -----
    The public methods are what the GUI callbacks call; tests call them
    directly: :meth:`train`, :meth:`cancel`, :meth:`lambda_changed`,
    :meth:`refit`, :meth:`show_run`, :meth:`refresh_runs`.
    """

    def __init__(self, dashboard: Any) -> None:
        self.dashboard = dashboard
        self.server: viser.ViserServer = dashboard.server
        self.view = dashboard
        self.store = dashboard.store
        self.jobs = dashboard.jobs
        self._lock = threading.RLock()
        self._results = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-train-results")
        #: the Ranking and Export tabs are filled on their own thread (a path takes ~0.5 s):
        #: the result thread shows the next ghost meanwhile; the newest request wins
        self._tabs = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-train-tabs")
        self._tabs_next: tuple[int | None, Any] | None = None
        self._closed = False

        #: run id → last status seen (from events or the store).
        self._status: dict[int, str] = {}
        #: run id → "training" | "analysis" (events of analysis runs are not this panel's)
        self._kinds: dict[int, str] = {}
        #: run ids submitted from this panel, oldest first.
        self.submitted: list[int] = []
        #: the run whose result is shown when it finishes (latest Train / re-fit).
        self.follow_run: int | None = None
        #: the run whose progress the bar shows.
        self.active_run: int | None = None
        #: the re-fit in flight (cancelled by the next re-fit).
        self.refit_run: int | None = None
        #: last run that finished with a primitive (warm start source).
        self.last_done_run: int | None = None
        #: run currently shown (ghost, plots, ranking, export).
        self.shown_run: int | None = None
        #: per run: monotonic times of "submitted", "done_event" (JobManager's
        #: "done"), "ghost" (show_primitive returned), "shown" (all tabs filled).
        self.timeline: dict[int, dict[str, float]] = {}
        #: Table 1 rows (metrics cached per run).
        self.table = RunsTable(self.store, getattr(dashboard, "ctx", None), dashboard.current_demo_id)
        self._refit_timer: threading.Timer | None = None
        self._table_stamp = 0.0
        self._selector_busy = False
        self._shown_event = threading.Condition()
        #: serialises Train requests (the identical-run check and the store's new run)
        self._train_lock = threading.Lock()
        #: monotonic time of the user's last λ change (a re-fit after it belongs to that drag)
        self._last_move = 0.0
        #: re-fits a later re-fit of the same drag replaced: deleted from the store once ended
        self.superseded: set[int] = set()
        #: warm LSDP previews while a λ slider moves (lead's hook, app.ui.train.preview)
        self.preview = preview.attach(self)

        gui = dashboard.gui

        # ---------------------------------------------------------- Train tab
        self.tab = dashboard.add_tab("Train", _icon("BARBELL"))
        with self.tab:
            self.method = gui.add_dropdown(
                "Method", tuple(METHODS), initial_value="LSDP (selected demonstration)"
            )
            self.data_line = gui.add_markdown("")
            lsdp_defaults = method_defaults("lsdp")
            exact = default_settings("lsdp")
            #: the λ's exactly as typed (the slider only moves log10 λ in 0.01 steps)
            self._exact: dict[str, float | None] = {"l1": exact.lambda1, "l2": exact.lambda2}
            self.log_l1 = gui.add_slider(
                "log10 λ1", min=LOG_L1_RANGE[0], max=LOG_L1_RANGE[1], step=0.01,
                initial_value=lsdp_defaults["log_l1"],
                hint="Sparsity penalty ‖θ‖₂₁ of eq. (1); the slider moves log10 λ1.",
            )
            self.l1_text = gui.add_text("λ1", repr(exact.lambda1),
                                        hint="λ1 exactly (e.g. 0.1): the run uses this value")
            self.log_l2 = gui.add_slider(
                "log10 λ2", min=LOG_L2_RANGE[0], max=LOG_L2_RANGE[1], step=0.01,
                initial_value=lsdp_defaults["log_l2"],
                hint="Acceleration penalty ‖Ψ̈θ‖² of eq. (1); the slider moves log10 λ2.",
            )
            self.l2_text = gui.add_text("λ2", repr(exact.lambda2),
                                        hint="λ2 exactly (e.g. 2.7e-6): the run uses this value")
            self.lambda_line = gui.add_markdown(self._lambda_text())
            with gui.add_folder("Advanced", expand_by_default=False):
                self.n_init = gui.add_number(
                    "initial centres", int(lsdp_defaults["n_init"]), min=0, max=5000, step=1,
                    hint="LSDP/cLSDP start: a uniform grid of this many centres (0 = sized to the movement).",
                )
                self.init_width = gui.add_number(
                    "initial width factor", float(lsdp_defaults["init_width_factor"]), min=0.01, max=100.0, step=0.01,
                    hint="LSDP/cLSDP start: initial σ = factor × centre spacing (× 10 spacings for one per sample).",
                )
                self.tol = gui.add_number(
                    "tolerance", float(lsdp_defaults["tol"]), min=1e-12, max=1.0, step=1e-6,
                    hint="Stop when the change of the cost of eq. (1) is below this.",
                )
                self.max_iter = gui.add_number(
                    "iteration cap", int(lsdp_defaults["max_iter"]), min=1, max=10000, step=1,
                    hint="Outer iterations (Elastic Net + prune + BFGS) at most.",
                )
                self.n_basis = gui.add_number(
                    "basis functions (DMP/ridge)", 10, min=1, max=200, step=1,
                    hint="Number of basis functions of the DMP and RidgeRBF baselines.",
                )
            self.refit_box = gui.add_checkbox(
                "re-fit on release", False,
                hint="When a λ slider is released (no change for 300 ms), re-fit warm-started from the last run.",
            )
            self.train_button = gui.add_button("Train", icon=None)
            self.cancel_button = gui.add_button("Cancel", color="red", disabled=True)
            self.progress = gui.add_progress_bar(0.0, animated=False)
            self.live_line = gui.add_markdown("No run yet.")
            gui.add_markdown("**Runs** (the paper's Table 1)")
            self.runs_html = gui.add_html("")
            self.run_selector = gui.add_dropdown("Show run", ("—",), initial_value="—")

        # ---------------------------------------------------------- other tabs
        run_tabs = getattr(getattr(dashboard, "ctx", None), "run_tabs", None)
        if run_tabs is None:
            raise ValueError("AppContext(run_tabs=...) is needed for the Train panel (app.ui.server gives it)")
        self.ranking_tab = dashboard.add_tab("Ranking", _icon("LIST_NUMBERS"))
        with self.ranking_tab:
            self.ranking = run_tabs.ranking(dashboard)
        self.export_tab = dashboard.add_tab("Export", _icon("SHIELD_CHECK"))
        with self.export_tab:
            self.safety = run_tabs.export(dashboard, on_uploaded=self._on_uploaded)

        # ---------------------------------------------------------- callbacks
        guard = dashboard.guard  # a bad input or a failure is a notification, never a traceback
        self.train_button.on_click(guard(self._on_train_click, title="Run not started"))
        self.cancel_button.on_click(guard(self._on_cancel_click))
        self.log_l1.on_update(guard(self._on_slider))
        self.log_l2.on_update(guard(self._on_slider))
        self.l1_text.on_update(guard(lambda e: self._on_lambda_text("l1", e), title="λ1 not taken"))
        self.l2_text.on_update(guard(lambda e: self._on_lambda_text("l2", e), title="λ2 not taken"))
        self.method.on_update(guard(self._on_method))
        self.run_selector.on_update(guard(self._on_selector))
        try:
            dashboard.on_selection(self._on_selection)
        except AttributeError:  # pragma: no cover - older dashboards
            pass
        self._unsubscribe: Callable[[], None] | None = None
        ctx = getattr(dashboard, "ctx", None)
        #: the store changed (another tab, the background metrics): re-read the table
        self._unsub_store: Callable[[], None] = (
            ctx.subscribe(lambda: self._submit_result_work(self.refresh_runs)) if ctx is not None else (lambda: None))
        if self.jobs is not None:
            self._unsubscribe = self.jobs.subscribe(self._on_event)
        else:  # a dashboard without a worker: everything but training works
            self.train_button.disabled = True
            self.live_line.content = "*Training is unavailable: no worker process (app.jobs) is running.*"

        self._update_data_line()
        self.refresh_runs()
        self._restore_last_run()
        self._submit_result_work(self.follow_selection)  # after a restart: the stored result

    # ================================================================== settings
    def settings(self) -> TrainSettings:
        """The current settings of the panel (ValueError for a value a fit cannot use)."""
        method = METHODS[self.method.value]
        options: dict[str, Any] = {}
        if method in ("lsdp", "clsdp"):
            tol = float(self.tol.value)
            if not (math.isfinite(tol) and tol > 0):
                raise ValueError(f"Advanced → tolerance must be > 0 (a positive change of the cost), got {tol:g}")
            options["tol"] = float(self.tol.value)
            options["max_iter"] = int(self.max_iter.value)
            n_init = int(self.n_init.value)
            if n_init > 0:
                options["init"], options["n_init"] = "grid", n_init
            else:  # 0: the grid adapts to the movement (n_init=None, core issue 11)
                options["init"], options["n_init"] = "grid", None
            options["init_width_factor"] = float(self.init_width.value)
        elif method == "dmp":
            options["n_basis"] = int(self.n_basis.value)
        elif method == "ridge":
            options["n_features"] = int(self.n_basis.value)
        l1 = self.lambda1 if method in ("lsdp", "clsdp") else 0.0
        l2 = self.lambda2 if method in ("lsdp", "clsdp", "ridge") else 0.0
        return TrainSettings(method, l1, l2, options)

    def demo_ids_for(self, method: str) -> list[int]:
        """Demonstrations a run of ``method`` uses.

        LSDP, DMP, RidgeRBF: the playing demonstration (``selected_demo_ids()[0]``).
        cLSDP: all demonstrations of the selected recording, the playing one
        first (what "Train on: all demonstrations" selects; with only the
        playing one selected, cLSDP takes them all anyway).
        """
        if method == "clsdp":
            return self.dashboard.selected_demo_ids(whole_recording=True)
        return self.dashboard.selected_demo_ids()[:1]

    def _set(self) -> tuple[int, str] | None:
        getter = getattr(self.dashboard, "selected_set", None)
        return getter() if getter is not None else None

    def _update_data_line(self, *_: Any) -> None:
        try:
            method = METHODS[self.method.value]
            ids = self.demo_ids_for(method)
        except Exception:  # selection not ready yet
            return
        if not ids:
            text = "*No demonstration selected — pick one in the Recordings tab.*"
        elif method == "clsdp":
            chosen = self._set()
            where = f"set {_esc(chosen[1])}: " if chosen is not None else ""
            text = f"Trains on {where}{len(ids)} demonstration(s): " + ", ".join(f"demo {i}" for i in ids)
            if len(ids) < 2:
                text += " *(select several for cLSDP)*"
        else:
            text = f"Trains on demo {ids[0]}"
        self.data_line.content = text

    # ================================================================== actions
    def train(
        self,
        *,
        warm_start_run: int | None = None,
        client: Any | None = None,
        settings: TrainSettings | None = None,
    ) -> int | None:
        """Queue a run with the panel's settings (what **Train** does).

        Parameters
        ----------
        warm_start_run : int, optional
            Start from this run's primitive (``options["warm_start_run"]``).
        client : viser.ClientHandle, optional
            Who clicked (for notifications); None = everybody.
        settings : TrainSettings, optional
            Override the panel's settings (tests, benchmarks).

        Returns
        -------
        int or None
            The new run id, or None when nothing could be started (a
            notification says why).
        """
        try:
            s = settings or self.settings()
        except ValueError as exc:  # a form value out of range (defect 5: tolerance 0)
            self.dashboard.notify("Run not started", str(exc), color="red", client=client)
            return None
        if self.jobs is None:
            self.dashboard.notify("Training unavailable", "No worker process is running.", color="red",
                                  client=client)
            return None
        demo_ids = self.demo_ids_for(s.method)
        with self._train_lock:   # the check and the new run as one step: two fast clicks, one run
            return self._train_locked(s, demo_ids, warm_start_run, client, join=settings is None)

    def _train_locked(self, s: TrainSettings, demo_ids: list[int], warm_start_run: int | None,
                      client: Any | None, *, join: bool) -> int | None:
        """:meth:`train` after the settings are read (under ``_train_lock``)."""
        twin = self._twin(s, demo_ids, warm_start_run) if join else None
        if twin is not None:  # a second identical request while one runs (issue 24 #7): joined
            queued = getattr(self.dashboard.store.get_run(twin), "status", "") == "queued"
            self.dashboard.notify("Already queued" if queued else "Already running",
                                  f"run #{twin} has these settings and is not finished; "
                                  "this request joins it", color="yellow", client=client)
            with self._lock:
                self.follow_run = twin
            return twin
        if not demo_ids:
            self.dashboard.notify(
                "Nothing to train on", "Select a demonstration first (Recordings tab).",
                color="yellow", client=client,
            )
            return None
        options = dict(s.options)
        chosen = self._set() if s.method == "clsdp" else None
        if chosen is not None:  # the runs table says which set a run used
            options["set_id"], options["set_name"] = chosen
        if warm_start_run is not None:
            options["warm_start_run"] = int(warm_start_run)
        t0 = time.monotonic()
        try:
            run_id = int(self.store.create_run(s.method, float(s.lambda1), float(s.lambda2), demo_ids, options))
        except ValueError as exc:  # e.g. a demonstration deleted meanwhile, a bad λ
            self.dashboard.notify("Run not started", str(exc), color="red", client=client)
            return None
        with self._lock:
            self._status[run_id] = "queued"
            self._kinds[run_id] = "training"
            self.submitted.append(run_id)
            self.follow_run = run_id
            self.timeline[run_id] = {"submitted": t0}
            if self.active_run is None or self._status.get(self.active_run) in TERMINAL_STATUSES:
                self.active_run = run_id
        # GUI first: the worker's events (even an immediate "failed") come after
        self.cancel_button.disabled = False
        if self.active_run == run_id:
            self._show_progress(run_id, 0.0, f"run #{run_id} queued ({s.method}, λ1 = "
                                f"{format_lambda(s.lambda1)}, λ2 = {format_lambda(s.lambda2)})")
        try:
            self.jobs.submit(run_id)
        except (KeyError, ValueError) as exc:
            self.store.update_run(run_id, status="failed", error=str(exc))
            self._on_event({"run_id": run_id, "kind": "failed", "message": str(exc)})
        self._submit_result_work(self.refresh_runs)
        return run_id

    def cancel(self, run_id: int | None = None, *, keep_partial: bool = False) -> int | None:
        """Cancel ``run_id`` (default: the running one, else the newest queued). Returns it.

        ``keep_partial``: a running fit stops at its next iteration and the model
        reached so far is stored with the run (status "cancelled", shown as
        "cancelled (partial model)"), as ``lsdp train --keep-partial`` does.
        """
        run_id = self._cancel_target() if run_id is None else int(run_id)
        if run_id is None:
            return None
        self.jobs.cancel(int(run_id), keep_partial=keep_partial)
        return int(run_id)

    def _cancel_target(self) -> int | None:
        with self._lock:
            live = [r for r in self.submitted if self._status.get(r) not in TERMINAL_STATUSES]
            running = [r for r in live if self._status.get(r) == "running"]
            return running[-1] if running else (live[-1] if live else None)

    def ask_cancel(self, run_id: int, client: Any) -> Any:
        """Ask ``client`` whether to keep the partial model of running run ``run_id``
        (defect 11); returns the modal. **Keep partial model** / **Discard** cancel,
        **Keep training** closes the question."""
        gui = client.gui
        with gui.add_modal(f"Cancel run #{run_id}?") as modal:
            gui.add_markdown("The fit stops at its next iteration. **Keep partial model** stores the model "
                             "reached so far with the run (*cancelled (partial model)*, as `lsdp train "
                             "--keep-partial` does); **Discard** keeps nothing.")
            keep = gui.add_button("Keep partial model")
            drop = gui.add_button("Discard", color="red")
            going = gui.add_button("Keep training")

        def answer(keep_partial: bool | None) -> Callable[[Any], None]:
            def on_click(_e: Any) -> None:
                modal.close()
                if keep_partial is not None:
                    self.dashboard.run_guarded(lambda: self.cancel(run_id, keep_partial=keep_partial), client,
                                               title="Not cancelled")
            return on_click

        keep.on_click(answer(True))
        drop.on_click(answer(False))
        going.on_click(answer(None))
        return modal

    # ================================================================== GUI callbacks
    def _on_train_click(self, event: viser.GuiEvent) -> None:
        self.train(client=event.client)

    def _on_cancel_click(self, event: viser.GuiEvent) -> None:
        run_id = self._cancel_target()
        if run_id is None:
            self.dashboard.notify("Nothing to cancel", "No run is queued or running.", color="yellow",
                                  client=event.client)
        elif event.client is not None and self._status.get(run_id) == "running":
            self.ask_cancel(run_id, event.client)  # a running fit has a model so far: keep it?
        else:
            self.cancel(run_id)

    def _on_method(self, event: viser.GuiEvent) -> None:
        """A user picked another method: load that estimator's defaults."""
        if event.client is not None:
            self.load_defaults(METHODS[self.method.value])
        self._update_data_line()

    def load_defaults(self, method: str) -> None:
        """Set the λ sliders and advanced options to ``method``'s defaults
        (:func:`method_defaults`); other controls keep their values."""
        d = method_defaults(method)
        exact = default_settings(method)
        if exact.lambda1 > 0:
            self._exact["l1"] = exact.lambda1
        if exact.lambda2 > 0:
            self._exact["l2"] = exact.lambda2
        with self.dashboard.atomic():
            if "log_l1" in d:
                self.log_l1.value = d["log_l1"]
            if "log_l2" in d:
                self.log_l2.value = d["log_l2"]
            if method in ("lsdp", "clsdp"):
                self.n_init.value = int(d["n_init"])
                self.init_width.value = float(d["init_width_factor"])
                self.tol.value = float(d["tol"])
                self.max_iter.value = int(d["max_iter"])
            elif "n_basis" in d:
                self.n_basis.value = int(d["n_basis"])
        self._sync_texts()
        self.lambda_line.content = self._lambda_text()

    def _on_slider(self, event: viser.GuiEvent) -> None:
        if event.client is not None:
            self._forget_moved_exact()
        self.lambda_changed(from_user=event.client is not None)

    def _on_selector(self, event: viser.GuiEvent) -> None:
        if self._selector_busy:
            return
        value = str(self.run_selector.value)
        if not value.startswith("#"):
            return
        try:
            run_id = int(value[1:].split()[0])
        except ValueError:
            return
        self.show_run_later(run_id, client=event.client)

    def show_run_later(self, run_id: int, client: Any | None = None) -> None:
        """:meth:`show_run` on the panel's result thread (GUI callbacks return at once;
        :meth:`wait_shown` tells when it is shown)."""
        self._submit_result_work(lambda: self.show_run(int(run_id), client=client, wait=False))

    def _on_selection(self) -> None:
        """Another demonstration plays: follow it in the Ranking and Export tabs."""
        self._update_data_line()
        self._submit_result_work(self.follow_selection)

    def follow_selection(self) -> int | None:
        """Show (in Ranking/Export) the newest finished run trained on the playing
        demonstration — the one part 1's ghost plays; clear them if there is none."""
        playing = self.dashboard.selected_demo_ids()[:1]
        run_id = None
        if playing:
            try:
                run_id = self.dashboard.latest_run(playing[0])
            except Exception:
                run_id = None
        ctx = getattr(self.dashboard, "ctx", None)
        primitive = None
        if run_id is not None:
            primitive = ctx.primitive(run_id) if ctx is not None else self.store.primitive_for_run(run_id)
        with self._lock:
            self.shown_run = run_id if primitive is not None else None
        self._fill_tabs(run_id, primitive)
        if run_id is not None and primitive is not None:
            self._select_in_selector(run_id)
        self.refresh_runs()
        return run_id

    # ================================================================== plumbing
    def _submit_result_work(self, fn: Callable[[], Any]) -> None:
        if self._closed:
            return

        ctx = getattr(self.dashboard, "ctx", None)

        def run() -> None:
            if ctx is not None:  # (after the GUI callback that asked for it returned)
                ctx.wait_quiet(0.0)
            try:
                fn()
            except Exception as exc:  # keep the thread alive; tell the user
                try:
                    self.dashboard.notify("Dashboard error", f"{type(exc).__name__}: {exc}", color="red")
                except Exception:
                    pass

        try:
            self._results.submit(run)
        except RuntimeError:  # executor shut down
            pass

    def close(self) -> None:
        """Unsubscribe from the JobManager and stop the result thread."""
        self._closed = True
        with self._lock:
            if self._refit_timer is not None:
                self._refit_timer.cancel()
        self.ranking.close()  # rank's hook: the Ranking tab's tools unsubscribe
        self.preview.close()
        self._unsub_store()
        if self._unsubscribe is not None:
            try:
                self._unsubscribe()
            except Exception:
                pass
            self._unsubscribe = None
        self._results.shutdown(wait=True, cancel_futures=True)
        self._tabs.shutdown(wait=True, cancel_futures=True)


def attach(dashboard: Any) -> TrainingPanel:
    """Add the Train, Ranking and Export tabs to a view; return the panel.

    The panel is also kept as ``view.training_panel`` (tests and the
    benchmark reach it there).
    """
    panel = TrainingPanel(dashboard)
    try:
        dashboard.training_panel = panel
    except AttributeError:  # pragma: no cover - slotted dashboard
        pass
    return panel
