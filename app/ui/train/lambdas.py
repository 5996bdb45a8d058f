"""The λ controls of the Train tab (a mixin of :class:`~app.ui.train.panel.TrainingPanel`).

λ1 and λ2 each have a slider (log10 λ in 0.01 steps) and a box holding the
value exactly as typed; :meth:`LambdaControls.set_lambda` takes a typed value,
:meth:`LambdaControls.lambda_changed` follows a slider (and schedules the
warm-started re-fit on release, see :mod:`app.ui.train.panel`),
:meth:`LambdaControls.load_defaults` loads a method's defaults. It uses the
panel's widgets (``log_l1``, ``log_l2``, ``l1_text``, ``l2_text``,
``lambda_line``, ``refit_box``, the advanced options) and state (``_exact``,
``_lock``, ``_refit_timer``, ``_closed``).
"""

from __future__ import annotations

import math
import threading
from typing import TYPE_CHECKING, Any

from app.ui.train import preview
from app.ui.train.settings import (
    LOG_L1_RANGE,
    LOG_L2_RANGE,
    METHODS,
    RELEASE_DEBOUNCE_S,
    default_settings,
    method_defaults,
)

if TYPE_CHECKING:  # pragma: no cover
    import viser

__all__ = ["LambdaControls"]


class LambdaControls:
    """λ sliders, exact λ boxes and the re-fit on release of a :class:`~app.ui.train.panel.TrainingPanel`."""

    def _lam(self, key: str) -> float:
        """λ as the run uses it: the typed value while the slider still points at
        it (within half a step), else the slider's 10 ** value to 3 digits, as shown."""
        slider = self.log_l1 if key == "l1" else self.log_l2
        v = float(slider.value)
        exact = self._exact.get(key)
        if exact is not None and exact > 0 and abs(math.log10(exact) - v) <= 0.0051:
            return float(exact)
        return float(f"{10.0 ** v:.3g}")

    @property
    def lambda1(self) -> float:
        """λ1 exactly as shown in the λ1 box (typed, or the slider's 10 ** value)."""
        return self._lam("l1")

    @property
    def lambda2(self) -> float:
        """λ2 exactly as shown in the λ2 box (typed, or the slider's 10 ** value)."""
        return self._lam("l2")

    def set_lambda(self, key: str, value: Any) -> float:
        """Take λ1 (``key="l1"``) or λ2 (``"l2"``) exactly (what typing in its box does);
        the slider follows to the nearest step. ValueError for a non-number or < 0."""
        name = "λ1" if key == "l1" else "λ2"
        try:
            lam = float(str(value).strip())
        except ValueError:
            raise ValueError(f"{name}: expected a number >= 0 (e.g. 2.7e-6), got {value!r}") from None
        if not math.isfinite(lam) or lam < 0:
            raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        slider, lo, hi = (self.log_l1, *LOG_L1_RANGE) if key == "l1" else (self.log_l2, *LOG_L2_RANGE)
        self._exact[key] = lam
        if lam > 0:
            target = round(min(max(math.log10(lam), lo), hi), 2)
            if abs(float(slider.value) - target) > 1e-9:
                slider.value = target
        self._sync_texts()
        self.lambda_line.content = self._lambda_text()
        return lam

    def _on_lambda_text(self, key: str, event: Any) -> None:
        if event.client is None:  # our own update
            return
        box = self.l1_text if key == "l1" else self.l2_text
        self.set_lambda(key, box.value)
        self.lambda_changed(from_user=True)

    def _sync_texts(self) -> None:
        for key, box in (("l1", self.l1_text), ("l2", self.l2_text)):
            text = repr(self._lam(key))
            if box.value != text:
                box.value = text

    def _lambda_text(self) -> str:
        return f"λ1 = **{self.lambda1!r}**  ·  λ2 = **{self.lambda2!r}** (the run uses exactly these)"

    def lambda_changed(self, *, from_user: bool = True) -> None:
        """A λ slider moved: update the λ boxes and line; schedule a re-fit if enabled.

        The re-fit fires :data:`RELEASE_DEBOUNCE_S` after the last change
        ("released"); see the module docstring.
        """
        self._sync_texts()
        self.lambda_line.content = self._lambda_text()
        if not from_user or not self.refit_box.value:
            return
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
        self.lambda_changed(from_user=event.client is not None)
