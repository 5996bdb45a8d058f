"""``lsdp serve --watch DIR``: import every new recording that appears in a folder.

A poll every :data:`POLL_S` seconds looks at the folder's recording files
(SL dumps, CSV, NPZ, ``.bag``/``.mcap``/``.db3`` bags, ROS 2 bag folders). A
file is taken once its size and modification time have not changed between
two polls (a file still being written is left until it stops growing), read
like an upload, and stored; a file that fails to read is reported once and
tried again only when it changes. What was in the folder when watching began
is not imported (it is not new).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.data.formats import read_recording
from app.data.formats.bag import BAG_SUFFIXES, is_bag

if TYPE_CHECKING:
    from app.store.store import Store

__all__ = ["FolderWatcher", "POLL_S", "RECORDING_SUFFIXES"]

log = logging.getLogger(__name__)

#: seconds between two looks at the folder
POLL_S = 1.0
#: file name endings taken as recordings
RECORDING_SUFFIXES = (".txt", ".dat", ".log", ".csv", ".npz", *BAG_SUFFIXES)


def _signature(p: Path) -> tuple[int, int] | None:
    """(total size, latest mtime ns) of a file or a bag folder; None when it vanished."""
    try:
        if p.is_dir():
            files = [f for f in p.iterdir() if f.is_file()]
            stats = [f.stat() for f in files]
            return sum(s.st_size for s in stats), max((s.st_mtime_ns for s in stats), default=0)
        st = p.stat()
        return st.st_size, st.st_mtime_ns
    except OSError:
        return None


class FolderWatcher:
    """Polls ``folder`` and stores each new recording (a daemon thread).

    Parameters
    ----------
    folder : str or Path
    store : Store
    read_options : dict, optional
        Keyword arguments of :func:`~app.data.formats.read_recording`
        (``rate``, ``n_joints``, ``joint_names`` for bags, ``topic``, ...).
    robot_joints : tuple of str, optional
        The robot's joints: a bag's joints are matched to them by name, other
        files must have as many columns.
    on_import : callable, optional
        ``on_import(path, rec_id_or_None, error_or_None)`` after each attempt
        (the dashboard notifies with it).
    """

    def __init__(self, folder: str | Path, store: Store, *, read_options: dict[str, Any] | None = None,
                 robot_joints: tuple[str, ...] | None = None, on_import: Callable[[Path, int | None, str | None], None] | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise ValueError(f"--watch {folder}: not a folder")
        self.store = store
        self.read_options = dict(read_options or {})
        self.robot_joints = robot_joints
        self.on_import = on_import
        self._seen: dict[Path, tuple[int, int] | None] = {}  # last signature of a pending candidate
        self._done: dict[Path, tuple[int, int] | None] = {p: _signature(p) for p in self._candidates()}
        self.imported: list[tuple[Path, int]] = []
        self.failed: list[tuple[Path, str]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _candidates(self) -> Sequence[Path]:
        try:
            entries = sorted(self.folder.iterdir())
        except OSError:
            return []
        out = []
        for p in entries:
            if p.name.startswith("."):
                continue
            if p.is_dir() and (p / "metadata.yaml").is_file():
                out.append(p)
            elif p.is_file() and p.suffix.lower() in RECORDING_SUFFIXES:
                out.append(p)
        return out

    def poll(self) -> list[int]:
        """One look at the folder; returns the ids of the recordings stored."""
        stored = []
        for p in self._candidates():
            sig = _signature(p)
            if sig is None or self._done.get(p, ()) == sig:
                continue
            if self._seen.get(p) != sig:  # new or still growing: look again next time
                self._seen[p] = sig
                continue
            self._seen.pop(p, None)
            self._done[p] = sig
            rec_id, error = self._import(p)
            if rec_id is not None:
                stored.append(rec_id)
        return stored

    def _import(self, p: Path) -> tuple[int | None, str | None]:
        try:
            options = dict(self.read_options)
            if self.robot_joints is not None:
                if is_bag(p):
                    options["joint_names"] = self.robot_joints
                else:
                    options["n_joints"] = len(self.robot_joints)
            rec = read_recording(p, **options)
            rec_id = self.store.add_recording(rec)
        except (ValueError, OSError) as exc:  # RecordingError, StoreError: reported, never raised
            error = str(exc)
            log.warning("--watch: %s", error)
            self.failed.append((p, error))
            self._report(p, None, error)
            return None, error
        self.imported.append((p, rec_id))
        log.info("--watch: imported %s as recording %d", p, rec_id)
        self._report(p, rec_id, None)
        return rec_id, None

    def _report(self, p: Path, rec_id: int | None, error: str | None) -> None:
        if self.on_import is not None:
            try:
                self.on_import(p, rec_id, error)
            except Exception:  # noqa: BLE001 - a notification must not stop the watcher
                log.exception("--watch: on_import failed")

    def start(self) -> FolderWatcher:
        """Start polling every :data:`POLL_S` s."""
        self._thread = threading.Thread(target=self._loop, name="lsdp-watch", daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self.poll()
            except Exception:  # noqa: BLE001 - keep watching
                log.exception("--watch: poll failed")

    def stop(self) -> None:
        """Stop polling."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
