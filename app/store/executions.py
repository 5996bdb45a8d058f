"""Store methods for executions: a run on a robot, stored as a recording linked to its primitive.

The recording holds what the arm did (t, measured q: playable like any
demonstration); the execution row links it to the primitive and keeps the
commanded positions (the ghost), the phase of each sample, the reported
effort and the run's figures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.data.recording import Recording
from app.store.base import StoreBase
from app.store import parse
from app.store.blobs import _dumps, array_to_blob

__all__ = ["ExecutionInfo", "ExecutionsMixin"]


@dataclass(frozen=True)
class ExecutionInfo:
    """One stored execution (arrays included only by :meth:`ExecutionsMixin.get_execution`).

    Attributes
    ----------
    id, recording_id : int
    primitive_id : int or None
        None when the primitive was deleted since.
    method : str
    demo : int
    speed : float
    target : str
        ``"sim"`` or ``udp://HOST:PORT``.
    status, message : str
        done / stopped / lost and what happened.
    metrics : dict
    created : float
        Unix time, s.
    q_cmd : ndarray (N, n) or None
        Commanded positions, rad.
    phase : ndarray (N,) or None
        Index into ``app.execute.plan.PHASES``.
    effort : ndarray (N, n) or None
        N·m as the robot reported it.
    """

    id: int
    recording_id: int
    primitive_id: int | None
    method: str
    demo: int
    speed: float
    target: str
    status: str
    message: str
    metrics: dict[str, Any] = field(default_factory=dict)
    created: float = 0.0
    q_cmd: NDArray[np.float64] | None = None
    phase: NDArray[np.int8] | None = None
    effort: NDArray[np.float64] | None = None


_COLUMNS = "id, recording_id, primitive_id, method, demo, speed, target, status, message, metrics, created"


def _info(row: Any, arrays: Any = None) -> ExecutionInfo:
    """An execution row, each column checked (:mod:`app.store.parse`: a damaged row is a BadField)."""
    q_cmd = phase = effort = None
    if arrays is not None:
        q_cmd, phase = parse.array(arrays[0], "q_cmd"), parse.array(arrays[1], "phase")
        effort = None if arrays[2] is None else parse.array(arrays[2], "effort")
    return ExecutionInfo(parse.whole(row[0], "id"), parse.whole(row[1], "recording_id"),
                         parse.integer(row[2], "primitive_id", nullable=True), parse.words(row[3], "method"),
                         parse.whole(row[4], "demo"), parse.number(row[5], "speed"), parse.words(row[6], "target"),
                         parse.words(row[7], "status"), parse.words(row[8], "message"),
                         parse.json_of(row[9], "metrics", dict), parse.number(row[10], "created"),
                         q_cmd, phase, effort)


class ExecutionsMixin(StoreBase):
    """Executions: add (recording + row in one transaction), get, list."""

    def add_execution(self, rec: Recording, *, primitive_id: int | None, q_cmd: NDArray[np.float64],
                      phase: NDArray[np.int8], speed: float, target: str, status: str, message: str = "",
                      method: str = "", demo: int = 0, effort: NDArray[np.float64] | None = None,
                      metrics: dict[str, Any] | None = None) -> tuple[int, int]:
        """Store what the robot did as a recording and link it to its primitive.

        Parameters
        ----------
        rec : Recording
            t (N,) s and measured q (N, n) rad.
        primitive_id : int or None
        q_cmd : array (N, n)
            Commanded positions, rad.
        phase : array (N,) of int
        speed : float
        target : str
        status, message : str
        method : str
        demo : int
        effort : array (N, n), optional
        metrics : dict, optional

        Returns
        -------
        execution_id, recording_id : int
        """
        q = np.asarray(rec.q, dtype=np.float64)
        qc = np.asarray(q_cmd, dtype=np.float64)
        ph = np.asarray(phase, dtype=np.int8)
        if qc.shape != q.shape or ph.shape != (q.shape[0],):
            raise ValueError(f"execution: q_cmd {qc.shape} and phase {ph.shape} must match the recording's "
                             f"q {q.shape}")
        if effort is not None and np.shape(effort) != q.shape:
            raise ValueError(f"execution: effort {np.shape(effort)} must match q {q.shape}")
        rec_id = self.add_recording(rec)
        try:
            with self._write() as conn:
                cur = conn.execute(
                    "INSERT INTO executions (recording_id, primitive_id, method, demo, speed, target, status, "
                    "message, q_cmd, phase, effort, metrics, created) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
                    (rec_id, None if primitive_id is None else int(primitive_id), str(method), int(demo),
                     float(speed), str(target), str(status), str(message), array_to_blob(qc), array_to_blob(ph),
                     None if effort is None else array_to_blob(np.asarray(effort, dtype=np.float64)),
                     _dumps(metrics or {}), time.time()),
                )
                exec_id = int(cur.lastrowid or 0)
        except BaseException:
            with self._write() as conn:  # no half-stored execution: the recording goes with it
                conn.execute("DELETE FROM recordings WHERE id = ?", (rec_id,))
            raise
        return exec_id, rec_id

    def get_execution(self, exec_id: int) -> ExecutionInfo:
        """Execution ``exec_id`` with its arrays (KeyError when there is none)."""
        with self._read() as conn:
            row = conn.execute(f"SELECT {_COLUMNS}, q_cmd, phase, effort FROM executions WHERE id = ?",
                               (int(exec_id),)).fetchone()
        if row is None:
            raise KeyError(f"no execution with id {exec_id} in {self.path}")
        return self._parse("executions", lambda r: _info(r[:11], r[11:]), row, int(exec_id))

    def execution_for_recording(self, rec_id: int) -> ExecutionInfo | None:
        """The execution whose recording is ``rec_id`` (with arrays), or None for a plain recording."""
        with self._read() as conn:
            row = conn.execute("SELECT id FROM executions WHERE recording_id = ?", (int(rec_id),)).fetchone()
        return None if row is None else self.get_execution(int(row[0]))

    def list_executions(self, primitive_id: int | None = None) -> list[ExecutionInfo]:
        """Executions (no arrays), newest first; only those of ``primitive_id`` when given."""
        where, args = ("WHERE primitive_id = ?", (int(primitive_id),)) if primitive_id is not None else ("", ())
        with self._read() as conn:
            rows = conn.execute(f"SELECT {_COLUMNS} FROM executions {where} ORDER BY id DESC", args).fetchall()
        return list(self._parse_all("executions", _info, rows))
