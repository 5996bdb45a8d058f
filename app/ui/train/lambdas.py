"""The Train panel's λ1 / λ2 controls: a log10 slider and an exact box per λ (no GUI built here).

The slider moves log10 λ in 0.01 steps within :data:`~app.ui.train.settings.LOG_L1_RANGE`
/ :data:`~app.ui.train.settings.LOG_L2_RANGE`; the box takes any λ ≥ 0 *exactly*
(issue 24 #8): the run uses the typed value while the slider still points at it —
at its nearest step, or at its end for a λ beyond the range (0 shows as the
bottom end) — and the line under the controls says when a λ lies beyond the
slider and when λ1 empties every fit (λ1 ≥ λ1_max, issue 24 #6). Moving the
slider away drops the typed value; the slider's 10 ** value (3 digits) counts.
"""

from __future__ import annotations

import math
from typing import Any

from app.ui.train.settings import LOG_L1_RANGE, LOG_L2_RANGE, METHODS, RELATIVE_LAMBDA1_EMPTY

__all__ = ["LambdaControls", "slider_position"]

#: Half a slider step: a typed λ counts while the slider is this close to its position.
_HALF_STEP = 0.0051


def slider_position(lam: float, lo: float, hi: float) -> float:
    """Where the log10 slider shows λ: log10 λ to the step (0.01), clipped to [lo, hi]; 0 → lo."""
    if lam <= 0:
        return lo
    return round(min(max(math.log10(lam), lo), hi), 2)


class LambdaControls:
    """Mixin of the Train panel: ``log_l1``/``log_l2`` sliders, ``l1_text``/``l2_text``
    boxes, ``lambda_line`` and ``_exact`` (the typed λ's) are the panel's."""

    _exact: dict[str, float | None]

    def _controls(self, key: str) -> tuple[Any, float, float]:
        return (self.log_l1, *LOG_L1_RANGE) if key == "l1" else (self.log_l2, *LOG_L2_RANGE)

    def _lam(self, key: str) -> float:
        """λ as the run uses it: the typed value while the slider still shows it, else
        the slider's 10 ** value to 3 digits, as shown."""
        slider, lo, hi = self._controls(key)
        v = float(slider.value)
        exact = self._exact.get(key)
        if exact is not None and abs(slider_position(exact, lo, hi) - v) <= _HALF_STEP:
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
        the slider follows to the nearest step, or to its end for a λ beyond its range.
        ValueError for a non-number or < 0."""
        name = "λ1" if key == "l1" else "λ2"
        try:
            lam = float(str(value).strip())
        except ValueError:
            raise ValueError(f"{name}: expected a number >= 0 (e.g. 2.7e-6), got {value!r}") from None
        if not math.isfinite(lam) or lam < 0:
            raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        slider, lo, hi = self._controls(key)
        self._exact[key] = lam
        target = slider_position(lam, lo, hi)
        if abs(float(slider.value) - target) > 1e-9:
            slider.value = target
        self._sync_texts()
        self.lambda_line.content = self._lambda_text()
        return lam

    def _forget_moved_exact(self) -> None:
        """The user moved a slider off a typed λ: from now on the slider's value counts."""
        for key in ("l1", "l2"):
            slider, lo, hi = self._controls(key)
            exact = self._exact.get(key)
            if exact is not None and abs(slider_position(exact, lo, hi) - float(slider.value)) > _HALF_STEP:
                self._exact[key] = None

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

    def lambda_notes(self) -> list[str]:
        """What the λ line adds: a λ beyond its slider, and a λ1 that empties every fit."""
        notes = []
        for key, name in (("l1", "λ1"), ("l2", "λ2")):
            _, lo, hi = self._controls(key)
            lam = self._lam(key)
            if lam <= 0 or not lo - _HALF_STEP <= math.log10(lam) <= hi + _HALF_STEP:
                notes.append(f"{name} is beyond the slider's range (the slider shows its end)")
        try:
            method = METHODS[self.method.value]
        except (AttributeError, KeyError):
            method = "lsdp"
        if method in ("lsdp", "clsdp") and self.lambda1 >= RELATIVE_LAMBDA1_EMPTY:
            notes.append(f"λ1 ≥ {RELATIVE_LAMBDA1_EMPTY:g} (= λ1_max): every feature is pruned and the fit "
                         "is the data's mean; lower λ1 to keep features")
        return notes

    def _lambda_text(self) -> str:
        text = f"λ1 = **{self.lambda1!r}**  ·  λ2 = **{self.lambda2!r}** (the run uses exactly these)"
        notes = self.lambda_notes()
        return text + ("  \n*" + "; ".join(notes) + "*" if notes else "")
