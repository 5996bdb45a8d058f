"""Per-joint plots (the paper's Figure 3): each joint of the selected
demonstration against up to four primitives (the ghosts, in their colours),
as positions or accelerations, plus an acceleration summary, with a cursor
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
#: Strokes of ghosts 1..4 (same colours as the 3D ghosts, app.ui.common.scene.GHOST_COLORS).
GHOST_STROKES = ("rgb(40,120,255)", "rgb(30,160,70)", "rgb(150,70,200)", "rgb(210,40,90)")
MAX_GHOSTS = 4
#: uPlot axes with room for the y tick labels (defect 9: "-0.125" was cut off).
Y_AXIS_ROOM = ({}, {"size": 58})
#: uPlot padding (top, right, bottom, left) px: room above the plot for half of the
#: highest y tick label, which is centred on the top grid line (defect 9: "10,000" was cut).
PLOT_PADDING = (12, 24, 0, 0)
POSITION = "position [rad]"
ACCELERATION = "acceleration [rad/s²]"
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
    """q1…qn of the demonstration vs up to four primitives, plus accelerations.

    Parameters
    ----------
    gui : viser GUI API (a view's ``gui``), inside the container to fill.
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
        nan = np.full((self.n, 2), np.nan)
        self._demo = nan.copy()
        self._acc_demo = nan.copy()
        #: per ghost slot: (label, position (n, P), acceleration (n, P)); absent slots are NaN
        self._ghost_pos = [nan.copy() for _ in range(MAX_GHOSTS)]
        self._ghost_acc = [nan.copy() for _ in range(MAX_GHOSTS)]
        self.ghost_labels: list[str] = [f"ghost {k + 1}" for k in range(MAX_GHOSTS)]
        self._basis = nan.copy()
        self._ranges = [(-1.0, 1.0)] * (self.n + 1)
        self._acc: list[FloatArray] = [np.full(2, np.nan)] * (1 + MAX_GHOSTS)
        self._shading: dict[str, list[tuple[float, float]]] = {}
        self._shade = np.full(2, np.nan)  # 1 where a shaded stretch is, NaN elsewhere
        self._shade_color = SHADE_FILL
        self._time = 0.0
        self._lock = threading.RLock()  # set_curves (GUI thread) vs set_cursor (player)
        self.quantity = gui.add_dropdown(
            "Joint plots show", (POSITION, ACCELERATION), initial_value=POSITION,
            hint="Positions or accelerations of the demonstration and every ghost, for all joints",
        )
        self.quantity.on_update(lambda _e: self._retitle())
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
                    series=self._series(with_basis=True),
                    title=self._title(i),
                    scales={"x": {"time": False}, "y": {"range": self._ranges[i]}},
                    legend={"show": i == 0},
                    height=118 if i else 140,
                    axes=Y_AXIS_ROOM,
                    padding=PLOT_PADDING,
                )
            )
        self.acc_plot = gui.add_uplot(
            data=self._acc_data(),
            series=self._series(with_basis=False),
            title="acceleration [rad/s²]",
            scales={"x": {"time": False}, "y": {"range": self._ranges[-1]}},
            legend={"show": True},
            height=150,
            axes=Y_AXIS_ROOM,
            padding=PLOT_PADDING,
        )

    def _title(self, i: int) -> str:
        unit = "rad/s²" if self.quantity.value == ACCELERATION else "rad"
        return f"q{i + 1}  {self.joint_names[i]} [{unit}]"

    def _series(self, *, with_basis: bool) -> tuple[dict, ...]:
        out: list[dict] = [{"label": "t [s]"}]
        out.append({"label": "demonstration", "stroke": DEMO_STROKE, "width": 1.6,
                    "points": {"show": False}, "spanGaps": False})
        for k in range(MAX_GHOSTS):
            out.append({"label": self.ghost_labels[k], "stroke": GHOST_STROKES[k], "width": 1.5,
                        "dash": (6.0, 3.0), "points": {"show": False}, "spanGaps": False})
        if with_basis:
            out.append({"label": "basis", "stroke": BASIS_STROKE, "width": 1.2, "dash": (2.0, 3.0),
                        "points": {"show": False}, "spanGaps": False})
            out.append({"label": "shaded", "stroke": "rgba(0,0,0,0)", "width": 0.0,
                        "fill": self._shade_color, "points": {"show": False}, "spanGaps": False})
        out.append({"label": "cursor", "stroke": CURSOR_STROKE, "width": 1.0, "points": {"show": False}})
        return tuple(out)

    def _retitle(self) -> None:
        with self._lock:
            for i, plot in enumerate(self.joint_plots):
                plot.title = self._title(i)
            self._push(ranges=True)

    # --- data ---------------------------------------------------------------
    def set_curves(
        self,
        t: FloatArray,
        q_demo: FloatArray,
        q_prim: FloatArray | None = None,
        acc_demo: FloatArray | None = None,
        acc_prim: FloatArray | None = None,
        *,
        ghosts: list[tuple[str, FloatArray, FloatArray | None]] | None = None,
    ) -> None:
        """Replace the curves.

        Parameters
        ----------
        t : ndarray, shape (M,)
            Times (s), ascending.
        q_demo : ndarray, shape (M, n)
            Joint angles (rad) of the demonstration.
        q_prim, acc_prim : ndarray, shape (M, n), optional
            Ghost 1 (when ``ghosts`` is not given): joint angles (rad) and
            accelerations (rad/s²).
        acc_demo : ndarray, shape (M, n)
            Joint accelerations of the demonstration (rad/s²).
        ghosts : list of (label, q (M, n), acc (M, n) or None), optional
            Up to four ghosts in slot order (their colours are :data:`GHOST_STROKES`).
        """
        t = np.asarray(t, dtype=np.float64)
        if ghosts is None:
            ghosts = [] if q_prim is None else [("primitive", q_prim, acc_prim)]
        ghosts = list(ghosts)[:MAX_GHOSTS]
        if t.size < 2:
            t = np.array([0.0, 1e-3])
            q_demo = np.repeat(np.asarray(q_demo, float)[:1], 2, axis=0)
            acc_demo = None
            ghosts = []
        duration = float(t[-1] - t[0])
        n_points = int(np.clip(25.0 * duration, self.max_points, max(self.long_points, self.max_points)))
        idx = decimate_index(t.size, n_points)
        # keep the cursor's traffic near 8 plots x 250 points x 10 Hz
        self.cursor_period = float(np.clip(0.1 * idx.size / self.max_points, 0.1, 0.5))

        def pick(a: FloatArray | None) -> FloatArray:
            if a is None:
                return np.full((self.n, idx.size), np.nan)
            return np.asarray(a, dtype=np.float64)[idx].T.copy()

        with self._lock:
            self._x = t[idx]
            self._demo = pick(q_demo)
            self._acc_demo = pick(acc_demo)
            labels = []
            for k in range(MAX_GHOSTS):
                if k < len(ghosts):
                    label, q, acc = ghosts[k]
                    labels.append(str(label))
                    self._ghost_pos[k], self._ghost_acc[k] = pick(q), pick(acc)
                else:
                    labels.append(f"ghost {k + 1}")
                    self._ghost_pos[k] = self._ghost_acc[k] = pick(None)
            self._basis = np.full((self.n, idx.size), np.nan)
            self._shade = self._shade_mask()
            if labels != self.ghost_labels:
                self.ghost_labels = labels
                for plot in self.joint_plots:
                    plot.series = self._series(with_basis=True)
                self.acc_plot.series = self._series(with_basis=False)
            self._push(ranges=True)

    @property
    def _prim(self) -> FloatArray:
        """Ghost 1's joint angles (n, P) as plotted."""
        return self._ghost_pos[0]

    def set_basis(self, curves: list[tuple[FloatArray, FloatArray]] | None) -> None:
        """Draw basis functions on the joint plots.

        Parameters
        ----------
        curves : list of (t (K,), y (K,)) or None
            One curve for all joint plots, or one per joint (in joint order);
            ``y`` in the joint's units (rad). None or [] clears them.
        """
        with self._lock:
            basis = np.full((self.n, self._x.size), np.nan)
            if curves:
                for i in range(self.n):
                    tb, yb = curves[i] if len(curves) == self.n else curves[0]
                    tb = np.asarray(tb, float)
                    yb = np.asarray(yb, float)
                    if tb.size >= 2:
                        inside = (self._x >= tb[0]) & (self._x <= tb[-1])
                        basis[i, inside] = np.interp(self._x[inside], tb, yb)
            self._basis = basis
            self._push(ranges=True)

    def set_shading(self, key: str, spans: list[tuple[float, float]] | None, *, color: str = SHADE_FILL) -> None:
        """Shade time stretches (s) of every joint plot; ``key`` replaces its own
        earlier stretches (None or [] removes them). All keys share one band colour
        (the last given)."""
        with self._lock:
            if spans:
                self._shading[str(key)] = [(float(a), float(b)) for a, b in spans]
                if color != self._shade_color:
                    self._shade_color = str(color)
                    for plot in self.joint_plots:
                        plot.series = self._series(with_basis=True)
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

    # --- export -------------------------------------------------------------
    def curves(self) -> dict[str, Any]:
        """What the joint plots show, for figure export: ``t`` (P,), ``quantity``
        (0 position, 2 acceleration), ``series`` {label: (n, P) array}."""
        with self._lock:
            acc = self.quantity.value == ACCELERATION
            series = {"demonstration": (self._acc_demo if acc else self._demo).copy()}
            for k in range(MAX_GHOSTS):
                arr = self._ghost_acc[k] if acc else self._ghost_pos[k]
                if np.isfinite(arr).any():
                    series[self.ghost_labels[k]] = arr.copy()
            return {"t": self._x.copy(), "quantity": 2 if acc else 0, "series": series}

    # --- sending ------------------------------------------------------------
    def _acc_series(self) -> list[FloatArray]:
        choice = self.acc_choice.value
        arrays = [self._acc_demo, *self._ghost_acc]
        if choice == ACC_ALL or choice not in self.acc_choice.options:  # (a forged value: all)
            return [np.sqrt(np.sum(a * a, axis=0)) for a in arrays]
        i = int(choice[1:]) - 1
        return [a[i] for a in arrays]

    def _shown(self, i: int) -> list[FloatArray]:
        if self.quantity.value == ACCELERATION:
            return [self._acc_demo[i], *(g[i] for g in self._ghost_acc)]
        return [self._demo[i], *(g[i] for g in self._ghost_pos)]

    def _data(self, i: int) -> tuple[FloatArray, ...]:
        top = self._ranges[i][1]
        basis = self._basis[i] if self.quantity.value == POSITION else np.full(self._x.shape, np.nan)
        ys = [*self._shown(i), basis, self._shade * top]
        return with_cursor(self._x, ys, self._time, self._ranges[i])

    def _acc_data(self) -> tuple[FloatArray, ...]:
        return with_cursor(self._x, list(self._acc), self._time, self._ranges[-1])

    def _push(self, *, ranges: bool) -> None:
        with self._lock:
            self._push_locked(ranges=ranges)

    def _push_locked(self, *, ranges: bool) -> None:
        """Send the plots; ``ranges``: the curves or a choice changed (a cursor
        move reuses the last ranges and acceleration series)."""
        if ranges:
            self._acc = self._acc_series()
            basis_on = self.quantity.value == POSITION
            self._ranges = [
                _range(*self._shown(i), self._basis[i] if basis_on else None) for i in range(self.n)
            ] + [_range(*self._acc)]
            for i, plot in enumerate(self.joint_plots):
                plot.scales = {"x": {"time": False}, "y": {"range": self._ranges[i]}}
            self.acc_plot.scales = {"x": {"time": False}, "y": {"range": self._ranges[-1]}}
        for i, plot in enumerate(self.joint_plots):
            plot.data = self._data(i)
        self.acc_plot.data = self._acc_data()
