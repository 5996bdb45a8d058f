"""Several recordings in one upload: a ``.zip`` of recording files and ROS 2 bag folders.

The browser's upload takes one file at a time; a zip of a session's dumps (or
of a folder of bags) brings them all in one go. Every member with a recording
ending (SL ``.txt``/``.dat``/``.log``, ``.csv``, ``.npz``, ``.bag``,
``.mcap``, ``.db3``) is one recording; a folder holding ``metadata.yaml`` is
one ROS 2 bag. Each is read on its own, so one bad file refuses only itself.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path, PurePosixPath

from app.data.formats.bag import BAG_SUFFIXES
from app.data.formats.common import ZIP_ERRORS, RecordingError
from app.data.recording import Recording

__all__ = ["ARCHIVE_SUFFIXES", "MEMBER_SUFFIXES", "is_archive", "read_archive_bytes"]

ARCHIVE_SUFFIXES = (".zip",)
MEMBER_SUFFIXES = (".txt", ".dat", ".log", ".tsv", ".sl", ".csv", ".npz", *BAG_SUFFIXES)
#: most members read from one archive
MAX_MEMBERS = 500


def is_archive(name: str) -> bool:
    """Whether an uploaded file name is an archive of recordings."""
    return Path(name).suffix.lower() in ARCHIVE_SUFFIXES


def read_archive_bytes(name: str, data: bytes, read_file: Callable[[str, bytes], Recording],
                       read_folder: Callable[[Path, str], Recording], *,
                       limit_bytes: int | None = None) -> list[tuple[str, Recording | str]]:
    """Read every recording in a zip archive.

    Parameters
    ----------
    name : str
        The archive's name (in messages).
    data : bytes
        Its content.
    read_file : callable
        ``read_file(label, content)`` reads one member file (e.g. the
        dashboard's upload reader); a ValueError refuses that member.
    read_folder : callable
        ``read_folder(path, label)`` reads a ROS 2 bag folder extracted to
        ``path`` (a temporary folder).
    limit_bytes : int, optional
        Largest total uncompressed size accepted.

    Returns
    -------
    list of (label, Recording or error message)
        In archive order; ``label`` is ``archive.zip/member``.

    Raises
    ------
    RecordingError
        Not a zip archive, no recordings inside, or too large.
    """
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except ZIP_ERRORS as exc:
        raise RecordingError(f"{name}: not a readable zip archive ({exc})") from None
    with zf:
        infos = [i for i in zf.infolist() if not i.is_dir() and not _hidden(i.filename)]
        total = sum(i.file_size for i in infos)
        if limit_bytes is not None and total > limit_bytes:
            raise RecordingError(f"{name}: {total / 1e6:.1f} MB uncompressed, more than the upload limit of "
                                 f"{limit_bytes / 1e6:.0f} MB")
        bag_dirs = sorted({str(PurePosixPath(i.filename).parent) for i in infos
                           if PurePosixPath(i.filename).name == "metadata.yaml"})
        files = [i for i in infos if PurePosixPath(i.filename).suffix.lower() in MEMBER_SUFFIXES
                 and not any(_inside(i.filename, d) for d in bag_dirs)]
        if not files and not bag_dirs:
            raise RecordingError(f"{name}: no recordings inside; expected files ending in "
                                 f"{', '.join(MEMBER_SUFFIXES)} or ROS 2 bag folders")
        if len(files) + len(bag_dirs) > MAX_MEMBERS:
            raise RecordingError(f"{name}: {len(files) + len(bag_dirs)} recordings; at most {MAX_MEMBERS} at once")
        out: list[tuple[str, Recording | str]] = []
        for info in files:
            label = f"{name}/{info.filename}"
            try:
                out.append((label, read_file(label, _member(zf, info, label))))
            except ValueError as exc:
                out.append((label, str(exc)))
        for folder in bag_dirs:
            label = f"{name}/{folder}"
            with tempfile.TemporaryDirectory(prefix="lsdp-zip-") as tmp:
                root = Path(tmp) / PurePosixPath(folder).name
                root.mkdir()
                try:
                    for info in infos:
                        if _inside(info.filename, folder):
                            rel = PurePosixPath(info.filename).relative_to(folder)
                            if ".." in rel.parts:
                                continue
                            target = root / Path(*rel.parts)
                            target.parent.mkdir(parents=True, exist_ok=True)
                            target.write_bytes(_member(zf, info, f"{name}/{info.filename}"))
                    out.append((label, _relabel(read_folder(root, label), label)))
                except ValueError as exc:
                    out.append((label, str(exc).replace(str(root), label)))
        return out


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, label: str) -> bytes:
    """The bytes of one member; a RecordingError naming it when the archive is damaged there."""
    try:
        return zf.read(info)
    except ZIP_ERRORS as exc:
        raise RecordingError(f"{label}: cannot be read from the archive ({exc}); the archive is "
                             "damaged") from None


def _hidden(member: str) -> bool:
    return any(part.startswith((".", "__MACOSX")) for part in PurePosixPath(member).parts)


def _inside(member: str, folder: str) -> bool:
    return folder not in ("", ".") and PurePosixPath(member).is_relative_to(folder)


def _relabel(rec: Recording, label: str) -> Recording:
    from dataclasses import replace

    return replace(rec, source=label, name=PurePosixPath(label).name)
