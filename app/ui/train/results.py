"""What the Train panel does with runs once they are submitted (a mixin of
:class:`~app.ui.train.panel.TrainingPanel`).

- **events**: the JobManager's progress and final events for this tab's runs
  (progress bar, live line, the result line; a partial model on cancel);
- **showing results**: a finished run's primitive becomes the tab's ghost,
  and the Ranking and Export tabs fill on the panel's own thread (newest
  wins), so a GUI callback never waits for a ranking path;
- **runs table**: Table 1 per run and the run selector.

It uses the panel's state (``store``, ``dashboard``, the locks, the status
maps) and is only meaningful as part of :class:`~app.ui.train.panel.TrainingPanel`.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import TYPE_CHECKING, Any

from app.store import TERMINAL_STATUSES
from app.ui.train.runs_table import TABLE_REFRESH_S, TABLE_ROWS
from app.ui.common.text import _esc, _num, format_lambda
from app.ui.train.settings import TrainSettings

if TYPE_CHECKING:  # pragma: no cover
    from app.core import Primitive

__all__ = ["TrainingResults"]


class TrainingResults:
    """Events, results and the runs table of a :class:`~app.ui.train.panel.TrainingPanel`."""

    # ================================================================== events
    def _on_event(self, event: dict[str, Any]) -> None:
        """JobManager subscriber: cheap GUI updates now, results on our thread."""
        if self._closed:
            return
        try:
            run_id = int(event["run_id"])
        except (KeyError, TypeError, ValueError):
            return
        kind = str(event.get("kind", ""))
        if not self._is_training(run_id):  # a λ sweep or a ranking check: its own panel reports it
            return
        with self._lock:
            if kind == "progress":
                self._status[run_id] = "running"
            elif kind == "started":
                self._status[run_id] = "running"
                self.active_run = run_id
            elif kind in TERMINAL_STATUSES:
                self._status[run_id] = kind
                self.timeline.setdefault(run_id, {})["done_event"] = time.monotonic()
            active = self.active_run
        if kind in ("started", "progress") and run_id == active:
            p = event.get("progress")
            pct = float(p) if isinstance(p, (int, float)) and math.isfinite(p) else None
            self._show_progress(run_id, pct, self._live_text(run_id, event), running=True)
        if kind == "started" or (kind == "progress" and time.monotonic() - self._table_stamp > TABLE_REFRESH_S):
            self._table_stamp = time.monotonic()
            self._submit_result_work(self.refresh_runs)
        elif kind in TERMINAL_STATUSES:
            self._submit_result_work(lambda: self._on_final(run_id, kind, event))

    def _is_training(self, run_id: int) -> bool:
        """False for analysis runs (:data:`app.store.ANALYSIS_METHODS`); looked up once per run."""
        kind = self._kinds.get(run_id)
        if kind is None:
            try:
                kind = self.store.get_run(run_id, history=False).kind
            except Exception:  # deleted meanwhile
                return True
            self._kinds[run_id] = kind
        return kind == "training"

    def _live_text(self, run_id: int, event: dict[str, Any]) -> str:
        parts = [f"run #{run_id} running"]
        it = event.get("iteration")
        if it is not None:
            parts.append(f"iteration {it}")
        nf = event.get("n_features")
        if nf is not None:
            parts.append(f"features left {nf}")
        if event.get("cost") is not None:
            parts.append(f"cost {_num(event.get('cost'), '.5g')}")
        if event.get("residual") is not None:
            parts.append(f"residual {_num(event.get('residual'), '.4g')}")
        msg = event.get("message")
        if msg and len(parts) == 1:
            parts.append(_esc(msg))
        with self._lock:
            waiting = sum(1 for r in self.submitted if self._status.get(r) == "queued")
        if waiting:
            parts.append(f"{waiting} queued")
        return " · ".join(parts)

    def _show_progress(self, run_id: int, pct: float | None, text: str, *, running: bool = False) -> None:
        if pct is not None:
            self.progress.value = float(min(100.0, max(0.0, pct)))
        if self.progress.animated != running:
            self.progress.animated = running  # striped while a fit runs
        self.live_line.content = text

    def _on_final(self, run_id: int, kind: str, event: dict[str, Any]) -> None:
        if run_id in self.superseded:   # a pause of a drag that went on: not a result
            self._drop_superseded(run_id)
            return
        with self._lock:
            is_active = run_id == self.active_run
            follow = run_id == self.follow_run
            live = [r for r in self.submitted if self._status.get(r) not in TERMINAL_STATUSES]
            if is_active and live:
                self.active_run = live[0]
        primitive = None
        if kind == "done":
            primitive = self.store.primitive_for_run(run_id)
            if primitive is not None:
                with self._lock:
                    self.last_done_run = run_id
            if is_active:
                line = self._result_line(run_id, primitive) if primitive is not None else f"run #{run_id} done"
                self._show_progress(run_id, 100.0, line)
            if primitive is not None and _n_features(primitive) == 0 and primitive.method in ("lsdp", "clsdp"):
                self._say_empty(run_id, is_active)
        elif kind == "failed":
            reason = event.get("message") or self._stored_error(run_id) or "unknown reason"
            if is_active:
                self._show_progress(run_id, None, f"run #{run_id} failed: {_esc(reason)}")
            self.dashboard.notify(f"Run #{run_id} failed", str(reason), color="red")
        elif kind == "cancelled":
            if event.get("primitive_id") is not None:  # stopped with "Keep partial model"
                primitive = self.store.primitive_for_run(run_id)
            if is_active:
                line = (self._result_line(run_id, primitive).replace(" done ·", " cancelled · partial model kept ·")
                        if primitive is not None else f"run #{run_id} cancelled")
                self._show_progress(run_id, None if primitive is not None else 0.0, line)
        with self._lock:
            any_live = any(self._status.get(r) not in TERMINAL_STATUSES for r in self.submitted)
        self.cancel_button.disabled = not any_live
        self.refresh_runs()
        if primitive is not None and (follow or (self.follow_run is None and self._on_playing(run_id))):
            self._show(run_id, primitive)

    def _say_empty(self, run_id: int, is_active: bool) -> None:
        """A fit without features (issue 24 #6): say so where the user looks, not on stderr."""
        why = ("every feature was pruned: λ1 is at or above λ1_max, so the primitive is the "
               "demonstration's mean. Lower λ1 and train again (a re-fit then starts cold).")
        if is_active:
            self.live_line.content = f"{self.live_line.content} · **no features**: {why}"
        self.dashboard.notify(f"Run #{run_id}: no features", why, color="yellow")

    def _on_playing(self, run_id: int) -> bool:
        """True when run ``run_id`` trained on the demonstration this tab plays
        (a run another tab started is shown here only then)."""
        playing = self.dashboard.selected_demo_ids()[:1]
        try:
            return bool(playing) and playing[0] in self.store.get_run(run_id, history=False).demo_ids
        except Exception:
            return False

    def _stored_error(self, run_id: int) -> str | None:
        try:
            return self.store.get_run(run_id, history=False).error
        except Exception:
            return None

    def _result_line(self, run_id: int, primitive: Primitive) -> str:
        from app.ui.common.run_metrics import run_metrics

        m: dict[str, Any] = {}
        ctx = getattr(self.dashboard, "ctx", None)
        if ctx is not None:
            try:
                m = run_metrics(ctx, self.store.get_run(run_id, history=False), self.dashboard.current_demo_id()) or {}
            except KeyError:
                m = {}
        return (
            f"run #{run_id} done · {primitive.method} · parameters {_num(m.get('n_parameters'), '.0f')}"
            f" · res. norm {_num(m.get('residual_norm'))} · acc. norm {_num(m.get('acceleration_norm'))}"
        )

    # ================================================================== showing results
    def show_run(self, run_id: int, client: Any | None = None, *, wait: bool = True) -> bool:
        """Show a stored run's primitive (ghost, plots, ranking, export). False if it has none.

        ``wait`` False returns once the ghost plays; the Ranking and Export tabs
        follow on their thread (:meth:`wait_shown`)."""
        ctx = getattr(self.dashboard, "ctx", None)
        primitive = ctx.primitive(int(run_id)) if ctx is not None else self.store.primitive_for_run(int(run_id))
        if primitive is None:
            try:
                run = self.store.get_run(int(run_id), history=False)
                why = f"status {run.status}" + (f": {run.error}" if run.error else "")
            except Exception:
                why = "no such run"
            self.dashboard.notify(f"Run #{run_id} has no result", why, color="yellow", client=client)
            return False
        self._show(int(run_id), primitive, wait=wait)
        return True

    def _show(self, run_id: int, primitive: Primitive, *, wait: bool = False) -> None:
        """Ghost and plots now; the Ranking and Export tabs on their thread (``wait``: until filled)."""
        self.dashboard.show_primitive(primitive, run_id=run_id)
        with self._lock:
            self.shown_run = run_id
            stamps = self.timeline.setdefault(run_id, {})
            stamps.pop("shown", None)  # wait_shown waits for this showing's tabs
            stamps["ghost"] = time.monotonic()
        self._select_in_selector(run_id)
        self._fill_tabs(run_id, primitive)
        if wait:
            ctx = getattr(self.dashboard, "ctx", None)
            try:
                with ctx.awaiting_background() if ctx is not None else contextlib.nullcontext():
                    self._tabs.submit(lambda: None).result(timeout=120)
            except Exception:  # closed meanwhile
                pass

    def _fill_tabs(self, run_id: int | None, primitive: Primitive | None) -> None:
        """Show ``primitive`` in the Ranking and Export tabs, on the tabs thread
        (the newest request wins; a run they show already is not checked again)."""
        with self._lock:
            idle = self._tabs_next is None
            self._tabs_next = (run_id, primitive)
        if idle and not self._closed:
            try:
                self._tabs.submit(self._tabs_work)
            except RuntimeError:  # closed
                pass

    def _tabs_work(self) -> None:
        while True:
            with self._lock:
                job, self._tabs_next = self._tabs_next, None
            if job is None or self._closed:
                return
            run_id, primitive = job
            ctx = getattr(self.dashboard, "ctx", None)
            if ctx is not None and primitive is not None:  # a path takes ~0.5 s: after the clicking pauses
                ctx.wait_quiet()
                with self._lock:
                    if self._tabs_next is not None:  # a newer request came meanwhile: it wins
                        continue
            fresh = (run_id is None or getattr(self.ranking, "run_id", None) != run_id
                     or getattr(self.ranking, "primitive", None) is not primitive)
            if fresh:
                try:
                    self.safety.show(run_id, primitive)
                except Exception as exc:  # a broken check must not hide the result
                    self.dashboard.notify("Safety check failed", str(exc), color="red")
                try:
                    self.ranking.show(run_id, primitive)
                except Exception as exc:
                    self.dashboard.notify("Ranking not shown", str(exc), color="yellow")
            if run_id is not None and primitive is not None:
                with self._shown_event:
                    self.timeline.setdefault(run_id, {})["shown"] = time.monotonic()
                    self._shown_event.notify_all()

    def wait_shown(self, run_id: int, timeout: float = 30.0) -> bool:
        """Block until ``run_id`` has been shown (tests, benchmarks). True if it was."""
        deadline = time.monotonic() + timeout
        with self._shown_event:
            while self.shown_run != run_id or "shown" not in self.timeline.get(run_id, {}):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._shown_event.wait(min(left, 0.1))
        return True

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until queued result work (and the tabs it fills) is handled (tests)."""
        deadline = time.monotonic() + timeout
        try:
            self._results.submit(lambda: None).result(timeout=timeout)
            self._tabs.submit(lambda: None).result(timeout=max(0.0, deadline - time.monotonic()))
        except Exception:
            return False
        return True

    def _on_uploaded(self, run_id: int, primitive: Primitive) -> None:
        with self._lock:
            self._status[run_id] = "done"
        self._show(run_id, primitive, wait=True)  # the upload's check result is shown before it returns
        self.refresh_runs()

    def _twin(self, s: TrainSettings, demo_ids: list[int], warm: int | None) -> int | None:
        """A training run with the same settings that is still queued or running, from
        this tab or another (None: none): a second identical request joins it."""
        try:
            live = self.store.list_runs(("queued", "running"), history=False, kind="training")
        except Exception:
            return None
        with self._lock:
            ended = {r for r, st in self._status.items() if st in TERMINAL_STATUSES}
        for run in reversed(live):    # newest first
            if run.id in ended or run.id in self.superseded:
                continue
            opts = dict(run.options)
            same_warm = opts.pop("warm_start_run", None) == warm
            opts.pop("set_id", None), opts.pop("set_name", None)
            if (run.method, run.lambda1, run.lambda2, list(run.demo_ids)) == (
                s.method, float(s.lambda1), float(s.lambda2), list(demo_ids)
            ) and opts == dict(s.options) and same_warm:
                return int(run.id)
        return None

    def _drop_superseded(self, run_id: int) -> None:
        """Delete an ended re-fit a later re-fit of the same drag replaced (on the result thread)."""
        with self._lock:
            if run_id not in self.superseded:
                return
            self.superseded.discard(run_id)
            if run_id in self.submitted:
                self.submitted.remove(run_id)
            if self.last_done_run == run_id:
                self.last_done_run = None
        try:
            self.store.delete_run(run_id)
        except KeyError:  # deleted already
            pass
        self.refresh_runs()

    def _restore_last_run(self) -> None:
        """After a restart: remember the newest finished training run as the
        warm-start source, and say so in the status line (defect 8: "No run
        yet." while runs were listed). Analysis runs (sweeps, ranking checks)
        are never the "newest run"."""
        try:
            runs = self.store.list_runs(history=False, kind="training")
        except Exception:
            return
        done = [r for r in runs if r.status == "done"]
        if done:
            with self._lock:
                self.last_done_run = int(done[-1].id)  # the newest: list_runs is oldest first
        if runs and self.jobs is not None:
            last = runs[-1]
            self.live_line.content = (
                f"{len(runs)} run(s) stored; the newest is run #{last.id} ({_esc(last.method)}, "
                f"{_esc(last.status)}). Press Train for a new one."
            )

    # ================================================================== runs table
    def runs_table_html(self, runs: list[Any]) -> str:
        """The runs table (paper's Table 1 columns + status), all text escaped."""
        return self.table.html(runs, self.shown_run)

    def _selector_label(self, run: Any) -> str:
        return (
            f"#{int(run.id)} {run.method} λ1={format_lambda(float(run.lambda1))} "
            f"λ2={format_lambda(float(run.lambda2))}" + (" (partial)" if getattr(run, "is_partial", False) else "")
        )

    def refresh_runs(self) -> None:
        """Re-read the runs from the store into the table and the selector (one
        query, no histories; analysis runs are counted, not listed)."""
        try:
            every = self.store.list_runs(history=False)
        except Exception:
            return
        runs = sorted((r for r in every if r.kind == "training"), key=lambda r: -int(r.id))
        with self._lock:
            for r in runs:
                # the store is the truth for runs this panel has no newer word on
                if self._status.get(int(r.id)) not in TERMINAL_STATUSES:
                    self._status[int(r.id)] = str(r.status)
        html = self.table.html(runs[:TABLE_ROWS], self.shown_run, hidden=len(every) - len(runs))
        if self.runs_html.content != html:
            self.runs_html.content = html
        done = [r for r in runs if r.status == "done" or r.is_partial]
        labels = tuple(self._selector_label(r) for r in done[:200]) or ("—",)
        with self._lock:
            self._selector_busy = True
            try:
                current = self.run_selector.value
                if tuple(self.run_selector.options) != labels:
                    self.run_selector.options = labels
                if current in labels and self.run_selector.value != current:
                    self.run_selector.value = current
            finally:
                self._selector_busy = False

    def _select_in_selector(self, run_id: int) -> None:
        try:
            run = self.store.get_run(run_id, history=False)
        except Exception:
            return
        label = self._selector_label(run)
        with self._lock:
            self._selector_busy = True
            try:
                if label not in self.run_selector.options:
                    self.run_selector.options = (label,) + tuple(
                        o for o in self.run_selector.options if o != "—"
                    )
                self.run_selector.value = label
            finally:
                self._selector_busy = False


def _n_features(primitive: Primitive) -> int:
    """The number of features of a primitive (columns of its centres)."""
    try:
        return int(primitive.theta.shape[0])
    except AttributeError:
        return -1
