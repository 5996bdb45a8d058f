"""The Recordings panel: list and select recordings and demonstrations,
upload a file, attach ball positions to a recording, preview and accept a
segmentation, rename and delete recordings and demonstrations (deleting
asks for a confirmation).

Every action writes through the :class:`~app.store.Store`; the panel only
holds widget handles and the preview it is showing. The functions behind
the buttons (:meth:`RecordingsPanel.handle_upload`,
:meth:`RecordingsPanel.handle_ball_upload`, :meth:`RecordingsPanel.preview`,
:meth:`RecordingsPanel.accept`, :meth:`RecordingsPanel.rename`,
:meth:`RecordingsPanel.delete`, :meth:`RecordingsPanel.rename_demo`,
:meth:`RecordingsPanel.delete_demo`) are the same code paths the tests call.
"""

from __future__ import annotations

import re
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from app.ui.common.text import escape_md  # noqa: F401 (also re-exported: the tab's own helper before)
from app.ui.common.uploads import (  # noqa: F401 (re-exported: the panel's upload functions)
    JointMapMemory,
    UploadError,
    _check_size,
    format_size,
    install_upload_guard,
    parse_ball_upload,
    parse_upload,
    upload_joint_map,
    upload_stem,
)

from app.ui.recordings.uploading import RecordingUploads

if TYPE_CHECKING:
    from app.ui.common.view import ClientView

FloatArray = NDArray[np.float64]

WHOLE = "(whole recording)"
TRAIN_ONE = "the selected demonstration"
TRAIN_REC = "all demonstrations of this recording"
SET_PREFIX = "set: "
DEFAULT_D = 5
DEFAULT_WINDOW = 1.0


def demo_label(k: int, name: str, start_s: float, stop_s: float, demo_id: int,
               flag: str | None = None, note: str = "") -> str:
    """Dropdown label of a demonstration: ``demo <id>`` (the one number used
    everywhere: lists, the Train panel, the status line), its window, the
    name the user gave, its flag and note.

    Automatic names (``"<recording> #<n>"``, given by the store) are left out.
    ``k`` (its place in the recording) is not shown: one number per demonstration.
    """
    shown = "" if re.fullmatch(r".* #\d+", name) else f" · {name}"
    mark = {"keep": " · ✓ keep", "reject": " · ✗ reject"}.get(flag or "", "")
    tail = f" · {note[:40]}" if note else ""
    return f"demo {demo_id}{shown} · {start_s:.2f}–{stop_s:.2f} s{mark}{tail}"


def movement_count(rec: Any, window: float) -> int:
    """How many movements a fresh recording's segmentation preview asks for:
    the clearly fastest ones :func:`segment_windows` can find in ``rec`` with
    ``window``-second windows (0 when none, or when it is shorter than one window).

    Movements are found by the rule and defaults of
    :func:`app.data.segment.find_movements` (peaks faster than 0.5 rad/s,
    at least one window apart). Sorted by peak speed, the count stops at the
    first drop to less than half the previous peak: in a teach-in session the
    slow repositioning between serves (below 1 rad/s against a serve's 4–6
    rad/s) is not counted, while movements of similar speed all are. Defect 4:
    the count is the recording's own, never the one viewed before.
    """
    from app.data.movements import MovementRule, detect
    from app.data.segment import joint_speed

    rate = float(rec.sample_rate)
    if int(round(float(window) * rate)) > rec.n_samples:
        return 0
    raw = detect(joint_speed(rec), MovementRule(min_gap=float(window)), rate)
    peaks = np.sort([m.peak_speed for m in raw])[::-1]
    drops = np.nonzero(peaks[1:] < 0.5 * peaks[:-1])[0]
    return int(drops[0] + 1) if drops.size else int(peaks.size)


def segment_windows(rec: Any, d: int, window: float) -> list[tuple[int, int]]:
    """The ``d`` fastest movements of ``rec`` as windows of ``window`` seconds."""
    from app.data import segment

    demos = segment.segment(rec, int(d), duration=float(window))
    return [(int(x.start), int(x.stop)) for x in demos]


def _set_options(dropdown: Any, options: tuple[str, ...]) -> None:
    """Assign dropdown options only when they changed (no message churn)."""
    if tuple(dropdown.options) != options:
        dropdown.options = options


def empty_state(robot: Any) -> str:
    """What the Recordings tab says while the store is empty: how to bring data for this robot."""
    names = ", ".join(f"`{escape_md(n)}`" for n in robot.joint_names)
    return (
        f"*No recording yet for **{escape_md(robot.name)}** ({robot.n_joints} joints: {names}).*  \n"
        "Bring data: **Upload recording** (a CSV with a `t` column and one column per joint, named as "
        "above or mapped in *Joint map*; an SL text dump; NPZ; a ROS bag / MCAP with JointState), a .zip "
        "of several, or stream live from the robot (`lsdp serve --listen HOST:PORT`, `lsdp replay FILE "
        "--to udp://HOST:PORT` to try it). Joint angles in rad, time in s. To try the studio first: "
        f"`lsdp demo-data session.csv --robot {escape_md(robot.name)}` writes movements inside its limits "
        "(a robot of `lsdp robot list`)."
    )


class RecordingsPanel(RecordingUploads):
    """Widgets of the Recordings tab. Build inside the tab's context."""

    def __init__(self, dash: ClientView) -> None:
        self.dash = dash
        gui = dash.gui
        self._lock = threading.RLock()
        self._rec_labels: dict[str, int] = {}
        self._demo_labels: dict[str, int | None] = {}
        self._preview: tuple[int, list[tuple[int, int]]] | None = None
        self._shown_rec: tuple[int, str] | None = None
        self._shown_demo: tuple[int | None, str] | None = None

        self.recording = gui.add_dropdown("Recording", ("(none)",), hint="Recordings in the session store")
        self.demo = gui.add_dropdown("Demonstration", (WHOLE,), hint="The movement played and trained on")
        self.train_set = gui.add_dropdown(
            "Train on", (TRAIN_ONE, TRAIN_REC), initial_value=TRAIN_REC,
            hint="Which demonstrations the Training panel uses (cLSDP couples several)",
        )
        self.info = gui.add_markdown("")
        self.upload = gui.add_upload_button(
            "Upload recording", icon=None,
            hint=f"SL text dump, CSV, NPZ, ROS bag / MCAP, or a .zip of several "
                 f"(at most {format_size(dash.upload_limit_bytes)})",
        )
        robot = dash.robot
        self.joint_maps = JointMapMemory(Path(dash.store.path).parent / "upload_joint_maps.json")
        self.joint_map = gui.add_text(
            "Joint map", self.joint_maps.get(robot.name),
            hint=f"When the file's joint names are not {robot.name}'s ({', '.join(robot.joint_names)}): "
                 "'file_name=robot_joint, ...'. Joints the robot lacks are dropped. Remembered for this robot.",
        )
        self.ball_upload = gui.add_upload_button(
            "Attach ball file", icon=None,
            hint="Ball positions for the selected recording: text, 4 columns t [s], x, y, z [m] "
                 "(like ball_0.txt)",
        )
        with gui.add_folder("Segmentation", expand_by_default=True):
            self.seg_d = gui.add_number("Demonstrations d", DEFAULT_D, min=1, max=100, step=1)
            self.seg_window = gui.add_number("Window [s]", DEFAULT_WINDOW, min=0.05, max=30.0, step=0.05)
            self.seg_plot = gui.add_uplot(
                data=(np.array([0.0, 1.0]), np.zeros(2), np.zeros(2)),
                series=(
                    {"label": "t [s]"},
                    {"label": "‖q̇‖ [rad/s]", "stroke": "rgb(60,60,60)", "width": 1.2,
                     "points": {"show": False}},
                    {"label": "windows", "stroke": "rgba(235,120,30,0.9)",
                     "fill": "rgba(235,120,30,0.25)", "width": 1.0, "points": {"show": False}},
                ),
                title="joint speed and detected windows",
                scales={"x": {"time": False}},
                height=150,
                padding=(10, 16, 0, 0),
                axes=({}, {"size": 50}),
            )
            self.seg_status = gui.add_markdown("")
            self.seg_preview = gui.add_button("Preview segmentation")
            self.seg_accept = gui.add_button("Accept segmentation", color="green", disabled=True)
        with gui.add_folder("Manage", expand_by_default=False):
            self.new_name = gui.add_text("Name", "")
            self.rename_button = gui.add_button("Rename recording")
            self.delete_button = gui.add_button("Delete recording", color="red")
            self.demo_name = gui.add_text("Demonstration name", "", disabled=True)
            self.rename_demo_button = gui.add_button("Rename demonstration", disabled=True)
            self.delete_demo_button = gui.add_button("Delete demonstration", color="red", disabled=True)
            self.undo_button = gui.add_button("Undo delete", disabled=True,
                                              hint="Bring back the last deleted recording, demonstration, run or set")

        self.recording.on_update(self._on_recording)
        self.demo.on_update(self._on_demo)
        self.train_set.on_update(self.dash.guard(lambda e: e.client is not None and self.dash._fire_selection()))
        self.upload.on_upload(self._on_upload)
        self.early_guard = install_upload_guard(dash.target, self.upload, self._refuse_early)
        self.ball_upload.on_upload(self._on_ball_upload)
        self.ball_guard = install_upload_guard(dash.target, self.ball_upload, self._refuse_early)
        self.seg_d.on_update(self._on_seg_param)
        self.seg_window.on_update(self._on_seg_param)
        self.seg_preview.on_click(lambda e: self._safe(self.preview, e.client))
        self.seg_accept.on_click(lambda e: self._safe(self.accept, e.client))
        self.rename_button.on_click(lambda e: self._safe(lambda: self.rename(self.new_name.value), e.client))
        self.delete_button.on_click(lambda e: self._safe(lambda: self._on_delete(e), e.client))
        self.rename_demo_button.on_click(
            lambda e: self._safe(lambda: self.rename_demo(self.demo_name.value), e.client)
        )
        self.delete_demo_button.on_click(lambda e: self._safe(lambda: self._on_delete_demo(e), e.client))
        self.undo_button.on_click(lambda e: self._safe(lambda: self.undo(e.client), e.client))

    # --- helpers ------------------------------------------------------------
    def _safe(self, fn: Any, client: Any = None) -> Any:
        """Run ``fn`` for a GUI callback; errors become a notification to
        ``client`` (:meth:`ClientView.run_guarded <app.ui.common.view.ClientView.run_guarded>`)."""
        return self.dash.run_guarded(fn, client)

    def train_on_recording(self) -> bool:
        return self.train_set.value == TRAIN_REC

    def train_choice(self) -> tuple[str, str | None]:
        """What "Train on" says: ``("one", None)``, ``("recording", None)`` or ``("set", name)``."""
        value = str(self.train_set.value)
        if value.startswith(SET_PREFIX):
            return "set", value[len(SET_PREFIX):]
        return ("recording", None) if value == TRAIN_REC else ("one", None)

    # --- lists --------------------------------------------------------------
    def refresh(self, recs: list[Any] | None = None) -> None:
        """Re-read recordings and demonstrations from the store and show the
        dashboard's selection (never fires selection changes itself).

        ``recs``: ``store.list_recordings()`` when the caller has just read it.
        """
        store = self.dash.store
        with self._lock:
            if recs is None:
                recs = store.list_recordings()
            labels: dict[str, int] = {}
            for r in recs:
                labels[f"{r.id}: {r.name} ({r.duration:.1f} s, {r.n_demonstrations} demos)"] = r.id
            self._rec_labels = labels
            rec_id = self.dash.selected_recording_id()
            _set_options(self.recording, tuple(labels) or ("(none)",))
            if rec_id is not None:
                for lab, rid in labels.items():
                    if rid == rec_id and self.recording.value != lab:
                        self.recording.value = lab
            demo_labels: dict[str, int | None] = {WHOLE: None}
            info = next((r for r in recs if r.id == rec_id), None)
            demo_names: dict[int, str] = {}
            if rec_id is not None:
                rate = info.sample_rate if info else 1.0
                for k, dm in enumerate(store.list_demonstrations(rec_id)):
                    label = demo_label(k, dm.name, dm.start / rate, dm.stop / rate, dm.id, dm.flag, dm.note)
                    demo_labels[label] = dm.id
                    demo_names[dm.id] = dm.name
            self._demo_labels = demo_labels
            _set_options(self.demo, tuple(demo_labels))
            demo_id = self.dash.current_demo_id()
            for lab, did in demo_labels.items():
                if did == demo_id and self.demo.value != lab:
                    self.demo.value = lab
            shown_demo = (demo_id, demo_names.get(demo_id, "") if demo_id is not None else "")
            if self._shown_demo != shown_demo:
                self._shown_demo = shown_demo
                self.demo_name.value = shown_demo[1]
                none = demo_id is None
                for handle in (self.demo_name, self.rename_demo_button, self.delete_demo_button):
                    handle.disabled = none
            trash = store.list_trash()
            self.undo_button.disabled = not trash
            self.undo_button.label = f"Undo delete of {trash[0].label}"[:60] if trash else "Undo delete"
            if info is None:
                self.info.content = empty_state(self.dash.robot)
            else:
                notes = "".join(f"\n- {escape_md(n)}" for n in info.notes[:4])
                self.info.content = (
                    f"**{escape_md(info.name)}** · {info.n_samples} samples · "
                    f"{info.sample_rate:g} Hz · {info.n_joints} joints"
                    f"{' · balls' if info.has_balls else ''}  \n"
                    f"source: {escape_md(info.source[:80])}{notes}"
                )
                if self._shown_rec != (info.id, info.name):
                    first = self._shown_rec is None or self._shown_rec[0] != info.id
                    self._shown_rec = (info.id, info.name)
                    self.new_name.value = info.name
                    if first:
                        # each recording its own count: the one stored with it, else detected
                        self.seg_d.value = min(max(info.n_demonstrations or self._detected_count(info.id), 1), 100)
                        with self._lock:
                            if self._preview is not None and self._preview[0] != info.id:
                                self._preview = None
                                self.seg_accept.disabled = True
                                self.seg_status.content = ""
                        self.show_speed(info.id)

    def _detected_count(self, rec_id: int) -> int:
        """Movements found in recording ``rec_id`` with the current window (0 when it cannot be read)."""
        try:
            return movement_count(self.dash.get_recording(rec_id), float(self.seg_window.value))
        except (ValueError, KeyError):
            return 0

    def _on_recording(self, event: Any) -> None:
        if event.client is None:
            return

        def _select() -> None:
            rid = self._rec_labels.get(self.recording.value)
            if rid is not None and rid != self.dash.selected_recording_id():
                self.dash.select(rid, None, first_demo=True)

        self._safe(_select, event.client)

    def _on_demo(self, event: Any) -> None:
        if event.client is None:
            return

        def _select() -> None:
            if self.demo.value in self._demo_labels:
                did = self._demo_labels[self.demo.value]
                if did != self.dash.current_demo_id():
                    self.dash.select(self.dash.selected_recording_id(), did)

        self._safe(_select, event.client)

    # --- segmentation -----------------------------------------------------------
    def show_speed(self, rec_id: int | None, windows: list[tuple[int, int]] | None = None) -> None:
        """Plot the joint speed of a recording with ``windows`` shaded."""
        if rec_id is None:
            return
        from app.data.segment import joint_speed

        rec = self.dash.get_recording(rec_id)
        ctx = getattr(self.dash, "ctx", None)  # a recording's samples never change: its speed neither
        speed = joint_speed(rec) if ctx is None else ctx.memo(("speed", int(rec_id), rec.n_samples),
                                                               lambda: joint_speed(rec))
        t = rec.t - rec.t[0]
        shade = np.zeros_like(speed)
        top = float(np.max(speed)) if speed.size else 1.0
        if windows is None:
            windows = [(d.start, d.stop) for d in self.dash.store.list_demonstrations(rec_id)]
        for a, b in windows:
            shade[a:b] = top
        n = t.size
        if n > 1500:
            # keep the window edges visible when decimating: max over blocks
            k = int(np.ceil(n / 1500))
            m = (n // k) * k
            t_d = t[:m:k]
            speed_d = speed[:m].reshape(-1, k).max(axis=1)
            shade_d = shade[:m].reshape(-1, k).max(axis=1)
        else:
            t_d, speed_d, shade_d = t, speed, shade
        self.seg_plot.data = (t_d, speed_d, shade_d)

    def _on_seg_param(self, event: Any) -> None:
        if event.client is None:
            return
        self._safe(self.preview, event.client)

    def preview(self, d: int | None = None, window: float | None = None) -> list[tuple[int, int]]:
        """Segment the selected recording (not stored until :meth:`accept`).

        Returns
        -------
        list of (start, stop)
            Sample windows of the ``d`` fastest movements.
        """
        rec_id = self.dash.selected_recording_id()
        if rec_id is None:
            raise ValueError("no recording selected")
        d = int(self.seg_d.value if d is None else d)
        window = float(self.seg_window.value if window is None else window)
        rec = self.dash.get_recording(rec_id)
        windows = segment_windows(rec, d, window)
        if int(self.seg_d.value) != d:
            self.seg_d.value = d
        if float(self.seg_window.value) != window:
            self.seg_window.value = window
        with self._lock:
            self._preview = (rec_id, windows)
        self.show_speed(rec_id, windows)
        self.seg_status.content = (
            f"Preview: {len(windows)} window(s) of {window:g} s. **Accept** replaces the "
            f"recording's demonstrations."
        )
        self.seg_accept.disabled = False
        return windows

    def accept(self) -> list[int]:
        """Store the previewed windows as the recording's demonstrations."""
        with self._lock:
            preview = self._preview
            self._preview = None
        if preview is None:
            raise ValueError("no segmentation preview to accept: press Preview first")
        rec_id, windows = preview
        ids = self.dash.store.replace_demonstrations(rec_id, windows)
        self.seg_accept.disabled = True
        self.seg_status.content = f"Accepted: {len(ids)} demonstration(s)."
        self.dash.select(rec_id, ids[0] if ids else None)
        self.show_speed(rec_id)
        self.dash.notify("Segmentation accepted", f"{len(ids)} demonstration(s) stored", color="green")
        return ids

    # --- rename / delete ------------------------------------------------------------
    def rename(self, name: str) -> None:
        rec_id = self.dash.selected_recording_id()
        if rec_id is None:
            raise ValueError("no recording selected")
        name = _check_name(name)
        self.dash.store.rename_recording(rec_id, name)
        self.dash.refresh()

    def delete(self, rec_id: int) -> None:
        """Delete a recording and its demonstrations (after confirmation)."""
        self.dash.store.delete_recording(rec_id)
        with self._lock:
            if self._preview is not None and self._preview[0] == rec_id:
                self._preview = None
        self.dash.refresh(reselect=True)
        self.show_speed(self.dash.selected_recording_id())

    def rename_demo(self, name: str) -> None:
        """Rename the playing demonstration."""
        demo_id = self.dash.current_demo_id()
        if demo_id is None:
            raise ValueError("no demonstration selected (the whole recording is playing)")
        name = _check_name(name)
        self.dash.store.rename_demonstration(demo_id, name)
        self.dash.refresh()

    def undo(self, client: Any = None) -> None:
        """Bring back the last deleted item (any kind) with its ids."""
        back = self.dash.store.undo_delete()
        self.dash.notify("Restored", back.label, color="green", client=client)
        self.dash.refresh()
        self.show_speed(self.dash.selected_recording_id())

    def delete_demo(self, demo_id: int) -> None:
        """Delete a demonstration (after confirmation); its recording stays."""
        self.dash.store.delete_demonstration(demo_id)
        self.dash.refresh()
        self.show_speed(self.dash.selected_recording_id())

    def _confirm_delete(self, client: Any, title: str, text_md: str, delete: Any, what: str) -> None:
        """A modal asking ``client`` to confirm; Delete runs ``delete()`` and
        tells everyone ``what`` was deleted."""
        with client.gui.add_modal(title) as modal:
            client.gui.add_markdown(text_md)
            yes = client.gui.add_button("Delete", color="red")
            no = client.gui.add_button("Cancel")

        def _delete() -> None:
            delete()
            self.dash.notify_all("Deleted", what)

        def _yes(_e: Any) -> None:
            modal.close()
            self._safe(_delete, client)

        yes.on_click(_yes)
        no.on_click(lambda _e: modal.close())

    def _on_delete(self, event: Any) -> None:
        rec_id = self.dash.selected_recording_id()
        if rec_id is None or event.client is None:
            return
        info = next((r for r in self.dash.store.list_recordings() if r.id == rec_id), None)
        if info is None:
            return
        self._confirm_delete(
            event.client, "Delete recording?",
            f"Delete **{escape_md(info.name)}** and its {info.n_demonstrations} "
            "demonstration(s) from the session store? **Undo delete** (Manage) brings it back "
            "while the server runs.",
            lambda: self.delete(rec_id), f"recording {info.name}",
        )

    def _on_delete_demo(self, event: Any) -> None:
        demo_id = self.dash.current_demo_id()
        if demo_id is None or event.client is None:
            return
        rec_id = self.dash.selected_recording_id()
        demo = next((d for d in self.dash.store.list_demonstrations(rec_id) if d.id == demo_id), None)
        if demo is None:
            return
        self._confirm_delete(
            event.client, "Delete demonstration?",
            f"Delete demonstration **{escape_md(demo.name)}** ({demo.duration:.2f} s) from the "
            "session store? Its recording stays; runs trained on it keep their results. "
            "**Undo delete** (Manage) brings it back while the server runs.",
            lambda: self.delete_demo(demo_id), f"demonstration {demo.name}",
        )


def _check_name(name: str) -> str:
    """A new name, stripped; ValueError when empty or longer than 200 characters."""
    name = str(name).strip()
    if not name:
        raise ValueError("the new name is empty")
    if len(name) > 200:
        raise ValueError(f"the new name has {len(name)} characters, at most 200 allowed")
    return name
