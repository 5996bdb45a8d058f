"""The Execute tab's live plots: commanded vs measured for one joint, and the tracking error."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["TrackingPlots", "MAX_POINTS"]

#: samples per curve sent to the browser
MAX_POINTS = 400


def _decimate(n: int) -> np.ndarray:
    step = max(1, int(np.ceil(n / MAX_POINTS)))
    return np.arange(0, n, step)


class TrackingPlots:
    """Two uPlot charts: q_cmd and q of the chosen joint (rad), and max_j |q − q_cmd| (mrad)."""

    def __init__(self, gui: Any, joint_names: tuple[str, ...]) -> None:
        self.joint_names = tuple(joint_names)
        self.joint = gui.add_dropdown("Plot joint", self.joint_names, initial_value=self.joint_names[0],
                                      hint="The joint whose commanded and measured position the plot shows")
        empty = (np.array([0.0, 1.0]), np.full(2, np.nan), np.full(2, np.nan))
        self.tracking = gui.add_uplot(
            data=empty, title="commanded vs measured [rad]",
            series=({"label": "t [s]"}, {"label": "commanded", "stroke": "rgb(40,120,255)", "width": 2},
                    {"label": "measured", "stroke": "rgb(230,80,40)", "width": 1.5}),
            scales={"x": {"time": False}}, legend={"show": True}, height=160)
        self.error = gui.add_uplot(
            data=empty[:2], title="tracking error max |q − q_cmd| [mrad]",
            series=({"label": "t [s]"}, {"label": "error", "stroke": "rgb(200,40,160)", "width": 1.5}),
            scales={"x": {"time": False}}, legend={"show": False}, height=130)
        self.points = 0  # samples shown in the last update (tests)

    def update(self, t: np.ndarray, q_cmd: np.ndarray, q: np.ndarray) -> None:
        """Show rows (t (K,), q_cmd and q (K, n) rad); NaN where nothing was measured yet."""
        if t.size < 2:
            return
        j = self.joint_names.index(self.joint.value) if self.joint.value in self.joint_names else 0
        idx = _decimate(t.size)
        x = np.asarray(t[idx], dtype=np.float64)
        err = np.max(np.abs(q[idx] - q_cmd[idx]), axis=1) * 1e3
        self.tracking.data = (x, np.asarray(q_cmd[idx, j], dtype=np.float64), np.asarray(q[idx, j], dtype=np.float64))
        self.error.data = (x, err)
        self.points = int(x.size)
