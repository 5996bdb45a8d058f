"""The runs table (the paper's Table 1, one row per run) as HTML, and the
metrics it shows (cached per run)."""

from __future__ import annotations

import math
import threading
from typing import Any

from app.store import TERMINAL_STATUSES
from app.ui.train_settings import _esc, _num, format_lambda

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

    def __init__(self, store: Any) -> None:
        self.store = store
        self._metrics: dict[int, tuple[Any, Any, Any]] = {}
        self._lock = threading.Lock()

    def row_metrics(self, run: Any) -> tuple[Any, Any, Any]:
        rid = int(run.id)
        with self._lock:
            cached = self._metrics.get(rid)
        if cached is not None:
            return cached
        if run.status != "done":
            return ("–", "–", "–")
        try:
            p = self.store.primitive_for_run(rid)
        except Exception:
            p = None
        if p is None:
            return ("–", "–", "–")
        m = p.metrics or {}
        out = (m.get("n_parameters"), m.get("acceleration_norm"), m.get("residual_norm"))
        with self._lock:
            self._metrics[rid] = out
        return out

    def html(self, runs: list[Any], shown_run: int | None = None) -> str:
        """The runs table (paper's Table 1 columns + status), all text escaped."""
        if not runs:
            return "<p style='font-size:0.85em;opacity:0.7'>No runs yet.</p>"
        colors = {"done": "#2b8a3e", "failed": "#c92a2a", "cancelled": "#868e96",
                  "running": "#1971c2", "queued": "#e67700"}
        head = ("<tr><th>#</th><th>method</th><th>λ1</th><th>λ2</th><th>param.</th>"
                "<th>acc. norm</th><th>res. norm</th><th>time (s)</th><th>status</th></tr>")
        rows = []
        for r in runs:
            n_par, acc, res = self.row_metrics(r)
            secs = _run_seconds(r) if r.status in TERMINAL_STATUSES else None
            status = str(r.status)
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
            f"{head}{''.join(rows)}</table></div>"
        )

