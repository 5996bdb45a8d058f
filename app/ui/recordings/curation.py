"""Curation in the Recordings tab: trim the playing demonstration (numbers in
seconds and a two-handle slider under the segmentation plot), flag it keep /
reject with a note, and named sets of demonstrations from any recordings
(the "Train on" choice of cLSDP and of the comparison), plus undo of the
last delete.

Every action writes through the store; trimming never changes the
recording itself.
"""

from __future__ import annotations

import threading
from typing import Any

from app.store.curation import MIN_WINDOW
from app.ui.recordings.panel import SET_PREFIX

NOT_JUDGED = "not judged"
FLAG_CHOICES = (NOT_JUDGED, "keep", "reject")
NO_SET = "—"


class CurationPanel:
    """Widgets of the curation folders of one view (inside the Recordings tab)."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self.store = view.store
        gui = view.gui
        self._lock = threading.RLock()
        self._busy = False  # syncing slider <-> numbers from the server
        self._set_labels: dict[str, int] = {}
        self._shown: tuple[int | None, int, int] | None = None
        with gui.add_folder("Curate demonstration", expand_by_default=True):
            self.window = gui.add_multi_slider(
                "Window [s]", min=0.0, max=1.0, step=0.002, initial_value=(0.0, 1.0),
                hint="Drag the handles to move the playing demonstration's start and stop (seconds "
                     "of the recording, as on the plot above); Apply trim stores it",
            )
            self.start = gui.add_number("Start [s]", 0.0, min=0.0, step=0.002)
            self.stop = gui.add_number("Stop [s]", 1.0, min=0.0, step=0.002)
            self.apply_trim = gui.add_button("Apply trim", disabled=True)
            self.flag = gui.add_dropdown("Flag", FLAG_CHOICES, initial_value=NOT_JUDGED,
                                         hint="Rejected demonstrations are left out of training sets "
                                              "unless 'Include rejected' is on")
            self.note = gui.add_text("Note", "")
            self.save_flag = gui.add_button("Save flag and note", disabled=True)
        with gui.add_folder("Sets", expand_by_default=False):
            self.set_pick = gui.add_dropdown("Set", (NO_SET,), hint="Named sets of demonstrations from any recordings")
            self.set_name = gui.add_text("Set name", "")
            self.set_buttons = gui.add_button_group("Set action", ("New", "Add demo", "Remove demo", "Delete set"))
            self.include_rejected = gui.add_checkbox("Include rejected", False,
                                                     hint="Train on rejected demonstrations too")
            self.set_info = gui.add_markdown("")
        guard = view.guard
        self.window.on_update(guard(self._on_window))
        self.start.on_update(guard(self._on_numbers))
        self.stop.on_update(guard(self._on_numbers))
        self.apply_trim.on_click(guard(lambda _e: self.trim(float(self.start.value), float(self.stop.value)),
                                       title="Not trimmed"))
        self.save_flag.on_click(guard(lambda _e: self.save(), title="Flag not saved"))
        self.set_buttons.on_click(guard(self._on_set_action, title="Set not changed"))
        self.set_pick.on_update(guard(self._on_set_pick))
        self.include_rejected.on_update(guard(lambda e: e.client is not None and view.fire_selection()))
        view.on_selection(self.refresh)
        self.refresh()

    # ------------------------------------------------------------ reading
    def _demo(self) -> Any | None:
        demo_id = self.view.current_demo_id()
        rec_id = self.view.selected_recording_id()
        if demo_id is None or rec_id is None:
            return None
        return next((d for d in self.store.list_demonstrations(rec_id) if d.id == demo_id), None)

    def picked_set(self) -> int | None:
        """The set picked in the Set dropdown (None: none)."""
        return self._set_labels.get(str(self.set_pick.value))

    # ------------------------------------------------------------ showing
    def refresh(self) -> None:
        """Show the playing demonstration's window, flag and note, and the sets."""
        demo = self._demo()
        rec_id = self.view.selected_recording_id()
        with self._lock:
            self._busy = True
            try:
                none = demo is None
                for h in (self.apply_trim, self.save_flag):
                    h.disabled = none
                if demo is not None:
                    rec = self.view.get_recording(rec_id)
                    rate = float(rec.sample_rate)
                    total = (rec.n_samples - 1) / rate
                    shown = (demo.id, demo.start, demo.stop)
                    if self._shown != shown:
                        self._shown = shown
                        self.window.max = max(round(total, 3), 0.01)
                        a, b = demo.start / rate, min(demo.stop / rate, total)
                        self.window.value = (round(a, 3), round(b, 3))
                        self.start.value, self.stop.value = round(a, 3), round(b, 3)
                        self.flag.value = demo.flag or NOT_JUDGED
                        self.note.value = demo.note
            finally:
                self._busy = False
        self.refresh_sets()

    def refresh_sets(self) -> None:
        sets = self.store.list_sets()
        with self._lock:
            picked = self.picked_set()
            self._set_labels = {f"{s.name} ({len(s.demo_ids)})": s.id for s in sets}
            options = tuple(self._set_labels) or (NO_SET,)
            if tuple(self.set_pick.options) != options:
                self.set_pick.options = options
            again = next((lab for lab, sid in self._set_labels.items() if sid == picked), None)
            if again is not None and self.set_pick.value != again:
                self.set_pick.value = again
            # the Train on choices: one, the recording, or a set
            rp = self.view.recordings
            base = tuple(o for o in rp.train_set.options if not str(o).startswith(SET_PREFIX))
            wanted = base + tuple(SET_PREFIX + s.name for s in sets)
            if tuple(rp.train_set.options) != wanted:
                current = rp.train_set.value
                rp.train_set.options = wanted
                if current in wanted:
                    rp.train_set.value = current
        sid = self.picked_set()
        if sid is None:
            self.set_info.content = "*No set yet: name one and press New.*"
            return
        s = next(x for x in sets if x.id == sid)
        info = {d.id: d for d in self.store.list_demonstrations()}
        lines = []
        for did in s.demo_ids:
            d = info.get(did)
            if d is None:
                continue
            mark = {"keep": " ✓", "reject": " ✗ rejected"}.get(d.flag or "", "")
            lines.append(f"- demo {did} · {_md(d.recording_name)}{mark}")
        self.set_info.content = "\n".join(lines) or "*empty set*"

    # ------------------------------------------------------------ actions
    def trim(self, start_s: float, stop_s: float) -> None:
        """Move the playing demonstration to ``[start_s, stop_s]`` seconds of its recording."""
        demo = self._demo()
        if demo is None:
            raise ValueError("no demonstration playing: pick one to trim")
        rec = self.view.get_recording(demo.recording_id)
        rate = float(rec.sample_rate)
        start = int(round(float(start_s) * rate))
        stop = int(round(float(stop_s) * rate))
        if stop - start < MIN_WINDOW:
            raise ValueError(f"demonstration {demo.id}: stop must be at least {MIN_WINDOW / rate:.3f} s "
                             f"after start (got {start_s:.3f}–{stop_s:.3f} s)")
        self.store.trim_demonstration(demo.id, max(start, 0), min(stop, rec.n_samples))
        self.view.notify("Trimmed", f"demo {demo.id}: {start / rate:.3f}–{stop / rate:.3f} s", color="green")
        self.view.refresh()
        self.view.select(demo.recording_id, demo.id)
        self.view.recordings.show_speed(demo.recording_id)
        self.refresh()

    def save(self) -> None:
        demo = self._demo()
        if demo is None:
            raise ValueError("no demonstration playing")
        flag = None if self.flag.value == NOT_JUDGED else str(self.flag.value)
        self.store.flag_demonstration(demo.id, flag, str(self.note.value))
        self.view.refresh()
        self.view.fire_selection()

    def _on_window(self, event: Any) -> None:
        if self._busy or event.client is None:
            return
        a, b = (float(v) for v in self.window.value)
        with self._lock:
            self._busy = True
            try:
                self.start.value, self.stop.value = round(a, 3), round(b, 3)
            finally:
                self._busy = False

    def _on_numbers(self, event: Any) -> None:
        if self._busy or event.client is None:
            return
        a, b = float(self.start.value), float(self.stop.value)
        with self._lock:
            self._busy = True
            try:
                self.window.value = (min(a, b), max(a, b))
            finally:
                self._busy = False

    def _on_set_pick(self, event: Any) -> None:
        sid = self.picked_set()
        if sid is not None:
            self.set_name.value = self.store.get_set(sid).name
            self.refresh_sets()

    def _on_set_action(self, event: Any) -> None:
        from app.ui.common.widgets import _clicked

        self.set_action(_clicked(event, self.set_buttons))

    def set_action(self, action: str) -> int | None:
        """"New" (a set named by Set name, holding the playing demonstration),
        "Add demo" / "Remove demo" (the playing one, to/from the picked set), "Delete set"."""
        demo_id = self.view.current_demo_id()
        if action == "New":
            sid = self.store.create_set(str(self.set_name.value), [] if demo_id is None else [demo_id])
            self.refresh_sets()
            self.set_pick.value = next(lab for lab, s in self._set_labels.items() if s == sid)
            self.refresh_sets()
            return sid
        sid = self.picked_set()
        if sid is None:
            raise ValueError("pick a set first (or name one and press New)")
        members = list(self.store.get_set(sid).demo_ids)
        if action in ("Add demo", "Remove demo"):
            if demo_id is None:
                raise ValueError("no demonstration playing: pick one first")
            if action == "Add demo" and demo_id not in members:
                members.append(demo_id)
            elif action == "Remove demo":
                members = [d for d in members if d != demo_id]
            self.store.set_members(sid, members)
        elif action in ("Delete set", "Delete"):
            self.store.delete_set(sid)
            self.view.notify("Set deleted", "Undo delete (Manage) brings it back")
        self.refresh_sets()
        self.view.fire_selection()
        return sid


def _md(text: str) -> str:
    from app.ui.common.text import escape_md

    return escape_md(text)
