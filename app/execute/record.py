"""The CSV record of an execution: one row per command, written as it streams.

Header ``t,phase,<joint>_cmd…,<joint>…`` (robot joint names; ``phase`` ∈
approach, primitive, hold, stop; the ``<joint>`` columns are the measured
state received up to that tick, empty before the first). The rows go to a
temporary file beside the target, which replaces it when the run ends (done,
stopped or lost), so a refused run never touches a file the user had.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

__all__ = ["RecordWriter", "record_header"]


def record_header(names: Sequence[str]) -> str:
    """The CSV header line (without newline)."""
    return ",".join(["t", "phase", *(f"{n}_cmd" for n in names), *names])


class RecordWriter:
    """Writes record rows to ``path`` (via a temporary file beside it).

    Raises
    ------
    OSError
        When the directory cannot take the file (checked at construction,
        before any motion), or ``path`` is a directory.
    """

    FLUSH_EVERY = 250

    def __init__(self, path: Path, names: Sequence[str]) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise IsADirectoryError(21, "is a directory", str(self.path))
        parent = self.path.parent if str(self.path.parent) else Path(".")
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".part", dir=parent)
        self._tmp = Path(tmp)
        self._f: TextIO | None = os.fdopen(fd, "w", encoding="utf-8", newline="")
        self._f.write(record_header(names) + "\n")
        self._n = 0

    def row(self, t: float, phase: str, q_cmd: NDArray[np.float64], q: NDArray[np.float64]) -> None:
        """One row: time s, phase, commanded and measured positions rad (NaN → empty)."""
        if self._f is None:
            return
        meas = ",".join("" if not np.isfinite(x) else repr(float(x)) for x in q)
        self._f.write(f"{t:.6f},{phase}," + ",".join(repr(float(x)) for x in q_cmd) + "," + meas + "\n")
        self._n += 1
        if self._n % self.FLUSH_EVERY == 0:
            self._f.flush()

    def close(self) -> None:
        """Finish: the record replaces ``path``."""
        if self._f is None:
            return
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        self._f = None
        os.replace(self._tmp, self.path)

    def discard(self) -> None:
        """Drop the temporary file (a run refused before motion)."""
        if self._f is not None:
            self._f.close()
            self._f = None
        self._tmp.unlink(missing_ok=True)
