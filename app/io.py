"""Files in and out, safely: atomic writes and regular-file-only reads.

Every file lsdp-studio writes (model files, recordings, segmented
demonstrations, exports) goes through :func:`atomic_write` or
:func:`atomic_writer`: the bytes go to a temporary file in the *same*
directory, are flushed and ``fsync``-ed, and only then renamed over the
target (``os.replace``, atomic on POSIX), after which the directory is
``fsync``-ed too. A full disk (``/dev/full``, ENOSPC), a file-size limit
(EFBIG), a crash or Ctrl-C in the middle leaves the previous file as it was
and no temporary file behind.

Every file lsdp-studio reads from a path goes through :func:`read_regular`:
it is opened non-blocking and must be a regular file, so a FIFO, a socket or a
device is a clear error instead of a read that blocks forever (a stream is
read only when the caller asks for one explicitly: ``allow_stream=True``).

:func:`check_output` finds an unusable output path (a missing or read-only
directory, a directory where a file is expected, an existing file that must
not be overwritten) *before* any expensive work.

Every error is a :class:`FileError` (an :class:`OSError`) whose message names
the path and says what went wrong, e.g.
``"out/model.json: cannot write (No space left on device); the previous file is unchanged"``.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

__all__ = [
    "FileError",
    "atomic_write",
    "atomic_writer",
    "check_output",
    "read_regular",
    "read_regular_text",
    "file_kind",
]

_TMP_PREFIX = ".lsdp-tmp-"


class FileError(OSError):
    """An I/O problem with one file; ``str()`` names the path and what happened.

    Attributes
    ----------
    path : str
        The file concerned.
    reason : str
        What went wrong (without the path).
    """

    def __init__(self, path: str | os.PathLike[str], reason: str, errno_: int | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")
        if errno_ is not None:
            self.errno = errno_

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


def _why(exc: OSError) -> str:
    """The human part of an OSError: its strerror (``No space left on device``) or its text."""
    if exc.errno == errno.EFBIG:
        return "File too large (the file-size limit of this process, ulimit -f, was reached)"
    return exc.strerror or str(exc) or type(exc).__name__


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words: "a directory", "a FIFO (named pipe)", …"""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISREG(mode):
        return "a regular file"
    return "not a regular file"


# --------------------------------------------------------------------------- reading


def read_regular(
    path: str | os.PathLike[str],
    *,
    what: str = "a file",
    max_bytes: int | None = None,
    allow_stream: bool = False,
) -> bytes:
    """The whole content of a regular file.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What was expected, for messages (``"a recording (.npz, .csv, .txt)"``).
    max_bytes : int, optional
        Refuse a larger file (before reading it).
    allow_stream : bool
        Also read a FIFO or character device (blocking until it ends); only
        when the user asked for a stream explicitly.

    Raises
    ------
    FileError
        Missing, a directory, a FIFO / socket / device (unless
        ``allow_stream``), larger than ``max_bytes``, or unreadable; the
        message names ``path``.
    """
    p = os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_CLOEXEC", 0)
    if not allow_stream:  # never wait for a FIFO's writer: open at once, then refuse it below
        flags |= getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise FileError(p, f"no such file; expected {what}", errno.ENOENT) from None
    except IsADirectoryError:
        raise FileError(p, f"is a directory, expected {what}", errno.EISDIR) from None
    except OSError as exc:
        raise FileError(p, f"cannot open ({_why(exc)}); expected {what}", exc.errno) from None
    try:
        st = os.fstat(fd)
        streaming = allow_stream and (stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode))
        if stat.S_ISDIR(st.st_mode):
            raise FileError(p, f"is a directory, expected {what}", errno.EISDIR)
        if not stat.S_ISREG(st.st_mode) and not streaming:
            raise FileError(p, f"is {file_kind(st.st_mode)}, not a regular file; expected {what}")
        if max_bytes is not None and stat.S_ISREG(st.st_mode) and st.st_size > max_bytes:
            raise FileError(p, f"{st.st_size / 1e6:.1f} MB is larger than the {max_bytes / 1e6:.1f} MB "
                               f"limit for {what}")
        if not allow_stream:
            os.set_blocking(fd, True)  # a regular file: plain reads
        chunks: list[bytes] = []
        total = 0
        while True:
            block = os.read(fd, 1 << 20)
            if not block:
                break
            total += len(block)
            if max_bytes is not None and total > max_bytes:  # grew while read, or a stream
                raise FileError(p, f"larger than the {max_bytes / 1e6:.1f} MB limit for {what}")
            chunks.append(block)
        return b"".join(chunks)
    except FileError:
        raise
    except OSError as exc:
        raise FileError(p, f"cannot read ({_why(exc)})", exc.errno) from None
    finally:
        os.close(fd)


def read_regular_text(
    path: str | os.PathLike[str], *, what: str = "a text file", max_bytes: int | None = None,
    encoding: str = "utf-8",
) -> str:
    """:func:`read_regular`, decoded; a :class:`FileError` naming the byte that is not ``encoding``."""
    data = read_regular(path, what=what, max_bytes=max_bytes)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise FileError(path, f"not a text file (not {encoding} at byte {exc.start}); expected {what}") from None


# --------------------------------------------------------------------------- writing


def check_output(path: str | os.PathLike[str], *, overwrite: bool = True, what: str = "the output") -> Path:
    """Check before any work that ``path`` can be written; returns it as a Path.

    The directory must exist, be a directory, and accept a new file (probed
    by creating and removing a temporary file there, which also catches
    read-only file systems and quotas that permission bits do not show);
    ``path`` itself must not be a directory (or a FIFO / device); with
    ``overwrite=False`` it must not exist.

    Raises
    ------
    FileError
        Naming the path and what is wrong.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    try:
        st = p.stat()
    except (FileNotFoundError, NotADirectoryError):
        st = None  # the directory checks below say why
    except OSError as exc:
        raise FileError(p, f"cannot use as {what} ({_why(exc)})", exc.errno) from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise FileError(p, f"is a directory; expected a file name for {what}", errno.EISDIR)
        if not stat.S_ISREG(st.st_mode):
            raise FileError(p, f"is {file_kind(st.st_mode)}; expected a regular file for {what}")
        if not overwrite:
            raise FileError(p, "exists; not overwritten (use --force to replace it)", errno.EEXIST)
    if not parent.exists():
        raise FileError(p, f"cannot write {what}: the directory {parent} does not exist", errno.ENOENT)
    if not parent.is_dir():
        raise FileError(p, f"cannot write {what}: {parent} is not a directory", errno.ENOTDIR)
    try:
        fd, probe = tempfile.mkstemp(prefix=_TMP_PREFIX, dir=parent)
    except OSError as exc:
        raise FileError(p, f"cannot write {what} in {parent} ({_why(exc)})", exc.errno) from None
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:  # pragma: no cover - removed meanwhile
        pass
    return p


@contextmanager
def atomic_writer(path: str | os.PathLike[str], mode: str = "wb", *, encoding: str | None = None,
                  newline: str | None = None) -> Iterator[IO[Any]]:
    """A file object whose content replaces ``path`` atomically when the block ends without error.

    Parameters
    ----------
    path : path-like
        The target file.
    mode : {"wb", "w"}
        Binary or text.
    encoding, newline : str, optional
        For text mode (``encoding`` defaults to UTF-8).

    Raises
    ------
    FileError
        When the temporary file cannot be created, written, synced or
        renamed (full disk, file-size limit, read-only directory, ...); the
        message names ``path``; the previous file is unchanged and the
        temporary file removed. An exception raised inside the block also
        leaves the previous file unchanged (and propagates as it is).
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode: expected 'wb' or 'w', got {mode!r}")
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    try:
        st = p.stat()
    except OSError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):  # never rename over a device or a FIFO
        raise FileError(p, f"is {file_kind(st.st_mode)}; expected a regular file to write", errno.EISDIR
                        if stat.S_ISDIR(st.st_mode) else None)
    try:
        fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=p.suffix, dir=parent)
    except OSError as exc:
        raise FileError(p, f"cannot write in {parent} ({_why(exc)})", exc.errno) from None
    done = False
    try:
        try:
            if mode == "wb":
                fh: IO[Any] = os.fdopen(fd, "wb")
            else:
                fh = os.fdopen(fd, "w", encoding=encoding or "utf-8", newline=newline)
        except BaseException:
            os.close(fd)
            raise
        try:
            with fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
        except FileError:
            raise
        except OSError as exc:  # ENOSPC, EFBIG, EIO, ... also when raised by close()
            raise FileError(p, f"cannot write ({_why(exc)}); the previous file is unchanged",
                            exc.errno) from None
        _keep_mode(p, tmp)
        try:
            os.replace(tmp, p)
        except OSError as exc:
            raise FileError(p, f"cannot replace the file ({_why(exc)}); the previous file is unchanged",
                            exc.errno) from None
        done = True
        _fsync_dir(parent)
    finally:
        if not done:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def atomic_write(path: str | os.PathLike[str], data: bytes | str, *, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text in ``encoding``) to ``path`` atomically; returns the path.

    See :func:`atomic_writer` for the guarantees and errors.
    """
    payload = data.encode(encoding) if isinstance(data, str) else bytes(data)
    with atomic_writer(path, "wb") as fh:
        fh.write(payload)
    return Path(path)


def _keep_mode(target: Path, tmp: str) -> None:
    """Give the new file the old file's permission bits (or the umask's default for a new file)."""
    try:
        mode = stat.S_IMODE(target.stat().st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    try:
        os.chmod(tmp, mode)
    except OSError:  # pragma: no cover - best effort
        pass


def _fsync_dir(directory: Path) -> None:
    """fsync a directory so that a rename in it survives a crash (best effort)."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - e.g. not permitted
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse
        pass
    finally:
        os.close(fd)
