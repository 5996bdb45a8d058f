"""Live preview: the ghost follows a λ slider while it is dragged (issue 11).

A warm-started LSDP re-fit from the last finished run takes about 20–30 ms
with ``compute_ranking=False`` and ``warm_max_iter=PREVIEW_ITERATIONS``
(``make bench``: tests/benchmarks/bench_lsdp.py), so the dashboard can fit
*while* the slider moves instead of only on release. Each slider value posts
a request; one preview thread per browser tab fits the newest request only
(older ones are dropped, so a fast drag never queues fits) and shows the
result as the tab's ghost, labelled as a preview. Nothing is stored: the
run written on release (:mod:`app.ui.train.panel`, "re-fit on release") stays
the record, and its result replaces the preview.

Only LSDP previews: a cLSDP fit takes seconds, and DMP / RidgeRBF have no
λ1. No GUI callback fits: the callback only posts the request.
"""

from __future__ import annotations

import threading
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

from app.ui.common.latest import Latest

__all__ = ["LivePreview", "PreviewRequest", "PREVIEW_ITERATIONS", "attach", "request_for"]

#: Outer iterations of a preview fit (one feature step + Elastic Net; the
#: run on release converges).
PREVIEW_ITERATIONS = 1


@dataclass(frozen=True)
class PreviewRequest:
    """One slider value to preview.

    Attributes
    ----------
    demo_id : int
        The demonstration (its current trim window is fitted).
    warm_run : int
        The finished LSDP run to warm-start from (its primitive).
    lambda1, lambda2 : float
        The penalties as the Train panel passes them to a run.
    options : dict
        The run's estimator options (penalty mode, tolerances, start).
    """

    demo_id: int
    warm_run: int
    lambda1: float
    lambda2: float
    options: dict[str, Any] = field(default_factory=dict)


class LivePreview:
    """Fits the newest :class:`PreviewRequest` on a private thread and shows it.

    Parameters
    ----------
    store : app.store.Store
        For the demonstration arrays and the warm-start primitive.
    show : callable(Primitive, PreviewRequest, seconds) -> None
        Shows a finished preview (the tab's ghost and status line).
    fail : callable(str) -> None, optional
        Says why a preview could not be fitted (the run on release still runs).
    """

    def __init__(self, store: Any, show: Callable[[Any, PreviewRequest, float], None],
                 fail: Callable[[str], None] | None = None) -> None:
        self.store = store
        self._show = show
        self._fail = fail
        self._worker = Latest("lsdp-preview")
        self._lock = threading.Lock()
        self._generation = 0      # bumped by stop() and close(): a fit in flight is then not shown
        self._closed = False
        self._demo_cache: dict[int, tuple[Any, Any, Any]] = {}
        self._warm_cache: dict[int, Any] = {}
        #: number of previews fitted and shown, and the last fit's seconds (tests, benchmarks)
        self.fits = 0
        self.dropped = 0
        self.last_seconds = float("nan")

    # ------------------------------------------------------------------ API
    def request(self, req: "PreviewRequest | Callable[[], PreviewRequest | None]") -> None:
        """Preview ``req`` as soon as the thread is free (replaces an older pending one).

        ``req`` may be a function that builds the request on the preview
        thread (None: nothing to preview), so that a GUI callback does no
        store reads.
        """
        with self._lock:
            gen = self._generation
        if self._worker.submit(lambda: self._run(req, gen)):
            self.dropped += 1

    def stop(self) -> None:
        """Drop the pending request and discard a fit in flight (the slider was released)."""
        self._worker.clear()
        with self._lock:
            self._generation += 1

    def close(self) -> None:
        self._worker.close()
        with self._lock:
            self._closed = True
            self._generation += 1

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until no request is pending or being fitted (tests)."""
        return self._worker.wait_idle(timeout)

    # ------------------------------------------------------------------ the thread
    def _run(self, req: "PreviewRequest | Callable[[], PreviewRequest | None]", gen: int) -> None:
        """Fit ``req`` and show it unless stop() or close() came since it was requested."""
        try:
            if callable(req):
                req = req()
            prim, seconds = (None, 0.0) if req is None else self._fit(req)
        except Exception as exc:  # a preview never takes the server down
            prim, seconds = None, 0.0
            if self._fail is not None:
                try:
                    self._fail(f"preview not fitted: {exc}")
                except Exception:
                    pass
        with self._lock:
            current = gen == self._generation and not self._closed
        if prim is not None and current:
            try:
                self._show(prim, req, seconds)
                self.fits += 1
                self.last_seconds = seconds
            except Exception as exc:
                if self._fail is not None:
                    self._fail(f"preview not shown: {exc}")

    def _data(self, demo_id: int) -> tuple[Any, Any, Any]:
        demo = self.store.get_demonstration(int(demo_id))
        key = (demo.start, demo.stop, demo.n_samples)
        hit = self._demo_cache.get(int(demo_id))
        if hit is None or hit[0] != key:
            hit = (key, demo.t, demo.q)
            self._demo_cache = {int(demo_id): hit}       # one demonstration at a time
        return hit

    def _warm(self, run_id: int) -> Any:
        prim = self._warm_cache.get(int(run_id))
        if prim is None:
            prim = self.store.primitive_for_run(int(run_id))
            if prim is None:
                raise ValueError(f"run {run_id} has no primitive to start from")
            self._warm_cache = {int(run_id): prim}
        return prim

    def _fit(self, req: PreviewRequest) -> tuple[Any, float]:
        from app.core.lsdp import LSDP, FitWarning

        _, t, q = self._data(req.demo_id)
        warm = self._warm(req.warm_run)
        opts = {k: v for k, v in req.options.items()
                if k in ("penalty", "tol", "intercept", "init_width_factor")}
        est = LSDP(req.lambda1, req.lambda2, compute_ranking=False,
                   warm_max_iter=PREVIEW_ITERATIONS, **opts)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FitWarning)   # a capped preview is expected to stop early
            est.fit(t, q, warm_start_from=warm)
        return est.primitive_, time.perf_counter() - t0


# --------------------------------------------------------------------------- the Train panel's glue
def attach(panel: Any) -> LivePreview:
    """A :class:`LivePreview` for a Train panel (:class:`app.ui.train.panel.TrainingPanel`).

    A preview is shown as the tab's ghost (``view.show_primitive``) and its
    fit time is appended to the panel's λ line.
    """

    def show(prim: Any, req: PreviewRequest, seconds: float) -> None:
        panel.dashboard.show_primitive(prim, run_id=None)
        panel.lambda_line.content = (f"{panel._lambda_text()} · preview: warm LSDP from run "
                                     f"#{req.warm_run} in {1e3 * seconds:.0f} ms (not stored; "
                                     "the run on release is)")

    def fail(msg: str) -> None:
        panel.lambda_line.content = f"{panel._lambda_text()} · {msg}"

    return LivePreview(panel.store, show, fail)


def request_for(panel: Any) -> None:
    """Post the Train panel's current λ's as a preview (LSDP with a finished run to start from)."""

    def build() -> PreviewRequest | None:
        s = panel.settings()
        if s.method != "lsdp":
            return None
        warm = panel.warm_base(s)
        ids = panel.demo_ids_for("lsdp")
        if warm is None or not ids:
            return None
        return PreviewRequest(int(ids[0]), int(warm), float(s.lambda1), float(s.lambda2), dict(s.options))

    panel.preview.request(build)
