"""Uploads into the Recordings tab (a mixin of :class:`~app.ui.recordings.panel.RecordingsPanel`).

A recording file, a ``.zip`` of several, or a ball file for the selected
recording: read from the uploaded bytes (:mod:`app.ui.common.uploads`), stored,
selected; a file that cannot be read is refused with a notification naming it,
and a file over the upload limit is refused before its bytes arrive. It uses the
panel's ``dash`` (the view), ``upload``, ``ball_upload``, ``seg_window``,
``_safe`` and ``preview``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from app.ui.common.uploads import (
    _check_size,
    format_size,
    parse_ball_upload,
    parse_upload,
    upload_joint_map,
    upload_stem,
)

__all__ = ["RecordingUploads"]


class RecordingUploads:
    """The upload handling of a :class:`~app.ui.recordings.panel.RecordingsPanel` (see the module docstring)."""

    # --- upload ---------------------------------------------------------------
    def _refuse_early(self, client_id: int, filename: str, size: int) -> bool:
        """Size check when an upload starts (before its bytes arrive).

        Returns True when the upload is refused (and says so to its client).
        """
        if size <= self.dash.upload_limit_bytes:
            return False
        client = self.dash.server.get_clients().get(client_id)
        label = Path(filename or "upload").name or "upload"
        self.dash.notify(
            "Upload refused",
            f"{label}: {format_size(size)} is larger than the upload limit of "
            f"{format_size(self.dash.upload_limit_bytes)}",
            color="red", client=client,
        )
        return True

    def _on_upload(self, event: Any) -> None:
        f = self.upload.value
        self._safe(lambda: self.handle_upload(f.name, f.content, client=event.client), event.client)

    def _on_ball_upload(self, event: Any) -> None:
        f = self.ball_upload.value
        self._safe(lambda: self.handle_ball_upload(f.name, f.content, client=event.client), event.client)

    def handle_ball_upload(self, name: str, content: bytes, client: Any = None) -> bool:
        """Attach an uploaded ball file to the selected recording.

        Parameters
        ----------
        name : str
            File name as uploaded.
        content : bytes
            File content (see :func:`parse_ball_upload`).
        client : viser.ClientHandle, optional
            Who uploaded (gets the error message); None: everyone.

        Returns
        -------
        bool
            True when the balls were stored (replacing any the recording
            had); False when the file was refused (the store is then
            unchanged).
        """
        rec_id = self.dash.selected_recording_id()
        label = Path(name or "upload").name or "upload"
        if rec_id is None:
            self.dash.notify("Ball file refused", f"{label}: no recording selected to attach it to",
                             color="red", client=client)
            return False
        try:
            rec = self.dash.get_recording(rec_id)
            balls, note = parse_ball_upload(name, content, rec, limit_bytes=self.dash.upload_limit_bytes)
        except ValueError as err:
            self.dash.notify("Ball file refused", str(err), color="red", client=client)
            return False
        self.dash.store.set_balls(
            rec_id, balls, note=f"ball positions from {label} ({balls.shape[0]})" + (f"; {note}" if note else "")
        )
        self.dash.reload_recording(rec_id)
        self.dash.notify(
            "Ball file attached",
            f"{label}: {balls.shape[0]} ball positions on {rec.name or f'recording {rec_id}'}"
            + (f"; {note}" if note else ""),
            color="green", client=None,
        )
        return True

    def handle_upload(self, name: str, content: bytes, client: Any = None) -> int | None:
        """Store an uploaded recording; refuse bad files with a notification.

        Parameters
        ----------
        name : str
            File name as uploaded.
        content : bytes
            File content.
        client : viser.ClientHandle, optional
            Who uploaded (gets the error message); None: everyone.

        Returns
        -------
        int or None
            The new recording id, or None when the file was refused (the
            store is then unchanged).
        """
        from app.data.formats.archive import is_archive

        if is_archive(name):
            return self.handle_archive(name, content, client)
        try:
            mapping = upload_joint_map(self.joint_map.value)
            rec = parse_upload(name, content, self.dash.robot, limit_bytes=self.dash.upload_limit_bytes,
                               joint_map=mapping)
        except ValueError as err:
            self.dash.notify("Upload refused", str(err), color="red", client=client)
            return None
        if mapping:
            self.joint_maps.set(self.dash.robot.name, self.joint_map.value)
        store = self.dash.store
        rec_id = store.add_recording(rec, name=rec.name or upload_stem(name))
        window = float(self.seg_window.value)
        note = ""
        if rec.duration <= 2.0 * window:
            # One movement: the whole file is the demonstration.
            store.add_demonstrations(rec_id, [(0, rec.n_samples)])
            note = "stored as one demonstration"
        self.dash.select(rec_id, None, first_demo=True)
        if not note:
            try:
                self.preview()
                note = "check the segmentation preview and Accept it"
            except ValueError as err:
                note = f"no segmentation yet ({err})"
        self.dash.notify(
            "Recording uploaded",
            f"{rec.name or name}: {rec.n_samples} samples at {rec.sample_rate:g} Hz; {note}"
            + ("".join(f"; {n}" for n in rec.notes[:2])),
            color="green", client=None,
        )
        return rec_id

    def handle_archive(self, name: str, content: bytes, client: Any = None) -> int | None:
        """Store every recording of an uploaded ``.zip`` (several files in one go); returns the last id.

        Each member is read like an upload; a bad one is refused on its own (named in one notification).
        """
        from app.data.formats import read_recording
        from app.data.formats.archive import read_archive_bytes

        robot = self.dash.robot
        limit = self.dash.upload_limit_bytes
        try:
            _check_size(name, content, limit)
            items = read_archive_bytes(
                name, bytes(content), lambda label, data: parse_upload(label, data, robot, limit_bytes=limit),
                lambda path, label: read_recording(path, joint_names=tuple(robot.joint_names)), limit_bytes=limit)
        except ValueError as err:
            self.dash.notify("Upload refused", str(err), color="red", client=client)
            return None
        rec_id = None
        stored, refused = [], []
        for label, rec in items:
            if isinstance(rec, str):
                refused.append(rec)
                continue
            # a member is named by its own file name ("a" of "session.zip/session/a.txt")
            own = str(rec.name).rsplit("/", 1)[-1] if rec.name else rec.name
            rec = dataclasses.replace(rec, name=own)
            rec_id = self.dash.store.add_recording(rec, name=rec.name)
            if rec.duration <= 2.0 * float(self.seg_window.value):
                self.dash.store.add_demonstrations(rec_id, [(0, rec.n_samples)])
            stored.append(rec.name)
        if rec_id is not None:
            self.dash.select(rec_id, None, first_demo=True)
            self.dash.notify("Recordings uploaded", f"{name}: {len(stored)} recording(s): {', '.join(stored[:8])}"
                             + (" …" if len(stored) > 8 else ""), color="green", client=None)
        if refused:
            self.dash.notify("Refused", f"{len(refused)} file(s) of {name}: " + "; ".join(refused[:3]),
                             color="red", client=client)
        return rec_id
