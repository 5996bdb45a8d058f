"""The Ranking tab: the Elastic Net path plot and the ranked feature list.

For the primitive shown, the tab draws

- the **regularisation path** (uPlot): one curve per surviving feature, the
  norm of its coefficient row ‖θ_k‖₂ (across joints for LSDP, across
  demonstrations for cLSDP) along the Elastic Net path of eq. (1) over the
  *final* features, against the normalised ‖θ‖₂₁ / max ‖θ‖₂₁ (0 on the left,
  where λ1 is large and nothing is active; features enter one after another
  as λ1 falls to the right). A dashed vertical line, in the feature's
  colour, marks where each feature enters;
- the **ranked list** (entry order, entry λ1, centre μ and width σ² per
  joint, |θ| = ‖θ_k‖₂ of the fitted primitive);
- a **feature selector**: choosing a feature highlights its curve and draws
  its basis function(s), scaled by its coefficients and offset by the
  intercepts, on part 1's per-joint plots (``dashboard.show_basis``) — "rank
  by eye";
- below them, acting on the order (:mod:`app.ui.ranking.tools`): **Keep top
  k** (ghost and plots of the primitive with its k best features, the
  residual-against-k curve, entry or contribution order), **Perturb** the
  selected feature (the family of movements ± a few standard deviations of
  its θ, limits checked) and **Ranking stability** (the job in the worker,
  its plot and verdict).

Which path (METHOD-NOTES #10): the **multi-task (group) Lasso path** stored in
``Primitive.ranking`` by :func:`app.core.rank.ranking.regularisation_path`
(``source = "multitask_lasso_path"``; ``"lars_path"`` when there is a single
output column). It is the path of eq. (1) itself: a feature enters for all
joints (or demonstrations) at once, as the fit prunes it. The per-joint LARS
orders are not shown. The plot title names the source. Primitives whose
ranking has no stored path get a schematic plot from the entry λ1's, titled
as such. The UI does no numerics beyond evaluating one feature's basis for
display.
"""

from __future__ import annotations

import dataclasses
import html
import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from app.ui.common.plots import PLOT_PADDING

if TYPE_CHECKING:  # pragma: no cover
    import viser

    from app.core import Primitive

__all__ = ["PathData", "RankingPanel", "feature_basis_curves", "path_data", "ranked_rows"]

_PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22", "#17becf",
)
_NONE = "— none —"


@dataclass
class PathData:
    """A regularisation path ready to plot.

    Attributes
    ----------
    x : ndarray, shape (P,)
        Ascending abscissa (log10 λ1 by default).
    curves : ndarray, shape (k, P)
        ‖θ_k‖₂ of each feature along the path (0 before it enters).
    entry_x : ndarray, shape (k,)
        Abscissa where each feature enters (NaN: never on this grid).
    x_label : str
    description : str
        Which path this is (shown as the plot title).
    reverse : bool
        Draw x right-to-left (λ1 decreasing to the right).
    """

    x: np.ndarray
    curves: np.ndarray
    entry_x: np.ndarray
    x_label: str
    description: str
    reverse: bool = True


# ---------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------


def _row_norms(primitive: Primitive) -> np.ndarray:
    theta = np.asarray(primitive.theta, dtype=float)
    if theta.size == 0:
        return np.zeros(0)
    return np.linalg.norm(theta, axis=1)


def ranked_rows(primitive: Primitive) -> list[dict[str, Any]]:
    """The ranked list: one dict per feature, in entry order.

    Keys: ``rank`` (1-based), ``feature`` (column index k), ``entry_lambda1``
    (None when unranked), ``centers`` (n,) s, ``widths`` (n,) s², ``norm``
    ‖θ_k‖₂ of the primitive.
    """
    k = int(primitive.n_features) if primitive.method != "dmp" else 0
    if k == 0:
        return []
    norms = _row_norms(primitive)
    ranking = primitive.ranking or {}
    order = [int(i) for i in ranking.get("order", [])]
    entry = list(ranking.get("entry_lambda1", []))
    seen = set(order)
    # features the ranking does not list (should not happen) go last, by |θ|
    rest = sorted((i for i in range(k) if i not in seen), key=lambda i: -norms[i])
    rows = []
    for rank, feat in enumerate(order + rest, start=1):
        lam = entry[rank - 1] if rank - 1 < len(entry) and rank - 1 < len(order) else None
        rows.append(
            {
                "rank": rank,
                "feature": feat,
                "entry_lambda1": None if lam is None else float(lam),
                "centers": np.asarray(primitive.centers)[:, feat].astype(float),
                "widths": np.asarray(primitive.widths)[:, feat].astype(float),
                "norm": float(norms[feat]),
            }
        )
    return rows


def _path_from_arrays(lambdas: Any, coefs: Any, source: str) -> PathData | None:
    """Build :class:`PathData` from λ1 values (P,) and coefficients (P, k[, m])."""
    lam = np.asarray(lambdas, dtype=float).ravel()
    c = np.asarray(coefs, dtype=float)
    if lam.size < 2 or c.shape[0] != lam.size:
        return None
    if c.ndim == 3:
        c = np.linalg.norm(c, axis=2)
    elif c.ndim != 2:
        return None
    ok = np.isfinite(lam) & (lam > 0)
    lam, c = lam[ok], c[ok]
    if lam.size < 2:
        return None
    x = np.log10(lam)
    order = np.argsort(x)
    x, c = x[order], np.abs(c[order])
    curves = c.T  # (k, P)
    entry = np.full(curves.shape[0], np.nan)
    for j in range(curves.shape[0]):
        nz = np.nonzero(curves[j] > 0)[0]
        if nz.size:
            entry[j] = x[nz[-1]]  # largest λ1 at which it is active
    return PathData(
        x=x, curves=curves, entry_x=entry, x_label="log10 λ1",
        description=f"Elastic Net path ({source})", reverse=True,
    )


def _path_from_entries(primitive: Primitive) -> PathData | None:
    """Fallback when no coefficient path is available: a schematic path.

    Each feature's curve is 0 before its entry λ1 and rises linearly (in
    log10 λ1) to its final ‖θ_k‖₂ at the primitive's λ1.
    """
    rows = ranked_rows(primitive)
    lams = [r["entry_lambda1"] for r in rows if r["entry_lambda1"]]
    if not rows or not lams:
        return None
    hi = math.log10(max(lams)) + 0.3
    lo_ref = primitive.lambda1 if primitive.lambda1 > 0 else min(lams)
    lo = min(math.log10(lo_ref), math.log10(min(lams))) - 0.3
    x = np.linspace(lo, hi, 200)
    k = int(primitive.n_features)
    curves = np.zeros((k, x.size))
    entry = np.full(k, np.nan)
    for r in rows:
        if not r["entry_lambda1"]:
            continue
        e = math.log10(r["entry_lambda1"])
        entry[r["feature"]] = e
        frac = np.clip((e - x) / max(e - lo, 1e-9), 0.0, 1.0)
        curves[r["feature"]] = frac * r["norm"]
    return PathData(
        x=x, curves=curves, entry_x=entry, x_label="log10 λ1",
        description="entry λ1 of each feature (schematic: no stored path)", reverse=True,
    )


def _path_from_ranking(ranking: dict) -> PathData | None:
    """The path stored by :func:`app.core.rank.ranking.regularisation_path` (``Ranking.to_dict``)."""
    try:
        x = np.asarray(ranking["x_norm"], dtype=float).ravel()
        curves = np.abs(np.asarray(ranking["curves"], dtype=float))
        entry = np.asarray(ranking.get("entry_x_norm", []), dtype=float).ravel()
    except (KeyError, TypeError, ValueError):
        return None
    if curves.ndim != 2 or curves.shape[1] != x.size or x.size < 2:
        return None
    k = curves.shape[0]
    if entry.size != k:
        entry = np.full(k, np.nan)
    source = str(ranking.get("source", "")) or "stored path"
    what = {"multitask_lasso_path": "multi-task Lasso path of eq. (1), λ2 fixed",
            "lars_path": "LARS-Lasso path"}.get(source, source)
    if np.all(np.diff(x) >= -1e-12) and np.isfinite(x).all():
        # ‖θ‖₂₁/max grows as λ1 falls: plot against it, entry points inserted exactly
        extra = entry[np.isfinite(entry)]
        xs = np.unique(np.concatenate([np.maximum.accumulate(x), extra]))
        xm = np.maximum.accumulate(x)
        keep = np.concatenate([[True], np.diff(xm) > 0])
        cur = np.vstack([np.interp(xs, xm[keep], c[keep]) for c in curves])
        return PathData(x=xs, curves=cur, entry_x=entry, x_label="‖θ‖₂₁ / max ‖θ‖₂₁",
                        description=f"Elastic Net path ({what})", reverse=False)
    lam = ranking.get("lambda1_grid")
    if lam is not None:
        return _path_from_arrays(lam, curves.T, what)
    return None


def path_data(primitive: Primitive) -> PathData | None:
    """The path to draw for ``primitive``; None when it has no features (DMP).

    Notes
    -----
    Uses the path stored with the ranking (``x_norm``, ``curves``,
    ``entry_x_norm`` from :class:`app.core.rank.ranking.Ranking`); primitives
    without one (older files, other tools) get a schematic path drawn from
    the entry λ1's alone, and the title says so.
    """
    if primitive.method == "dmp" or primitive.n_features == 0:
        return None
    ranking = primitive.ranking or {}
    got = _path_from_ranking(ranking) if ranking else None
    if got is not None and got.curves.shape[0] == primitive.n_features:
        return got
    return _path_from_entries(primitive)


def feature_basis_curves(
    primitive: Primitive, feature: int, t: np.ndarray | None = None, *, demo: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Feature ``feature``'s contribution to each joint, for the per-joint plots.

    Returns
    -------
    list of (t (N,), y (N,)), one per joint
        ``y_i(t) = s_i θ[feature, c] · ψ(t; μ_i, σ²_i) + intercept_i`` (c = joint i
        for LSDP/ridge, the demonstration for cLSDP; s_i the joint's sign in a
        cLSDP model, else 1), so the bump sits on the joint's curve level; radians.
    """
    from app.core.fit.basis import rbf_design

    if t is None:
        t = np.linspace(float(primitive.t_start), float(primitive.t_end), 300)
    t = np.asarray(t, dtype=float)
    centers = np.asarray(primitive.centers, dtype=float)[:, feature]
    widths = np.asarray(primitive.widths, dtype=float)[:, feature]
    psi = rbf_design(t, centers, widths)  # (N, n): column i = joint i's copy
    theta = np.asarray(primitive.theta, dtype=float)
    inter = np.asarray(primitive.intercepts, dtype=float)
    out = []
    signs = primitive.joint_signs
    for i in range(primitive.n_joints):
        if primitive.coupling == "demo":
            coef, off = signs[i] * theta[feature, demo], inter[i, demo]
        else:
            coef, off = theta[feature, i], inter[i, 0]
        out.append((t, coef * psi[:, i] + off))
    return out


def plot_arrays(path: PathData, highlight: int | None = None) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """uPlot data and series for a path: x, one curve per feature, one dashed
    vertical entry marker per feature that enters.

    A marker is a series that is NaN except at two samples with the same x
    (the entry point, duplicated in the x grid): 0 and the top of the plot,
    so uPlot draws exactly one vertical dashed segment. Marker series are
    excluded from auto-ranging (``auto: False``), so their NaNs never reach
    the y range. ``highlight`` (a feature index) is drawn thick and black,
    the others faded.
    """
    x = np.asarray(path.x, dtype=float)
    curves = np.asarray(path.curves, dtype=float)
    k = curves.shape[0]
    entries = [(j, float(path.entry_x[j])) for j in range(k) if np.isfinite(path.entry_x[j])]
    base = [int(np.argmin(np.abs(x - e))) for _, e in entries]
    # new grid: each base sample, followed by one copy per feature entering there
    extra: dict[int, list[int]] = {}
    for (j, _), i in zip(entries, base):
        extra.setdefault(i, []).append(j)
    src: list[int] = []
    bottom: dict[int, int] = {}
    top: dict[int, int] = {}
    for i in range(x.size):
        src.append(i)
        pos = len(src) - 1
        for j in extra.get(i, []):
            bottom[j] = pos
            src.append(i)
            top[j] = len(src) - 1
    idx = np.asarray(src, dtype=int)
    xs = x[idx]
    ymax = float(np.nanmax(curves)) if curves.size else 1.0
    ymax = ymax if np.isfinite(ymax) and ymax > 0 else 1.0
    data: list[np.ndarray] = [xs]
    series: list[dict[str, Any]] = [{"label": path.x_label}]
    for j in range(k):
        color = _PALETTE[j % len(_PALETTE)]
        if highlight is None:
            s = {"label": f"f{j}", "stroke": color, "width": 1.25}
        elif j == highlight:
            s = {"label": f"f{j}", "stroke": "#000000", "width": 3.5}
        else:
            s = {"label": f"f{j}", "stroke": color + "40", "width": 1}
        data.append(curves[j][idx])
        series.append(s)
    for j, _ in entries:
        y = np.full(xs.size, np.nan)
        y[bottom[j]], y[top[j]] = 0.0, ymax
        color = _PALETTE[j % len(_PALETTE)]
        if highlight is None:
            stroke, width = color + "99", 1.0
        elif j == highlight:
            stroke, width = "#000000", 2.0
        else:
            stroke, width = color + "30", 1.0
        data.append(y)
        series.append({"label": f"entry f{j}", "stroke": stroke, "width": width, "dash": (4.0, 3.0),
                       "auto": False, "points": {"show": False}})
    return data, series


# ---------------------------------------------------------------------------
# the panel
# ---------------------------------------------------------------------------


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _fmt_vec(v: np.ndarray, fmt: str) -> str:
    v = np.asarray(v, dtype=float)
    if v.size and np.allclose(v, v[0], rtol=1e-9, atol=1e-12):
        return format(float(v[0]), fmt)
    return ", ".join(format(float(a), fmt) for a in v)


def ranked_list_html(rows: list[dict[str, Any]], *, highlight: int | None = None, limit: int = 60) -> str:
    """The ranked list as an escaped HTML table."""
    if not rows:
        return "<p style='font-size:0.85em;opacity:0.7'>No ranked features (DMP or nothing shown).</p>"
    body = []
    for r in rows[:limit]:
        style = " style='background:rgba(250,176,5,0.25);font-weight:600'" if r["feature"] == highlight else ""
        lam = "–" if r["entry_lambda1"] is None else format(r["entry_lambda1"], ".3g")
        body.append(
            f"<tr{style}><td>{r['rank']}</td><td>{r['feature']}</td><td>{_esc(lam)}</td>"
            f"<td style='text-align:left'>{_esc(_fmt_vec(r['centers'], '.3f'))}</td>"
            f"<td style='text-align:left'>{_esc(_fmt_vec(r['widths'], '.2e'))}</td>"
            f"<td>{r['norm']:.3g}</td></tr>"
        )
    more = len(rows) - limit
    tail = f"<p style='font-size:0.75em'>… {more} more</p>" if more > 0 else ""
    return (
        "<div style='max-height:300px;overflow-y:auto'>"
        "<style>.lsdp-rank td,.lsdp-rank th{padding:1px 4px}</style>"
        "<table class='lsdp-rank' style='width:100%;font-size:0.72em;border-collapse:collapse;text-align:right'>"
        "<tr><th>rank</th><th>feat.</th><th>entry λ1</th><th style='text-align:left'>centre μ (s)</th>"
        "<th style='text-align:left'>width σ² (s²)</th><th>|θ|</th></tr>"
        f"{''.join(body)}</table></div>{tail}"
    )


class RankingPanel:
    """Path plot, ranked list and feature selector (tab "Ranking").

    Built inside the tab's context by :class:`app.ui.train.panel.TrainingPanel`.
    :meth:`show` (from the result thread) fills it for a primitive;
    :meth:`select_feature` is what the selector does.
    """

    def __init__(self, dashboard: Any) -> None:
        self.dashboard = dashboard
        self._lock = threading.RLock()
        self.primitive: Primitive | None = None
        self.run_id: int | None = None
        self.path: PathData | None = None
        self.rows: list[dict[str, Any]] = []
        self.selected: int | None = None
        self._busy = False
        gui = dashboard.gui
        self.header = gui.add_markdown("*No primitive shown yet.*")
        # A placeholder plot; replaced (data/series/title) by show().
        self.plot = gui.add_uplot(
            data=(np.array([0.0, 1.0]), np.array([0.0, 0.0])),
            series=({"label": "log10 λ1"}, {"label": "–", "stroke": "#adb5bd", "width": 1}),
            title="Elastic Net path",
            legend={"show": False},
            aspect=1.4,
            visible=False,
            padding=PLOT_PADDING,
        )
        self.download_buttons = gui.add_button_group(
            "Path figure", ("Download CSV", "SVG", "PNG"), visible=False,
            hint="The regularisation path as numbers (CSV) or as an image",
        )
        self.download_buttons.on_click(dashboard.guard(self._on_download, title="No figure"))
        self.feature = gui.add_dropdown("Feature", (_NONE,), initial_value=_NONE,
                                        hint="Highlight a feature's path and draw its basis function on the joint plots.")
        self.feature.on_update(dashboard.guard(self._on_feature))
        self.list_html = gui.add_html(ranked_list_html([]))
        from app.ui.ranking.tools import RankingTools

        #: Keep top k, perturb, stability (app.ui.ranking.tools)
        self.tools = RankingTools(dashboard)

    # ------------------------------------------------------------------
    def show(self, run_id: int | None, primitive: Primitive | None) -> None:
        """Fill the tab for ``primitive`` (None clears it); nothing once the tab is gone."""
        if getattr(self.dashboard, "closed", False):
            return
        path = None
        rows: list[dict[str, Any]] = []
        if primitive is not None:
            rows = ranked_rows(primitive)
            path = path_data(primitive)
        with self._lock:
            self.primitive, self.run_id, self.path, self.rows = primitive, run_id, path, rows
            self.selected = None
        try:
            self.dashboard.show_basis(None)
        except Exception:
            pass
        self.download_buttons.visible = path is not None
        if primitive is None:
            self.header.content = "*No primitive shown yet.*"
            self.plot.visible = False
        elif path is None:
            self.header.content = f"Run #{run_id} ({_esc(primitive.method)}): no ranked features (a DMP has none)."
            self.plot.visible = False
        else:
            src = _esc((primitive.ranking or {}).get("source", "–"))
            self.header.content = (
                f"Run #{run_id} · {_esc(primitive.method)} · {len(rows)} features · "
                f"ranking: {src}. Curves: ‖θ_k‖₂ of each feature along the path against "
                f"{_esc(path.x_label)} (λ1 falls to the right); dashed line = where a feature enters."
            )
            self._draw(path, None)
            self.plot.visible = True
        labels = [_NONE] + [self._label(r) for r in rows]
        with self._lock:
            self._busy = True
            try:
                self.feature.options = tuple(labels)
                self.feature.value = _NONE
            finally:
                self._busy = False
        self.list_html.content = ranked_list_html(rows)
        try:
            self.tools.show(run_id, primitive)
        except Exception as exc:  # the path and the list stay usable
            self.dashboard.notify("Keep top k / stability not available", str(exc), color="yellow")

    def close(self) -> None:
        """Unsubscribe the tools from the job manager."""
        self.tools.close()

    @staticmethod
    def _label(row: dict[str, Any]) -> str:
        c = row["centers"]
        mu = f"{float(np.median(c)):.3f} s"
        return f"rank {row['rank']}: feature {row['feature']} (μ≈{mu})"

    def _draw(self, path: PathData, highlight: int | None) -> None:
        data, series = plot_arrays(path, highlight)
        with self.dashboard.atomic():
            self.plot.title = path.description
            self.plot.series = tuple(series)  # type: ignore[assignment]
            self.plot.data = tuple(data)  # type: ignore[assignment]
            self.plot.scales = {"x": {"time": False, "dir": -1 if path.reverse else 1}}  # type: ignore[assignment]
            self.plot.axes = ({"label": path.x_label}, {"label": "‖θ_k‖₂"})  # type: ignore[assignment]

    # ------------------------------------------------------------------
    def figure(self) -> Any:
        """The path shown, as an :class:`app.export.figures.Plot`: the stored
        path (:func:`~app.export.figures.ranking_path_plot`, curves in rank
        order), or the schematic one as drawn when the primitive has none.

        Raises
        ------
        ValueError
            No primitive with ranked features is shown.
        """
        from app.export import figures

        with self._lock:
            primitive, path, run_id = self.primitive, self.path, self.run_id
        if primitive is None or path is None:
            raise ValueError("no ranking path shown: show a primitive with ranked features first")
        title = f" · run {run_id}" if run_id is not None else ""
        try:
            fig = figures.ranking_path_plot(primitive.ranking or {})
            return dataclasses.replace(fig, title=fig.title + title)
        except ValueError:  # no stored path (older files): the schematic path as drawn
            curves = [figures.Curve(f"feature {j}", path.x, path.curves[j], color=_PALETTE[j % len(_PALETTE)])
                      for j in range(path.curves.shape[0])]
            return figures.Plot(title=path.description + title,
                                panels=[figures.Panel("Regularisation path", path.x_label, "‖θ_k‖₂", curves)])

    def download(self, fmt: str, client: Any = None) -> None:
        """Send the path plot as ``fmt`` ("csv", "svg", "png") to ``client`` (default: this tab)."""
        self.dashboard.download_figure("ranking-path", self.figure(), fmt, client=client)

    def _on_download(self, event: Any) -> None:
        from app.ui.common.widgets import FORMATS, _clicked

        self.download(FORMATS[_clicked(event, self.download_buttons)], client=event.client)

    def select_feature(self, feature: int | None) -> None:
        """Highlight ``feature`` (column index; None clears) and draw its basis."""
        if getattr(self.dashboard, "closed", False):
            return
        with self._lock:
            primitive, path = self.primitive, self.path
            if primitive is None or feature is None or not (0 <= int(feature) < max(primitive.n_features, 0)):
                feature = None
            self.selected = None if feature is None else int(feature)
        if path is not None:
            self._draw(path, self.selected)
        label = _NONE
        if self.selected is not None:
            label = next((self._label(r) for r in self.rows if r["feature"] == self.selected), _NONE)
        with self._lock:
            if self.feature.value != label and label in self.feature.options:
                self._busy = True
                try:
                    self.feature.value = label
                finally:
                    self._busy = False
        self.list_html.content = ranked_list_html(self.rows, highlight=self.selected)
        self.tools.select_feature(self.selected)
        if primitive is None or self.selected is None:
            self.dashboard.show_basis(None)
            return
        self.dashboard.show_basis(feature_basis_curves(primitive, self.selected, demo=self._demo_column(primitive)))

    def _demo_column(self, primitive: Primitive) -> int:
        """θ column of the playing demonstration (cLSDP), else 0."""
        if primitive.coupling != "demo" or primitive.n_demos <= 1 or self.run_id is None:
            return 0
        try:
            ids = list(self.dashboard.store.get_run(int(self.run_id)).demo_ids)
            playing = self.dashboard.selected_demo_ids()[:1]
            col = ids.index(playing[0]) if playing and playing[0] in ids else 0
        except Exception:
            return 0
        return col if col < primitive.n_demos else 0

    def _on_feature(self, event: viser.GuiEvent) -> None:
        if self._busy:
            return
        value = str(self.feature.value)
        feature = None
        if value != _NONE and "feature " in value:
            try:
                feature = int(value.split("feature ")[1].split()[0])
            except (IndexError, ValueError):
                feature = None
        self.select_feature(feature)
