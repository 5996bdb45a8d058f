"""The Train panel's "re-fit on release": a warm-started run when a λ slider is released.

A mixin of :class:`app.ui.train.panel.TrainingPanel` (its module docstring says how
"released" is detected). While a slider moves, LSDP previews follow it
(:mod:`app.ui.train.preview`, nothing stored); :data:`~app.ui.train.settings.RELEASE_DEBOUNCE_S`
after the last value a re-fit is stored. A slow drag pauses longer than that:
a re-fit after which the slider moved again within
:data:`~app.ui.train.settings.DRAG_SETTLE_S` was such a pause, and the next
re-fit supersedes it (cancelled if it still runs, deleted from the store once
ended, issue 24 #7), so one drag stores one run, the last.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from app.store import TERMINAL_STATUSES
from app.ui.train import preview
from app.ui.train.settings import DRAG_SETTLE_S, RELEASE_DEBOUNCE_S, TrainSettings

__all__ = ["RefitOnRelease"]


class RefitOnRelease:
    """Mixin: :meth:`lambda_changed`, :meth:`refit`, :meth:`warm_base` of the Train panel."""

    def lambda_changed(self, *, from_user: bool = True) -> None:
        """A λ slider moved: update the λ boxes and line; schedule a re-fit if enabled.

        The re-fit fires :data:`RELEASE_DEBOUNCE_S` after the last change
        ("released"); see the module docstring.
        """
        self._sync_texts()
        self.lambda_line.content = self._lambda_text()
        if not from_user or not self.refit_box.value:
            return
        self._last_move = time.monotonic()
        preview.request_for(self)  # the ghost follows while dragging (app.ui.train.preview)
        with self._lock:
            if self._refit_timer is not None:
                self._refit_timer.cancel()
            timer = threading.Timer(RELEASE_DEBOUNCE_S, self._refit_from_timer)
            timer.daemon = True
            self._refit_timer = timer
        timer.start()

    def _refit_from_timer(self) -> None:
        with self._lock:
            if self._refit_timer is threading.current_thread():  # not a newer timer
                self._refit_timer = None
        if not self._closed:  # on the timer's thread: errors become a notification
            self.dashboard.run_guarded(self.refit, title="Re-fit not started")

    def refit(self, client: Any | None = None) -> int | None:
        """Warm-started re-fit with the current λ's (what "release" does).

        Starts from :meth:`warm_base` (the newest finished run of the same
        method on the same demonstrations); cancels a previous re-fit still
        queued or running.
        """
        self.preview.stop()  # released: the run replaces any preview
        s = self.settings()
        with self._lock:
            prev = self.refit_run
            stamp = self.timeline.get(prev, {}).get("submitted") if prev is not None else None
        if prev is not None and stamp is not None and 0.0 < self._last_move - stamp < DRAG_SETTLE_S:
            # the slider moved on within DRAG_SETTLE_S of the previous re-fit: that was a pause
            # of the same drag, not its release (issue 24 #7), so it leaves the store
            self._supersede(prev)
        elif prev is not None and self._status.get(prev) not in TERMINAL_STATUSES:
            try:
                self.jobs.cancel(prev)
            except Exception:  # already finished
                pass
        warm = self.warm_base(s)
        run_id = self.train(warm_start_run=warm, client=client, settings=s)
        with self._lock:
            self.refit_run = run_id
        return run_id

    def _supersede(self, run_id: int) -> None:
        """Drop re-fit ``run_id``: cancelled if it still runs, deleted from the store once ended."""
        with self._lock:
            self.superseded.add(int(run_id))
            ended = self._status.get(int(run_id)) in TERMINAL_STATUSES
        if ended:
            self._submit_result_work(lambda: self._drop_superseded(int(run_id)))
            return
        try:
            self.jobs.cancel(int(run_id))
        except Exception:  # finished meanwhile: its final event deletes it
            pass

    def warm_base(self, settings: TrainSettings | None = None) -> int | None:
        """The run a re-fit warm-starts from: the newest finished run with a
        primitive of the same method (LSDP/cLSDP) on the same demonstrations."""
        s = settings or self.settings()
        if s.method not in ("lsdp", "clsdp"):
            return None
        ids = self.demo_ids_for(s.method)
        try:
            runs = self.store.list_runs("done", history=False, kind="training")
        except Exception:
            return None
        with self._lock:
            dropped = set(self.superseded)  # a drag's pauses leave the store: never a warm start
        for r in reversed(runs):  # newest first
            if (r.method == s.method and list(r.demo_ids) == ids and r.primitive_id is not None
                    and int(r.id) not in dropped):
                return int(r.id)
        return None
