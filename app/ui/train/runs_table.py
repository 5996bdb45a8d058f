"""The runs table (the paper's Table 1, one row per run) as HTML, and the
metrics it shows (cached per run)."""

from __future__ import annotations

import math
from typing import Any

from app.store import TERMINAL_STATUSES
from app.ui.common.text import _esc, _num, format_lambda

#: Runs shown in the table (newest first).
TABLE_ROWS = 30

#: While a run trains, the runs table (its "running n %") is refreshed at most this often (s).
TABLE_REFRESH_S = 1.0


def _run_seconds(run: Any) -> float | None:
    """Fit time of a run (s): its timings' ``fit`` (else ``total``, both
    written by the JobManager), else finished - started, else the last
    history entry's ``seconds``; None when none is known."""
    for key in ("fit", "total"):
        v = run.timings.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    if run.started is not None and run.finished is not None:
        return float(run.finished - run.started)
    hist = run.history
    if hist and isinstance(hist[-1], dict) and isinstance(hist[-1].get("seconds"), (int, float)):
        return float(hist[-1]["seconds"])
    return None


class RunsTable:
    """Table 1 rows of the stored runs; metrics are read once per run.

    Parameters
    ----------
    store : app.store.Store
    """

    def __init__(self, store: Any, ctx: Any = None, demo: Any = None) -> None:
        self.store = store
        self.ctx = ctx
        self.demo = demo  # callable -> the playing demonstration id (uploads are measured on it)

    def row_metrics(self, run: Any, numbers: dict[int, dict[str, Any]] | None = None) -> tuple[Any, Any, Any]:
        """(parameters, acc. norm, res. norm) recomputed on the run's data (an
        uploaded model: on the playing demonstration), never a file's own numbers;
        from ``numbers`` (:func:`app.ui.common.run_metrics.metrics_for`) when given."""
        if self.ctx is None or not (run.status == "done" or getattr(run, "is_partial", False)):
            return ("–", "–", "–")
        if numbers is not None:
            m = numbers.get(int(run.id))
        else:
            from app.ui.common.run_metrics import run_metrics

            m = run_metrics(self.ctx, run, self.demo() if self.demo is not None else None)
        if not m:
            return ("–", "–", "–")
        return (m.get("n_parameters"), m.get("acceleration_norm"), m.get("residual_norm"))

    def html(self, runs: list[Any], shown_run: int | None = None, *, hidden: int = 0) -> str:
        """The runs table (paper's Table 1 columns + status), all text escaped.

        Metrics of all ``runs`` are read in one batch (cached in the store rows);
        ``hidden`` analysis runs (sweeps, ranking checks) are counted under it."""
        note = (f"<p style='font-size:0.7em;opacity:0.7'>{hidden} analysis run(s) (λ sweeps, ranking "
                "checks) are not trainings and are not listed.</p>" if hidden else "")
        if not runs:
            return "<p style='font-size:0.85em;opacity:0.7'>No runs yet.</p>" + note
        numbers = None
        if self.ctx is not None:
            from app.ui.common.run_metrics import metrics_for

            numbers = metrics_for(self.ctx, runs, self.demo() if self.demo is not None else None)
        colors = {"done": "#2b8a3e", "failed": "#c92a2a", "cancelled": "#868e96",
                  "running": "#1971c2", "queued": "#e67700"}
        head = ("<tr><th>#</th><th>method</th><th>λ1</th><th>λ2</th><th>param.</th>"
                "<th>acc. norm</th><th>res. norm</th><th>time (s)</th><th>status</th></tr>")
        rows = []
        for r in runs:
            n_par, acc, res = self.row_metrics(r, numbers)
            secs = _run_seconds(r) if r.status in TERMINAL_STATUSES else None
            status = str(r.status)
            if getattr(r, "is_partial", False):
                status = "cancelled (partial model)"
            if status == "running":
                try:
                    status = f"running {float(r.progress):.0f}%"
                except (TypeError, ValueError):
                    pass
            title = f" title='{_esc(r.error)}'" if getattr(r, "error", None) else ""
            opts = getattr(r, "options", None) or {}
            method = str(r.method) + (" (upload)" if opts.get("source") == "upload" else "")
            if opts.get("warm_start_run") is not None:
                method += f" ← #{opts['warm_start_run']}"
            shown = " style='font-weight:700'" if int(r.id) == shown_run else ""
            rows.append(
                f"<tr{shown}><td>{int(r.id)}</td><td>{_esc(method)}</td>"
                f"<td>{_esc(format_lambda(float(r.lambda1)))}</td><td>{_esc(format_lambda(float(r.lambda2)))}</td>"
                f"<td>{_num(n_par, '.0f')}</td><td>{_num(acc)}</td><td>{_num(res)}</td>"
                f"<td>{_num(secs, '.2f') if secs is not None else '–'}</td>"
                f"<td style='color:{colors.get(str(r.status), 'inherit')}'{title}>{_esc(status)}</td></tr>"
            )
        return (
            "<div style='max-height:260px;overflow-y:auto'>"
            "<style>.lsdp-runs td,.lsdp-runs th{padding:1px 3px}</style>"
            "<table class='lsdp-runs' style='width:100%;font-size:0.72em;border-collapse:collapse;text-align:right'>"
            f"{head}{''.join(rows)}</table></div>" + note
        )

