"""Per-joint plots (the paper's Figure 3): each joint of the selected
demonstration against its primitive, plus the accelerations, with a cursor
at the playback time. uPlot charts; no numerics beyond resampling for
display.

The cursor is drawn as a two-point series at the playback time (uPlot in
viser takes no JavaScript hooks): the x grid gets the cursor time inserted
twice, the cursor series holds the y range there and NaN elsewhere.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DEMO_STROKE = "rgb(235,120,30)"
PRIM_STROKE = "rgb(40,120,255)"
BASIS_STROKE = "rgb(20,160,90)"
SHADE_FILL = "rgba(250,80,80,0.18)"
CURSOR_STROKE = "rgba(90,90,90,0.8)"
ACC_ALL = "‖q̈‖ (all joints)"


def decimate_index(n: int, max_points: int) -> NDArray[np.int64]:
    """Indices of at most ``max_points`` samples spread over ``n`` (ends kept)."""
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))


def _range(*arrays: FloatArray | None) -> tuple[float, float]:
    vals = [a[np.isfinite(a)] for a in arrays if a is not None]
    vals = [v for v in vals if v.size]
    if not vals:
        return (-1.0, 1.0)
    lo = float(min(v.min() for v in vals))
    hi = float(max(v.max() for v in vals))
    pad = 0.06 * (hi - lo) if hi > lo else max(abs(hi), 1e-3) * 0.1
    return (lo - pad, hi + pad)


def with_cursor(
    x: FloatArray, ys: list[FloatArray], time: float, y_range: tuple[float, float]
) -> tuple[FloatArray, ...]:
    """Insert a vertical cursor at ``time`` into aligned uPlot data.

    Parameters
    ----------
    x : ndarray, shape (P,)
        Ascending x values (s).
    ys : list of ndarray, shape (P,)
        The series (NaN where absent).
    time : float
        Cursor position (s); clamped to ``x``.
    y_range : (float, float)
        Bottom and top of the cursor line.

    Returns
    -------
    tuple of ndarray, each shape (P + 2,)
        ``(x, *ys, cursor)``.
    """
    tc = float(np.clip(time, x[0], x[-1]))
    k = int(np.searchsorted(x, tc))
    x2 = np.insert(x, k, [tc, tc])
    out = [x2]
    for y in ys:
        v = float(np.interp(tc, x, y)) if np.isfinite(y).all() else np.nan
        out.append(np.insert(y, k, [v, v]))
    cursor = np.full(x2.shape, np.nan)
    cursor[k], cursor[k + 1] = y_range
    out.append(cursor)
    return tuple(out)


class JointPlots:
    """q1…qn of the demonstration vs the primitive, plus accelerations.

    Parameters
    ----------
    gui : viser GUI API (``server.gui``), inside the container to fill.
    joint_names : sequence of str
        Joint names in column order (titles show ``q1 name`` …).
    max_points : int
        Samples per curve sent to the browser for a short clip; long clips
        (a whole recording) get up to ``long_points`` (25 per second) so the
        movements stay visible, and a slower cursor (:attr:`cursor_period`).
    """

    def __init__(
        self, gui: Any, joint_names: tuple[str, ...], *, max_points: int = 250, long_points: int = 1200
    ) -> None:
        self.gui = gui
        self.joint_names = tuple(joint_names)
        self.n = len(self.joint_names)
        self.max_points = int(max_points)
        self.long_points = int(long_points)
        self.cursor_period = 0.1
        self._x = np.array([0.0, 1.0])
        self._demo = np.full((self.n, 2), np.nan)
        self._prim = np.full((self.n, 2), np.nan)
        self._basis = np.full((self.n, 2), np.nan)
        self._acc_demo = np.full((self.n, 2), np.nan)
        self._acc_prim = np.full((self.n, 2), np.nan)
        self._ranges = [(-1.0, 1.0)] * (self.n + 1)
        self._acc = (self._acc_demo[0], self._acc_prim[0])  # what the last plot shows (_acc_series)
        self._shading: dict[str, list[tuple[float, float]]] = {}
        self._shade = np.full(2, np.nan)  # y marker where a shaded stretch is, NaN elsewhere
        self._shade_color = SHADE_FILL
        self._time = 0.0
        self._lock = threading.RLock()  # set_curves (GUI thread) vs set_cursor (player)
        self.acc_choice = gui.add_dropdown(
            "Acceleration of", (ACC_ALL, *[f"q{i + 1}" for i in range(self.n)]),
            initial_value=ACC_ALL,
            hint="Which joint's acceleration the last plot shows",
        )
        self.acc_choice.on_update(lambda _e: self._push(ranges=True))
        self.joint_plots = []
        for i, name in enumerate(self.joint_names):
            self.joint_plots.append(
                gui.add_uplot(
                    data=self._data(i),
                    series=self._series(("demonstration", "primitive", "basis", "shaded")),
                    title=f"q{i + 1}  {name} [rad]",
                    scales={"x": {"time": False}, "y": {"range": self._ranges[i]}},
                    legend={"show": i == 0},
                    height=118 if i else 140,
                )
            )
        self.acc_plot = gui.add_uplot(
            data=self._acc_data(),
            series=self._series(("demonstration", "primitive")),
            title="acceleration [rad/s²]",
            scales={"x": {"time": False}, "y": {"range": self._ranges[-1]}},
            legend={"show": True},
            height=150,
        )

    @staticmethod
    def _series(labels: tuple[str, ...]) -> tuple[dict, ...]:
        style = {
            "demonstration": {"stroke": DEMO_STROKE, "width": 1.6},
            "primitive": {"stroke": PRIM_STROKE, "width": 1.6, "dash": (6.0, 3.0)},
            "basis": {"stroke": BASIS_STROKE, "width": 1.2, "dash": (2.0, 3.0)},
            "shaded": {"stroke": "rgba(0,0,0,0)", "width": 0.0, "fill": SHADE_FILL},
        }
        out: list[dict] = [{"label": "t [s]"}]
        for lab in labels:
            out.append({"label": lab, "points": {"show": False}, "spanGaps": False, **style[lab]})
        out.append({"label": "cursor", "stroke": CURSOR_STROKE, "width": 1.0,
                    "points": {"show": False}})
        return tuple(out)

    # --- data ---------------------------------------------------------------
    def set_curves(
        self,
        t: FloatArray,
        q_demo: FloatArray,
        q_prim: FloatArray | None = None,
        acc_demo: FloatArray | None = None,
        acc_prim: FloatArray | None = None,
    ) -> None:
        """Replace the curves.

        Parameters
        ----------
        t : ndarray, shape (M,)
            Times (s), ascending.
        q_demo, q_prim : ndarray, shape (M, n)
            Joint angles (rad) of demonstration and primitive (None: absent).
        acc_demo, acc_prim : ndarray, shape (M, n)
            Joint accelerations (rad/s²).
        """
        t = np.asarray(t, dtype=np.float64)
        if t.size < 2:
            t = np.array([0.0, 1e-3])
            q_demo = np.repeat(np.asarray(q_demo, float)[:1], 2, axis=0)
            q_prim = acc_demo = acc_prim = None
        duration = float(t[-1] - t[0])
        n_points = int(np.clip(25.0 * duration, self.max_points, max(self.long_points, self.max_points)))
        idx = decimate_index(t.size, n_points)
        # keep the cursor's traffic near 8 plots x 250 points x 10 Hz
        self.cursor_period = float(np.clip(0.1 * idx.size / self.max_points, 0.1, 0.5))
        with self._lock:
            self._set_curves_locked(t, idx, q_demo, q_prim, acc_demo, acc_prim)

    def _set_curves_locked(self, t, idx, q_demo, q_prim, acc_demo, acc_prim) -> None:  # noqa: ANN001
        self._x = t[idx]

        def pick(a: FloatArray | None) -> FloatArray:
            if a is None:
                return np.full((self.n, idx.size), np.nan)
            return np.asarray(a, dtype=np.float64)[idx].T.copy()

        self._demo = pick(q_demo)
        self._prim = pick(q_prim)
        self._acc_demo = pick(acc_demo)
        self._acc_prim = pick(acc_prim)
        self._basis = np.full((self.n, idx.size), np.nan)
        self._shade = self._shade_mask()
        self._push(ranges=True)

    def set_basis(self, curves: list[tuple[FloatArray, FloatArray]] | None) -> None:
        """Draw basis functions on the joint plots.

        Parameters
        ----------
        curves : list of (t (K,), y (K,)) or None
            One curve for all joint plots, or one per joint (in joint order);
            ``y`` in the joint's units (rad). None or [] clears them.
        """
        basis = np.full((self.n, self._x.size), np.nan)
        if curves:
            for i in range(self.n):
                tb, yb = curves[i] if len(curves) == self.n else curves[0]
                tb = np.asarray(tb, float)
                yb = np.asarray(yb, float)
                if tb.size >= 2:
                    inside = (self._x >= tb[0]) & (self._x <= tb[-1])
                    basis[i, inside] = np.interp(self._x[inside], tb, yb)
        with self._lock:
            if basis.shape[1] == self._x.size:
                self._basis = basis
            self._push(ranges=True)

    def set_shading(self, key: str, spans: list[tuple[float, float]] | None, *, color: str = SHADE_FILL) -> None:
        """Shade time stretches (s) of every joint plot; ``key`` replaces its own
        earlier stretches (None or [] removes them). All keys share one band colour
        (the last given)."""
        with self._lock:
            if spans:
                self._shading[str(key)] = [(float(a), float(b)) for a, b in spans]
                self._shade_color = str(color)
            else:
                self._shading.pop(str(key), None)
            self._shade = self._shade_mask()
            self._push(ranges=True)

    def shaded_spans(self) -> list[tuple[float, float]]:
        """All shaded stretches (s), of every key."""
        with self._lock:
            return [s for spans in self._shading.values() for s in spans]

    def _shade_mask(self) -> FloatArray:
        """1.0 on the x samples inside a shaded stretch, NaN elsewhere."""
        mask = np.zeros(self._x.shape, dtype=bool)
        for spans in self._shading.values():
            for a, b in spans:
                mask |= (self._x >= min(a, b)) & (self._x <= max(a, b))
        return np.where(mask, 1.0, np.nan)

    def set_cursor(self, time: float) -> None:
        """Move the cursor to ``time`` seconds."""
        with self._lock:
            self._time = float(time)
            self._push(ranges=False)

    # --- sending ------------------------------------------------------------
    def _acc_series(self) -> tuple[FloatArray, FloatArray]:
        choice = self.acc_choice.value
        if choice == ACC_ALL or choice not in self.acc_choice.options:  # (a forged value: all)
            def norm(a: FloatArray) -> FloatArray:
                return np.sqrt(np.sum(a * a, axis=0))
            return norm(self._acc_demo), norm(self._acc_prim)
        i = int(choice[1:]) - 1
        return self._acc_demo[i], self._acc_prim[i]

    def _data(self, i: int) -> tuple[FloatArray, ...]:
        top = self._ranges[i][1]
        ys = [self._demo[i], self._prim[i], self._basis[i], self._shade * top]
        return with_cursor(self._x, ys, self._time, self._ranges[i])

    def _acc_data(self) -> tuple[FloatArray, ...]:
        return with_cursor(self._x, list(self._acc), self._time, self._ranges[-1])

    def _push(self, *, ranges: bool) -> None:
        with self._lock:
            self._push_locked(ranges=ranges)

    def _push_locked(self, *, ranges: bool) -> None:
        """Send the plots; ``ranges``: the curves or the acceleration choice
        changed (a cursor move reuses the last ranges and acceleration series)."""
        if ranges:
            self._acc = self._acc_series()
            self._ranges = [
                _range(self._demo[i], self._prim[i], self._basis[i]) for i in range(self.n)
            ] + [_range(*self._acc)]
            for i, plot in enumerate(self.joint_plots):
                plot.scales = {"x": {"time": False}, "y": {"range": self._ranges[i]}}
            self.acc_plot.scales = {"x": {"time": False}, "y": {"range": self._ranges[-1]}}
        for i, plot in enumerate(self.joint_plots):
            plot.data = self._data(i)
        self.acc_plot.data = self._acc_data()
