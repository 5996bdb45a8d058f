"""app.io: atomic writes (temp file, fsync, rename; the path in every error) and
regular-file-only reads (a FIFO never blocks)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from app.io import FileError, atomic_write, atomic_writer, check_output, read_regular, read_regular_text


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.startswith(".lsdp-tmp-"))


def test_atomic_write_creates_and_replaces_keeping_the_mode(tmp_path: Path) -> None:
    target = tmp_path / "model.json"
    assert atomic_write(target, "first\n") == target
    assert target.read_text() == "first\n"
    target.chmod(0o600)
    atomic_write(target, b"second")
    assert target.read_bytes() == b"second"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    assert _leftovers(tmp_path) == []


def test_an_error_inside_the_block_keeps_the_previous_file(tmp_path: Path) -> None:
    target = tmp_path / "data.npz"
    target.write_bytes(b"old content")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_writer(target) as fh:
            fh.write(b"partial")
            raise RuntimeError("boom")
    assert target.read_bytes() == b"old content"
    assert _leftovers(tmp_path) == []


def test_a_file_size_limit_leaves_the_previous_file_and_names_it(tmp_path: Path) -> None:
    target = tmp_path / "model.json"
    target.write_text("the previous model\n")
    code = (
        "import resource, sys\n"
        "from app.io import atomic_write, FileError\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
        "try:\n"
        f"    atomic_write({str(target)!r}, 'x' * 100000)\n"
        "except FileError as exc:\n"
        "    print(exc); sys.exit(3)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 3, proc.stderr
    assert str(target) in proc.stdout and "File too large" in proc.stdout
    assert "previous file is unchanged" in proc.stdout
    assert target.read_text() == "the previous model\n"
    assert _leftovers(tmp_path) == []


def test_devices_and_fifos_are_never_written_over(tmp_path: Path) -> None:
    with pytest.raises(FileError, match="/dev/full: is a character device"):
        atomic_write("/dev/full", b"x")
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(FileError, match="FIFO"):
        atomic_write(fifo, b"x")
    with pytest.raises(FileError, match="is a directory"):
        atomic_write(tmp_path, b"x")
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_writing_into_a_read_only_directory_names_the_path(tmp_path: Path, read_only_dir: Path) -> None:
    ro = read_only_dir
    with pytest.raises(FileError, match=rf"{ro}/out.json: cannot write"):
        atomic_write(ro / "out.json", b"{}")


def test_check_output_finds_unusable_outputs_before_any_work(tmp_path: Path, read_only_dir: Path) -> None:
    assert check_output(tmp_path / "new.json") == tmp_path / "new.json"
    with pytest.raises(FileError, match="does not exist"):
        check_output(tmp_path / "missing" / "x.json")
    (tmp_path / "file").write_text("")
    with pytest.raises(FileError, match="is not a directory"):
        check_output(tmp_path / "file" / "x.json")
    with pytest.raises(FileError, match="is a directory"):
        check_output(tmp_path)
    with pytest.raises(FileError, match="exists; not overwritten .*--force"):
        check_output(tmp_path / "file", overwrite=False)
    with pytest.raises(FileError, match="character device"):
        check_output("/dev/full")
    ro = read_only_dir
    with pytest.raises(FileError, match=rf"{ro}/x.json: cannot write the output in {ro}"):
        check_output(ro / "x.json")
    assert _leftovers(tmp_path) == []


def test_a_fifo_is_refused_at_once_instead_of_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "stream.txt"
    os.mkfifo(fifo)
    result: list[BaseException | bytes] = []

    def read() -> None:
        try:
            result.append(read_regular(fifo, what="a recording"))
        except BaseException as exc:  # noqa: BLE001 - handed to the test thread
            result.append(exc)

    worker = threading.Thread(target=read, daemon=True)
    worker.start()
    worker.join(timeout=30)
    assert not worker.is_alive(), "read_regular blocked on a FIFO"
    (exc,) = result
    assert isinstance(exc, FileError)
    assert str(exc) == f"{fifo}: is a FIFO (named pipe), not a regular file; expected a recording"


def test_a_stream_is_read_only_when_asked_for(tmp_path: Path) -> None:
    fifo = tmp_path / "stream"
    os.mkfifo(fifo)

    def feed() -> None:
        with open(fifo, "wb") as fh:
            fh.write(b"1 2 3\n")

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    assert read_regular(fifo, allow_stream=True) == b"1 2 3\n"
    writer.join(timeout=30)


def test_read_errors_name_the_path(tmp_path: Path) -> None:
    with pytest.raises(FileError, match=r"nope.csv: no such file; expected a recording"):
        read_regular(tmp_path / "nope.csv", what="a recording")
    with pytest.raises(FileError, match="is a directory"):
        read_regular(tmp_path)
    with pytest.raises(FileError, match="/dev/zero: is a character device"):
        read_regular("/dev/zero")
    big = tmp_path / "big.bin"
    big.write_bytes(b"x" * 5000)
    with pytest.raises(FileError, match="larger than the 0.0 MB limit"):
        read_regular(big, max_bytes=4000)
    assert read_regular(big, max_bytes=5000) == b"x" * 5000
    (tmp_path / "latin.txt").write_bytes(b"caf\xe9")
    with pytest.raises(FileError, match=r"latin.txt: not a text file \(not utf-8 at byte 3\)"):
        read_regular_text(tmp_path / "latin.txt")
    assert isinstance(FileError("x", "y"), OSError)
