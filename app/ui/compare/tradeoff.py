"""The trade-off plot "Trade-off and frontier": every run of the playing
demonstration as a point (residual norm, acceleration norm) over the
frontier — the least acceleration any trajectory can have at each residual
(:func:`app.core.evaluate.frontier.frontier_curve`). This is where λ1/λ2 are chosen by
eye: how far each run sits above the physical limit.

The frontier of a demonstration takes about a second: it is computed once
per window on a background thread (shared by every tab) and drawn when ready.
Other panels add point series with :meth:`TradeoffPlot.set_points` (the
sweep panel's λ grid, for example).

Picking a point: viser 1.1.1's uPlot and Plotly handles send no click
events to the server, so a click *on* the canvas cannot reach Python.
Under the plot, **Trade-off point** lists every point drawn (run, method,
residual, acceleration; the uPlot legend shows the values under the cursor)
and **Nearest to** takes a position typed as ``residual, acceleration`` and
selects the point closest to it on the log axes; **Load point** loads the
selected point's run in this tab (a sweep point goes to the Tuning panel,
which shows its stored run or fits it). :meth:`TradeoffPlot.on_point_click`
is the hook both use.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.ui.common.plots import PLOT_PADDING
from app.ui.common.widgets import _hex  # noqa: F401 (re-exported)

FloatArray = NDArray[np.float64]

TITLE = "Trade-off and frontier"
#: at most this many decades are labelled on a log axis (one in 2, 3 ... on a longer one)
MAX_DECADE_LABELS = 6
#: the acceleration axis (uPlot "axes"[1]) without its ticks, which every push completes
Y_AXIS = {"label": "acc. norm [rad/s²]", "size": 60, "ticks": {"size": 3}}
#: the residual axis (uPlot draws its ticks at 1..9 per decade too: short ones)
X_AXIS = {"label": "residual norm [rad]", "ticks": {"size": 3}}
FRONTIER_STROKE = "rgb(70,70,70)"
NO_POINT = "—"
METHOD_COLORS = {"lsdp": "rgb(235,120,30)", "clsdp": "rgb(200,60,160)", "dmp": "rgb(120,120,120)",
                 "ridge": "rgb(20,150,160)"}


@dataclass(frozen=True)
class PointSeries:
    """A named set of points on the trade-off plot.

    Attributes
    ----------
    label : str
    residual, acceleration : ndarray, shape (K,)
        rad and rad/s² (both > 0 to be drawn on the log axes).
    color : str
        CSS colour.
    size : float
        Point diameter (px).
    run_ids : tuple of int
        The run of each point (empty: the points are not runs, e.g. a sweep's).
    """

    label: str
    residual: FloatArray
    acceleration: FloatArray
    color: str
    size: float = 7.0
    run_ids: tuple[int, ...] = ()


class FrontierCache:
    """Frontier curves per demonstration window, computed on one background thread."""

    def __init__(self, ctx: Any = None) -> None:
        self.ctx = ctx  # its wait_quiet: a frontier waits for a pause in the GUI callbacks
        self._lock = threading.Lock()
        self._done: dict[tuple[Any, ...], Any] = {}
        #: pending key -> who waits: (still wanted?, on ready) of each asking view
        self._pending: dict[tuple[Any, ...], list[tuple[Callable[[], bool], Callable[[], None]]]] = {}
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-frontier")

    def get(self, key: tuple[Any, ...], t: FloatArray, q: FloatArray,
            on_ready: Callable[[], None], wanted: Callable[[], bool] | None = None) -> Any | None:
        """The frontier of ``(t, q)`` when known; else None, and ``on_ready()`` is
        called (on the background thread) once it is. ``wanted()`` (default: always)
        says whether the asker still shows it when its turn comes: a frontier no
        asker wants any more (the tab moved on to another demonstration) is dropped
        (newest wins), and computed when asked for again."""
        asker = (wanted or (lambda: True), on_ready)
        with self._lock:
            if key in self._done:
                return self._done[key]
            if key in self._pending:
                self._pending[key].append(asker)
                return None
            self._pending[key] = [asker]

        def work() -> None:
            if self.ctx is not None:
                self.ctx.wait_quiet()
            with self._lock:
                askers = list(self._pending.get(key, []))
            if not any(_true(w) for w, _ in askers):
                with self._lock:
                    self._pending.pop(key, None)
                return
            try:
                fc = _frontier_yielding(t, q, self.ctx)
            except Exception:
                traceback.print_exc()
                fc = None
            with self._lock:
                self._done[key] = fc
                askers = self._pending.pop(key, [])
                if len(self._done) > 256:
                    self._done.pop(next(iter(self._done)))
            for _, ready in askers:
                try:
                    ready()
                except Exception:
                    traceback.print_exc()

        try:
            self._pool.submit(work)
        except RuntimeError:  # closed
            pass
        return None

    def close(self) -> None:
        """Drop queued frontiers (the dashboard is closing)."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until queued frontiers are done (tests)."""
        try:
            self._pool.submit(lambda: None).result(timeout=timeout)
        except Exception:
            return False
        return True


#: λ's of the trade-off plot's frontier (app.core.evaluate.frontier.frontier_curve's default grid, coarser)
FRONTIER_LAMS = 33


def _frontier_yielding(t: FloatArray, q: FloatArray, ctx: Any) -> Any:
    """``frontier_curve(t, q, n_lams=FRONTIER_LAMS)``; before each λ a GUI
    callback running right now goes first (``ctx.wait_quiet(0)``): a frontier
    under way never holds the GIL against a click (~0.7 s of splines in all)."""
    from app.core.evaluate.frontier import frontier_curve

    return frontier_curve(t, q, n_lams=FRONTIER_LAMS,
                          between=None if ctx is None else (lambda: ctx.wait_quiet(0.0)))


def _true(fn: Callable[[], bool]) -> bool:
    try:
        return bool(fn())
    except Exception:  # (a closed view)
        return False


def frontier_cache(ctx: Any) -> FrontierCache:
    """The frontier cache shared by every view of ``ctx``."""
    with ctx.lock:
        cache = ctx.extras.get("frontiers")
        if cache is None:
            cache = ctx.extras["frontiers"] = FrontierCache(ctx)
        return cache


class TradeoffPlot:
    """The uPlot of residual norm (x, log) against acceleration norm (y, log).

    Parameters
    ----------
    gui : a view's GUI API (inside the container to fill).

    Notes
    -----
    uPlot's aligned data needs one ascending x: every series is put on the
    union of all x values, NaN where it has no point (points series draw
    points only; the frontier line spans the gaps).
    """

    def __init__(self, gui: Any, guard: Callable[..., Any] | None = None) -> None:
        self._lock = threading.RLock()
        self.frontier: tuple[FloatArray, FloatArray] | None = None
        self.runs: list[PointSeries] = []
        self.extra: dict[str, PointSeries] = {}
        #: the points listed in the picker: (series key or None for runs, index in series, run id, r, a)
        self.points: list[tuple[str | None, int, int | None, float, float]] = []
        self._labels: list[str] = []
        self._on_click: dict[str | None, Callable[..., Any]] = {}
        self.status = gui.add_markdown("")
        self.plot = gui.add_uplot(
            data=(np.array([1e-3, 1.0]), np.full(2, np.nan)),
            series=({"label": "residual [rad]"}, {"label": "frontier", "stroke": FRONTIER_STROKE}),
            title=TITLE,
            scales={"x": {"time": False, "distr": 3}, "y": {"distr": 3}},
            axes=(dict(X_AXIS), dict(Y_AXIS)),
            legend={"show": True},
            height=240,
            padding=PLOT_PADDING,  # (view's hook: the top tick label is not cut, defect 9)
        )
        self._series_key: tuple[Any, ...] = ()
        self._y_ticks: tuple[Any, ...] = ()
        self.pick = gui.add_dropdown("Trade-off point", (NO_POINT,), initial_value=NO_POINT,
                                     hint="Every point of the plot (the plot itself sends no clicks)")
        self.near = gui.add_text("Nearest to", "", hint="'residual, acceleration' (as the legend shows them "
                                                        "under the cursor): selects the closest point")
        self.load = gui.add_button("Load point", hint="Show the selected point's run in this tab")
        wrap = guard if guard is not None else (lambda fn, **_: fn)
        self.near.on_update(wrap(lambda e: self._on_near(e), title="No point"))
        self.load.on_click(wrap(lambda e: self.load_selected(client=e.client), title="Not loaded"))

    # --- content ------------------------------------------------------------
    def set_frontier(self, residual: FloatArray | None, acceleration: FloatArray | None) -> None:
        """The frontier curve (None: not known yet)."""
        with self._lock:
            if residual is None or acceleration is None:
                self.frontier = None
            else:
                r, a = np.asarray(residual, float), np.asarray(acceleration, float)
                keep = np.isfinite(r) & np.isfinite(a) & (r > 0) & (a > 0)
                order = np.argsort(r[keep])
                self.frontier = (r[keep][order], a[keep][order])
            self._push()

    def set_runs(self, series: list[PointSeries]) -> None:
        """The runs' point series (by method, plus the ghosts in their colours)."""
        with self._lock:
            self.runs = list(series)
            self._push()

    def set_points(self, key: str, residual: Any, acceleration: Any, *, label: str | None = None,
                   color: str = "rgb(0,0,0)", size: float = 5.0) -> None:
        """Add or replace the point series ``key`` (another panel's points, e.g. a
        λ sweep); empty arrays remove it. ``residual`` [rad], ``acceleration`` [rad/s²]."""
        r = np.atleast_1d(np.asarray(residual, dtype=np.float64))
        a = np.atleast_1d(np.asarray(acceleration, dtype=np.float64))
        if r.shape != a.shape:
            raise ValueError(f"trade-off points {key!r}: residual {r.shape} and acceleration {a.shape} differ")
        with self._lock:
            if r.size == 0:
                self.extra.pop(str(key), None)
            else:
                self.extra[str(key)] = PointSeries(label or str(key), r, a, color, size)
            self._push()

    # --- picking ------------------------------------------------------------
    def on_point_click(self, key: str | None, callback: Callable[..., Any]) -> None:
        """Call ``callback(index, client=...)`` when a point of series ``key`` is
        picked (``index``: its position in that series); ``key`` None: the runs'
        points, called as ``callback(run_id, client=...)``."""
        with self._lock:
            self._on_click[key] = callback

    def nearest(self, residual: float, acceleration: float) -> int | None:
        """Index into :attr:`points` of the point closest to (``residual`` rad,
        ``acceleration`` rad/s²) on the log axes; None when there are none."""
        with self._lock:
            pts = list(self.points)
        if not pts or not (residual > 0 and acceleration > 0):
            return None
        xy = np.log10(np.array([[p[3], p[4]] for p in pts]))
        d = np.hypot(xy[:, 0] - np.log10(residual), xy[:, 1] - np.log10(acceleration))
        return int(np.nanargmin(d)) if np.isfinite(d).any() else None

    def _on_near(self, event: Any) -> None:
        if event.client is None:
            return
        text = str(self.near.value).replace(";", ",").split(",")
        try:
            r, a = (float(x) for x in text)
        except ValueError:
            raise ValueError(f"Nearest to: expected 'residual, acceleration' (two numbers), got {self.near.value!r}")
        k = self.nearest(r, a)
        if k is None:
            raise ValueError("no point on the plot to pick")
        self.pick.value = self._labels[k]

    def load_selected(self, client: Any = None) -> Any:
        """Load the point selected in **Trade-off point** (see :meth:`load_point`)."""
        with self._lock:
            labels = list(self._labels)
        if self.pick.value not in labels:
            raise ValueError("pick a point of the trade-off plot first")
        return self.load_point(labels.index(self.pick.value), client=client)

    def load_point(self, k: int, client: Any = None) -> Any:
        """Hand point ``k`` of :attr:`points` to its series' callback."""
        with self._lock:
            key, index, run_id, _, _ = self.points[k]
            cb = self._on_click.get(key)
        if cb is None:
            raise ValueError("this point cannot be loaded here" if key is not None
                             else "runs cannot be loaded from this plot")
        return cb(run_id, client=client) if key is None else cb(index, client=client)

    def _update_picker(self) -> None:
        pts: list[tuple[str | None, int, int | None, float, float]] = []
        labels: list[str] = []
        seen: set[int] = set()
        for key, s in [(None, s) for s in self.runs] + list(self.extra.items()):
            for i, (r, a) in enumerate(zip(s.residual, s.acceleration, strict=True)):
                if not (np.isfinite(r) and np.isfinite(a) and r > 0 and a > 0):
                    continue
                rid = int(s.run_ids[i]) if i < len(s.run_ids) else None
                if key is None and rid is not None:
                    if rid in seen:  # a ghost is drawn twice (its method and its colour)
                        continue
                    seen.add(rid)
                name = f"run #{rid} {s.label}" if rid is not None else f"{s.label} point {i + 1}"
                pts.append((key, i, rid, float(r), float(a)))
                labels.append(f"{name} · res. {r:.3g} · acc. {a:.3g}")
        order = sorted(range(len(pts)), key=lambda j: pts[j][3])
        self.points = [pts[j] for j in order]
        self._labels = [labels[j] for j in order]
        options = tuple(self._labels) or (NO_POINT,)
        if tuple(self.pick.options) != options:
            current = self.pick.value
            self.pick.options = options
            if current in options:
                self.pick.value = current

    def all_series(self) -> list[PointSeries]:
        with self._lock:
            return [*self.runs, *self.extra.values()]

    # --- export -------------------------------------------------------------
    def figure(self) -> Any:
        """The plot as an :class:`app.export.figures.Plot` (CSV / SVG / PNG)."""
        from app.export.figures import tradeoff_plot

        points = []
        for s in self.all_series():
            for r, a in zip(s.residual, s.acceleration, strict=True):
                points.append({"label": s.label, "residual_norm": float(r), "acceleration_norm": float(a),
                               "color": _hex(s.color)})
        frontier = None
        if self.frontier is not None:
            frontier = {"residual": self.frontier[0], "acceleration": self.frontier[1]}
        return tradeoff_plot(points, frontier, title=TITLE)

    # --- sending ------------------------------------------------------------
    def _push(self) -> None:
        series = self.all_series()
        xs = [s.residual for s in series]
        if self.frontier is not None:
            xs.append(self.frontier[0])
        allx = np.concatenate(xs) if xs else np.zeros(0)
        allx = np.unique(allx[np.isfinite(allx) & (allx > 0)])
        if allx.size < 2:
            allx = np.array([1e-3, 1.0]) if allx.size == 0 else np.array([allx[0] * 0.9, allx[0] * 1.1])
        cols: list[FloatArray] = [allx]
        spec: list[dict[str, Any]] = [{"label": "residual [rad]"}]
        fy = np.full(allx.shape, np.nan)
        if self.frontier is not None:
            fx, fa = self.frontier
            fy[np.searchsorted(allx, fx)] = fa
            # the runs' x values inside the frontier's range get the frontier's value there
            # (log-log interpolation): the browser draws a NaN inside a line as a drop to the
            # axis floor, whatever spanGaps says
            ok = np.isfinite(fx) & np.isfinite(fa) & (fx > 0) & (fa > 0)
            if np.count_nonzero(ok) >= 2:
                order = np.argsort(fx[ok])
                lx, la = np.log(fx[ok][order]), np.log(fa[ok][order])
                fill = np.isnan(fy) & (allx >= np.exp(lx[0])) & (allx <= np.exp(lx[-1]))
                fy[fill] = np.exp(np.interp(np.log(allx[fill]), lx, la))
        cols.append(fy)
        spec.append({"label": "frontier", "stroke": FRONTIER_STROKE, "width": 1.5, "spanGaps": True,
                     "points": {"show": False}})
        for s in series:
            y = np.full(allx.shape, np.nan)
            ok = np.isfinite(s.residual) & np.isfinite(s.acceleration) & (s.residual > 0) & (s.acceleration > 0)
            y[np.searchsorted(allx, s.residual[ok])] = s.acceleration[ok]
            cols.append(y)
            spec.append({"label": s.label, "stroke": s.color, "width": 0, "spanGaps": False,
                         "points": {"show": True, "size": s.size, "fill": s.color, "stroke": s.color}})
        key = tuple((d.get("label"), d.get("stroke")) for d in spec)
        if key != self._series_key:
            self._series_key = key
            self.plot.series = tuple(spec)
        (lo, hi), splits, labels = log_ticks(np.concatenate(cols[1:]) if len(cols) > 1 else [])
        ticks = (lo, hi, tuple(labels))
        if ticks != self._y_ticks:  # (a new axis makes the browser build the chart again: only on a change)
            self._y_ticks = ticks
            self.plot.scales = {"x": {"time": False, "distr": 3}, "y": {"distr": 3, "range": [lo, hi]}}
            self.plot.axes = (dict(X_AXIS), {**Y_AXIS, "splits": splits, "values": labels})
        self.plot.data = tuple(cols)
        self._update_picker()
        # one count per point on the plot: a run that is also highlighted (a compared
        # run, the loaded sweep point) is drawn twice at the same place, counted once
        pts = {(float(r), float(a)) for s in series for r, a in zip(s.residual, s.acceleration, strict=True)
               if np.isfinite(r) and np.isfinite(a) and r > 0 and a > 0}
        n = len(pts)
        self.status.content = (
            f"{n} run(s) over the frontier" if self.frontier is not None
            else f"{n} run(s) · frontier: computing…" if n else "*No finished run on this demonstration yet.*"
        )


def log_ticks(values: Any) -> tuple[tuple[float, float], list[float], list[str | None]]:
    """Range, tick positions and labels of a log axis holding ``values`` (> 0).

    uPlot's own log axis labels every minor tick (1..9 per decade: a black
    block of text for a few decades), and the function options that would
    filter them cannot travel through viser's JSON; these static ``splits``
    and ``values`` can. The range is whole decades around the values; every
    1..9 × 10^k is a tick (grid line), labelled at the decades only (past
    :data:`MAX_DECADE_LABELS` decades the ticks are the decades, every 2nd,
    3rd ... labelled), and at 2 and 5
    too when the range is two decades or less.

    Returns
    -------
    (lo, hi) : the axis range; splits : tick positions; labels : text or None (unlabelled).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        k0, k1 = 0, 1
    else:
        k0 = int(np.floor(np.log10(v.min()) + 1e-9))
        k1 = int(np.ceil(np.log10(v.max()) - 1e-9))
        k1 = max(k1, k0 + 1)
    k1 = min(k1, k0 + 40)  # (a wild value: a readable axis still)
    short = k1 - k0 <= 2
    every = -(-(k1 - k0) // MAX_DECADE_LABELS)  # label every decade, or every 2nd, 3rd ... on a long axis
    splits: list[float] = []
    labels: list[str | None] = []
    for k in range(k0, k1 + 1):
        for m in (range(1, 10) if k < k1 and every == 1 else (1,)):  # (a long axis: grid at decades)
            splits.append(float(m * 10.0 ** k))
            decade = m == 1 and (k1 - k) % every == 0
            labels.append(_tick(m, k) if decade or (short and m in (2, 5)) else None)
    return (10.0 ** k0, 10.0 ** k1), splits, labels


def _tick(m: int, k: int) -> str:
    """``m`` × 10^``k`` as a short tick label: 0.002, 50, 1000, 2e4, 1e-5."""
    if -3 <= k <= 3:
        return f"{m * 10.0 ** k:.{max(0, -k)}f}"
    return f"{m}e{k}"


