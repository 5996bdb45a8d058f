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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from app.data.recording import Recording

__all__ = ["RecordWriter", "record_header", "ExecutionRecord", "execution_record"]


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


@dataclass(frozen=True)
class ExecutionRecord:
    """An execution ready for the store: what the arm did on a uniform grid.

    Attributes
    ----------
    recording : Recording
        t (N,) s on a uniform 1 / rate grid from the first measured sample, measured q (N, n) rad.
    q_cmd : (N, n) rad
    phase : (N,) int8
    effort : (N, n) N·m or None (the robot reported none)
    metrics : dict
        Over the primitive phase (the whole run when it never got there):
        ``rms``, ``max`` rad, ``effort_ratio``, ``skipped_ticks``, ``refused_states``.
    """

    recording: Recording
    q_cmd: NDArray[np.float64]
    phase: NDArray[np.int8]
    effort: NDArray[np.float64] | None
    metrics: dict


def execution_record(res: Any, joint_names: Sequence[str], effort_limits: NDArray[np.float64], *, name: str,
                     source: str, rate_hz: float = 500.0) -> ExecutionRecord | None:
    """A :class:`~app.execute.stream.RunResult` as a recording (None when nothing was measured).

    Rows before the first state are left out; ticks the loop skipped are
    filled by linear interpolation (phases: the nearest earlier row), so the
    recording is uniform like any other.
    """
    from app.execute.metrics import tracking_metrics

    ok = np.isfinite(res.q).all(axis=1)
    if ok.sum() < 2:
        return None
    t0 = res.t[ok]
    grid = t0[0] + np.arange(int(round((t0[-1] - t0[0]) * rate_hz)) + 1) / rate_hz
    idx = np.clip(np.searchsorted(t0, grid, side="right") - 1, 0, t0.size - 1)

    def on_grid(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.column_stack([np.interp(grid, t0, a[:, j]) for j in range(a.shape[1])])

    q, q_cmd = on_grid(res.q[ok]), on_grid(res.q_cmd[ok])
    phase = res.phase[ok][idx].astype(np.int8)
    eff_rows = res.effort[ok]
    effort = on_grid(eff_rows) if np.isfinite(eff_rows).all() else None
    sel = phase == 1 if (phase == 1).any() else np.ones(phase.size, dtype=bool)
    m = tracking_metrics(q_cmd[sel], q[sel], None if effort is None else effort[sel], effort_limits)
    metrics = {"rms": m.rms_all, "max": m.max_all, "effort_ratio": m.effort_ratio,
               "skipped_ticks": int(res.skipped_ticks), "refused_states": dict(res.refused)}
    rec = Recording(t=grid - grid[0], q=q, joint_names=tuple(joint_names), sample_rate=rate_hz, source=source,
                    name=name, notes=(f"{res.status}: {res.message}",))
    return ExecutionRecord(rec, q_cmd, phase, effort, metrics)
