"""Uploaded files: size limit, recordings and ball files read from the bytes a
browser sent, and the early refusal of an over-large upload (viser buffers an
upload whole before its callback runs). Used by the Recordings panel
(:mod:`app.ui.recordings.panel`) and the Export tab's model upload.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["JointMapMemory", "UploadError", "format_size", "parse_upload", "parse_ball_upload", "upload_stem",
           "install_upload_guard", "upload_joint_map"]

FloatArray = NDArray[np.float64]


def format_size(n_bytes: int | float) -> str:
    """``51.2 MB`` / ``40.1 kB`` / ``12 bytes`` (decimal units)."""
    n = float(n_bytes)
    if n >= 1e6:
        return f"{n / 1e6:.3g} MB"
    if n >= 1e3:
        return f"{n / 1e3:.3g} kB"
    return f"{int(n)} bytes"


class UploadError(ValueError):
    """An uploaded file that is refused; the message says what is wrong."""


def parse_upload(name: str, content: bytes, robot: Any, *, limit_bytes: int,
                 joint_map: Mapping[str, str] | None = None) -> Any:
    """Validate and read an uploaded recording.

    Parameters
    ----------
    name : str
        The file name as uploaded (its extension picks the format).
    content : bytes
        The file.
    robot : app.robots.Robot
        The joint count and names the recording must match.
    limit_bytes : int
        Largest accepted upload.
    joint_map : mapping, optional
        The file's joint names -> the robot's joints (``--joint-map``'s one
        meaning, :mod:`app.robots.joint_map`), for a bag's JointState names
        or a CSV/NPZ file's column names that are not the robot's. Columns
        the robot lacks (a gripper) are dropped, noted; a continuous joint
        of the robot is unwrapped in a bag.

    Returns
    -------
    Recording
        With its columns in the robot's joint order.

    Raises
    ------
    UploadError
        Naming the file and what is wrong (size, format, NaN, ragged rows,
        too few samples, wrong joint count ...).
    """
    from app.data import formats
    from app.data.recording import Recording

    label = _check_size(name, content, limit_bytes)
    try:
        # What the reader assumed (rate, resampling) is in rec.notes and
        # shown to the user; do not also print it as a Python warning.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", formats.RecordingWarning)
            bag = Path(label).suffix.lower() in formats.bag.BAG_SUFFIXES  # a bag's joints are matched by name
            continuous = [n for n, lo, hi in zip(robot.joint_names, robot.lower, robot.upper, strict=True)
                          if np.isinf(lo) and np.isinf(hi)]
            rec = formats.read_bytes(label, bytes(content), n_joints=None,
                                     joint_names=tuple(robot.joint_names) if bag else None,
                                     joint_map=dict(joint_map) if bag and joint_map else None,
                                     continuous=continuous)
    except ValueError as err:
        raise UploadError(_hint(str(err), robot)) from None
    if not bag:
        rec = _map_columns(rec, robot, joint_map or {}, label)
    if rec.n_samples < 2:
        raise UploadError(f"{label}: has {rec.n_samples} sample(s), expected at least 2")
    if not np.all(np.isfinite(rec.q)):
        raise UploadError(f"{label}: joint values contain NaN or inf")
    try:
        order = robot.column_order(rec.joint_names, label)
    except ValueError:
        # Generic column names (q1..q7, unnamed): take the columns as given.
        if rec.n_joints != robot.n_joints:
            raise UploadError(_hint(f"{label}: {rec.n_joints} joint columns ({', '.join(rec.joint_names)}), "
                                    f"expected {robot.n_joints}", robot))
        order = np.arange(rec.n_joints)
    return Recording(
        t=rec.t, q=np.ascontiguousarray(rec.q[:, order]), joint_names=tuple(robot.joint_names),
        sample_rate=rec.sample_rate, source=rec.source or label, name=upload_stem(label),
        notes=rec.notes, balls=rec.balls, time_origin_ns=rec.time_origin_ns,
    )


def upload_joint_map(text: str) -> dict[str, str] | None:
    """The Recordings panel's joint map field: ``"file_a=robot_a, file_b=robot_b"`` (UploadError when malformed)."""
    from app.robots import parse_joint_map

    if not str(text or "").strip():
        return None
    try:
        parsed = parse_joint_map(str(text))
    except ValueError as err:
        raise UploadError(f"joint map: {err}") from None
    if not isinstance(parsed, dict):
        raise UploadError(f"joint map {text!r}: expected 'file_name=robot_joint, ...' pairs (the file's joint "
                          "names on the left, the robot's on the right)")
    return parsed


class JointMapMemory:
    """The last joint map used for an upload, per robot, kept in a JSON file beside the session store.

    Parameters
    ----------
    path : Path
        The JSON file (``{robot name: map text}``); a missing or damaged
        file remembers nothing (and is rewritten on the next :meth:`set`).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def _read(self) -> dict[str, str]:
        import json

        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}

    def get(self, robot: str) -> str:
        """The map text last used for ``robot`` ("" when none)."""
        return self._read().get(robot, "")

    def set(self, robot: str, text: str) -> None:
        """Remember ``text`` for ``robot`` (an empty text forgets it)."""
        import json

        from app.io import atomic_write

        data = self._read()
        if str(text).strip():
            data[robot] = str(text).strip()
        else:
            data.pop(robot, None)
        try:
            atomic_write(self.path, json.dumps(data, indent=1, sort_keys=True) + "\n")
        except OSError:
            pass  # a read-only store folder: the map still works for this upload


def _hint(msg: str, robot: Any) -> str:
    """An upload's joint error, with the dashboard's way out (the joint map) and the robot's joints."""
    if "joint" not in msg or "Joint map" in msg:
        return msg
    return (f"{msg}. Robot {robot.name!r} has the joints {', '.join(robot.joint_names)}: map the file's "
            "names to them in the Joint map field ('file_name=robot_joint, ...'), or start the dashboard "
            "with the robot the data is for (lsdp serve --robot NAME, or --urdf PATH)")


def _map_columns(rec: Any, robot: Any, joint_map: Mapping[str, str], label: str) -> Any:
    """Rename a named file's columns by the joint map; keep only the robot's joints when it names them all."""
    import dataclasses

    names = [joint_map.get(n, n) for n in rec.joint_names]
    notes = list(rec.notes)
    if joint_map:
        unknown = [k for k in joint_map if k not in rec.joint_names]
        if unknown:
            raise UploadError(f"{label}: the joint map names {', '.join(map(repr, unknown))}, not columns of the "
                              f"file ({', '.join(rec.joint_names)})")
    known = set(robot.joint_names) | set(robot.urdf_joint_names) | set(robot.aliases)
    if len(names) > robot.n_joints and sum(n in known for n in names) == robot.n_joints:
        keep = [i for i, n in enumerate(names) if n in known]
        dropped = [rec.joint_names[i] for i in range(len(names)) if i not in keep]
        notes.append(f"dropped joint(s) {', '.join(dropped)}: not joints of robot {robot.name}")
        return dataclasses.replace(rec, q=np.ascontiguousarray(rec.q[:, keep]),
                                   joint_names=tuple(names[i] for i in keep), notes=tuple(notes))
    if len(names) != len(set(names)):
        raise UploadError(f"{label}: the joint map gives two columns the same joint ({names})")
    return dataclasses.replace(rec, joint_names=tuple(names), notes=tuple(notes))


def upload_stem(label: str) -> str:
    """The recording name of an upload: its file name without the extension,
    whole (a ``/`` in it is kept: defect 3 cut ``serve 1/2.txt`` to ``2``)."""
    return re.sub(r"\.[A-Za-z0-9]{1,5}$", "", label) or label


def _check_size(name: str, content: bytes, limit_bytes: int) -> str:
    """The upload's display name (as the browser sent it, control characters
    dropped; never used as a path); UploadError when empty or over the limit."""
    label = "".join(ch for ch in str(name or "") if ch.isprintable()).strip()[:200] or "upload"
    size = len(content)
    if size > limit_bytes:
        raise UploadError(
            f"{label}: {format_size(size)} is larger than the upload limit of {format_size(limit_bytes)}"
        )
    if size == 0:
        raise UploadError(f"{label}: the file is empty")
    return label


def parse_ball_upload(name: str, content: bytes, rec: Any, *, limit_bytes: int) -> tuple[FloatArray, str]:
    """Validate and read an uploaded ball file for recording ``rec``.

    Ball files (``ball_*.txt``) are stamped by the vision system's clock.
    When their times do not overlap the recording's at all (the lab's serve
    dumps restart the robot clock at 0 while the vision clock runs on), they
    are shifted so that the first observation falls on the recording's
    first sample; the returned note says so. Overlapping times are kept.

    Parameters
    ----------
    name : str
        File name as uploaded.
    content : bytes
        Whitespace-separated text, four columns: time [s], x, y, z [m].
    rec : Recording
        The recording the balls are attached to (its ``t`` (N,) in s).
    limit_bytes : int
        Largest accepted upload.

    Returns
    -------
    balls : ndarray, shape (M, 4)
        ``(t [s] on the recording's clock, x, y, z [m])``.
    note : str
        What was done to the times ("" when nothing).

    Raises
    ------
    UploadError
        Naming the file and what is wrong (size, columns, text, NaN, time
        going backwards ...).
    """
    from app.data import formats

    label = _check_size(name, content, limit_bytes)
    try:
        balls = formats.read_balls_bytes(label, bytes(content))
    except ValueError as err:
        raise UploadError(str(err)) from None
    t0, t1 = float(rec.t[0]), float(rec.t[-1])
    b0, b1 = float(balls[0, 0]), float(balls[-1, 0])
    if b1 < t0 or b0 > t1:
        shift = t0 - b0
        balls = balls.copy()
        balls[:, 0] += shift
        note = (f"ball times {b0:g}–{b1:g} s do not overlap the recording's {t0:g}–{t1:g} s: "
                f"shifted by {shift:+g} s to start with it")
        return balls, note
    return balls, ""


def install_upload_guard(target: Any, button: Any, refuse: Any) -> Any:
    """Refuse an over-large upload as soon as it starts.

    ``target`` is whose GUI the button is in: a ``viser.ClientHandle`` (a
    view's tab) or the ``ViserServer`` (server-wide GUI).

    viser buffers an upload whole in memory before ``on_upload`` fires, with
    no size limit. This handler runs after viser's own for the start message
    (it knows the declared size): when ``refuse(client_id, filename, size)``
    returns True it drops viser's buffer for that transfer, so the parts that
    follow are discarded, and acknowledges the transfer so the browser's
    progress spinner ends. The size is checked again on arrival
    (:func:`parse_upload`), so this is an optimisation, never the only check.

    Returns
    -------
    callable or None
        The registered handler (None if viser's internals differ).
    """
    try:
        from viser import _messages

        gui = target.gui
        states = gui._current_file_upload_states
        ws = gui._websock_interface
        uuid = button._impl.uuid
    except AttributeError:
        return None

    def _on_start(client_id: int, message: Any) -> None:
        # Runs on viser's event loop: never let an exception escape into it.
        try:
            if message.source_component_uuid != uuid:
                return
            if not refuse(client_id, message.filename, int(message.size_bytes)):
                return
            states.pop(message.transfer_uuid, None)
            ws.queue_message(
                _messages.FileTransferPartAck(
                    source_component_uuid=uuid, transfer_uuid=message.transfer_uuid,
                    transferred_bytes=int(message.size_bytes), total_bytes=int(message.size_bytes),
                )
            )
        except Exception:  # the size is checked again when the upload completes
            import traceback

            traceback.print_exc()

    ws.register_handler(_messages.FileTransferStartUpload, _on_start)
    return _on_start
