"""Building what a view plays: joint orders, display accelerations, which
column of a cLSDP primitive a demonstration is, and a primitive evaluated on
a demonstration's times. No GUI here."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from app.ui.common.state import FloatArray


def to_robot_order(q: np.ndarray, names: Sequence[str], robot: Any, source: str) -> np.ndarray:
    """Columns of ``q`` reordered to the robot's joint order (names or position)."""
    try:
        order = robot.column_order(tuple(names), source)
    except ValueError:
        robot.check_joint_count(q.shape[1], source)
        return np.asarray(q, dtype=np.float64)
    return np.asarray(q, dtype=np.float64)[:, order]


def display_acceleration(t: np.ndarray, q: np.ndarray, smooth: float = 0.05) -> np.ndarray | None:
    """Joint accelerations of a recorded movement, for the plots only.

    Second derivative by a quadratic Savitzky-Golay filter over ``smooth``
    seconds (raw second differences of 500 Hz encoder data are mostly
    quantisation noise); plain differences for short clips.

    Parameters
    ----------
    t : ndarray, shape (M,)
        Uniform times (s).
    q : ndarray, shape (M, n)
        Joint angles (rad).

    Returns
    -------
    ndarray, shape (M, n), or None for fewer than 3 samples
        rad/s².
    """
    if t.size < 3:
        return None
    dt = float(t[1] - t[0])
    window = int(round(smooth / dt)) | 1
    if window >= 5 and t.size >= window:
        from scipy.signal import savgol_filter

        return savgol_filter(q, window, 2, deriv=2, delta=dt, axis=0, mode="interp")
    return np.gradient(np.gradient(q, t, axis=0), t, axis=0)


def demo_column(primitive: Any, run_demo_ids: Sequence[int] | None, demo_id: int | None, demo: Any) -> int:
    """Which demonstration column of a (cLSDP) primitive is demonstration ``demo_id``.

    By the run's demonstration ids when known, else by the provenance
    (recording id, start, stop) stored in the primitive; 0 otherwise.
    """
    if getattr(primitive, "coupling", "joint") != "demo" or primitive.n_demos <= 1:
        return 0
    if run_demo_ids is not None and demo_id is not None and demo_id in run_demo_ids:
        return list(run_demo_ids).index(demo_id)
    if demo is not None:
        for j, prov in enumerate(getattr(primitive, "demonstrations", []) or []):
            if (prov.get("recording_id"), prov.get("start"), prov.get("stop")) == (
                demo.recording_id, demo.start, demo.stop
            ):
                return j
    return 0


def evaluate_on(primitive: Any, t: FloatArray, column: int, robot: Any) -> tuple[FloatArray, FloatArray]:
    """Joint angles (M, n) rad and accelerations (M, n) rad/s² of ``primitive``
    on the clip times ``t`` (s, from 0), its phase stretched over the clip,
    in the robot's joint order."""
    span = t[-1] - t[0]
    tp = primitive.t_start + (t - t[0]) * ((primitive.t_end - primitive.t_start) / span if span > 0 else 1.0)
    q = to_robot_order(primitive.evaluate(tp, 0, demo=column), primitive.joint_names, robot, "primitive")
    acc = to_robot_order(primitive.evaluate(tp, 2, demo=column), primitive.joint_names, robot, "primitive")
    return q, acc


def balls_in_window(rec: Any, start: int, stop: int) -> FloatArray | None:
    """Ball observations of ``rec`` inside samples ``[start, stop)``, times from the window's start."""
    if rec.balls is None or not len(rec.balls):
        return None
    t0, t1 = rec.t[start], rec.t[min(stop, rec.n_samples) - 1]
    b = np.asarray(rec.balls, dtype=np.float64)
    b = b[(b[:, 0] >= t0) & (b[:, 0] <= t1)].copy()
    b[:, 0] -= t0
    return b if len(b) else None
