"""One server per store file: an OS lock on a lock file beside the store.

``lsdp serve`` takes :class:`StoreLock` on ``<store>.lock`` (``fcntl.flock``,
exclusive, non-blocking) before it opens the store and keeps it until it
exits; the operating system drops the lock when the process dies, however it
dies (``kill -9`` included), so a stale lock file never blocks the next start.
The lock file holds the holder's PID, host name, port and start time (JSON),
so a second server refuses with a message naming them::

    session.sqlite: in use by another lsdp server (PID 4711 on host lab-pc, port 8080, since 09:12:03);
    stop it first, or use another --store

The descriptor is not inherited by child processes (Python opens files
non-inheritable), so a worker that outlives its server does not keep the lock.
Without a server, tools that repair a store (``lsdp doctor``) take the same
lock so they never race a running server.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
from pathlib import Path
from typing import Any

from app.store.schema import StoreError

__all__ = ["StoreLock", "StoreLockedError", "lock_path_for", "read_holder"]


class StoreLockedError(StoreError):
    """Another process holds the store's lock; ``holder`` is what it wrote (may be empty)."""

    def __init__(self, message: str, holder: dict[str, Any]) -> None:
        super().__init__(message)
        self.holder = holder


def lock_path_for(store_path: str | os.PathLike[str]) -> Path:
    """The lock file of a store: ``<store file>.lock`` in the same directory."""
    p = Path(store_path).expanduser()
    return p.with_name(p.name + ".lock")


def read_holder(store_path: str | os.PathLike[str]) -> dict[str, Any]:
    """What the last holder wrote into the lock file ({} when none or unreadable)."""
    try:
        text = lock_path_for(store_path).read_text(encoding="utf-8")
        data = json.loads(text) if text.strip() else {}
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _describe(holder: dict[str, Any]) -> str:
    parts = []
    if holder.get("pid") is not None:
        parts.append(f"PID {holder['pid']}")
    if holder.get("host"):
        parts[-1:] = [f"{parts[-1]} on host {holder['host']}"] if parts else [f"host {holder['host']}"]
    if holder.get("port") is not None:
        parts.append(f"port {holder['port']}")
    if holder.get("started"):
        try:
            parts.append("since " + time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(holder["started"]))))
        except (TypeError, ValueError, OverflowError, OSError):
            pass
    return ", ".join(parts) if parts else "holder unknown"


class StoreLock:
    """The exclusive lock of one store file (see the module docstring).

    Parameters
    ----------
    store_path : path-like
        The store file (``<store_path>.lock`` is locked).
    role : str
        What the holder is, written into the lock file (``"lsdp server"``,
        ``"lsdp doctor"``).

    Examples
    --------
    >>> lock = StoreLock("session.sqlite").acquire()       # doctest: +SKIP
    >>> lock.update(port=8080)                             # doctest: +SKIP
    >>> lock.release()                                     # doctest: +SKIP
    """

    def __init__(self, store_path: str | os.PathLike[str], *, role: str = "lsdp server") -> None:
        self.store_path = Path(store_path).expanduser()
        self.path = lock_path_for(self.store_path)
        self.role = role
        self._fd: int | None = None
        self._info: dict[str, Any] = {}

    @property
    def held(self) -> bool:
        """True while this object holds the lock."""
        return self._fd is not None

    def acquire(self, *, port: int | None = None) -> StoreLock:
        """Take the lock or raise :class:`StoreLockedError` naming the holder; returns self.

        Raises
        ------
        StoreLockedError
            Another process holds it (the message names its PID, host, port).
        StoreError
            The lock file cannot be created (the directory is read-only, ...).
        """
        if self._fd is not None:
            return self
        try:
            self.store_path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            raise StoreError(f"{self.store_path}: cannot create the lock file {self.path} "
                             f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StoreError(f"{self.store_path}: cannot lock {self.path} ({exc.strerror or exc})") from None
            holder = read_holder(self.store_path)
            what = holder.get("role") or "lsdp process"
            raise StoreLockedError(
                f"{self.store_path}: in use by another {what} ({_describe(holder)}); stop it first, "
                "or use another --store", holder) from None
        self._fd = fd
        self._info = {"pid": os.getpid(), "host": socket.gethostname(), "port": port, "started": time.time(),
                      "role": self.role, "store": str(self.store_path)}
        self._write_info()
        return self

    def update(self, **fields: Any) -> None:
        """Add fields (``port=...``, ``url=...``) to what the lock file says about the holder."""
        if self._fd is None:
            raise StoreError(f"{self.store_path}: the lock is not held")
        self._info.update(fields)
        self._write_info()

    def _write_info(self) -> None:
        assert self._fd is not None
        data = (json.dumps(self._info) + "\n").encode("utf-8")
        try:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, data, 0)
        except OSError:  # the lock still holds; only the description is missing
            pass

    def release(self) -> None:
        """Drop the lock (idempotent). The lock file stays (removing it would race a new holder)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            os.ftruncate(fd, 0)
        except OSError:
            pass
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def __enter__(self) -> StoreLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.release()
        except Exception:
            pass
