"""Figures out of the studio: plots as CSV and as images, the runs table as CSV and LaTeX.

Everything here takes plain data (arrays, dicts) and returns text or bytes,
so the dashboard's "Download CSV / SVG / PNG" buttons, ``lsdp publish`` and
scripts share one implementation. A plot is described once as a
:class:`Plot` (panels of :class:`Curve`\\ s) and rendered either way:

- :func:`to_csv` writes every curve's numbers: one wide table (``x`` then a
  column per curve, ``<panel> | <curve>``) when every curve of the plot is
  sampled at the same x, otherwise a long table ``panel, curve, x, y``;
- :func:`to_image` draws it with matplotlib's object API and the Agg/SVG
  canvases (no pyplot, no GUI backend, no global state), as SVG or PNG.

Builders for the dashboard's plots: :func:`joint_plot` (Figure 3 of the
paper: one panel per joint), :func:`ranking_path_plot` (the regularisation
path of :class:`app.core.rank.ranking.Ranking`) and :func:`tradeoff_plot`
("Trade-off and frontier": runs as points over the least acceleration any
trajectory can have at each residual). :func:`runs_table_csv` and
:func:`runs_table_latex` write the runs table, the latter in the paper's
Table-1 layout (method, parameters, acceleration norm, residual norm).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Curve",
    "Panel",
    "Plot",
    "to_csv",
    "to_image",
    "joint_plot",
    "ranking_path_plot",
    "tradeoff_plot",
    "runs_table_csv",
    "runs_table_latex",
    "IMAGE_FORMATS",
    "PALETTE",
]

FloatArray = NDArray[np.float64]
CurveKind = Literal["line", "dashed", "points"]

#: Image formats :func:`to_image` writes, with their MIME types.
IMAGE_FORMATS: dict[str, str] = {"svg": "image/svg+xml", "png": "image/png"}

#: Default colours (hex), in the order curves without a colour take them.
PALETTE: tuple[str, ...] = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
                            "#7f7f7f", "#bcbd22", "#17becf")

_QUANTITY = {
    0: ("position", "rad"),
    1: ("velocity", "rad/s"),
    2: ("acceleration", "rad/s²"),
}


@dataclass(frozen=True)
class Curve:
    """One series of a panel.

    Attributes
    ----------
    label : str
        Legend text and CSV column name.
    x, y : ndarray, shape (M,)
        Coordinates (finite values are drawn; NaN breaks a line).
    color : str, optional
        A matplotlib colour (e.g. ``"#1f77b4"``); default: the next of :data:`PALETTE`.
    kind : {"line", "dashed", "points"}
        How it is drawn.
    """

    label: str
    x: FloatArray
    y: FloatArray
    color: str | None = None
    kind: CurveKind = "line"

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=np.float64).reshape(-1)
        y = np.asarray(self.y, dtype=np.float64).reshape(-1)
        if x.shape != y.shape:
            raise ValueError(f"curve {self.label!r}: x has {x.size} values but y has {y.size}; expected equal")
        if self.kind not in ("line", "dashed", "points"):
            raise ValueError(f"curve {self.label!r}: kind {self.kind!r}; expected 'line', 'dashed' or 'points'")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)


@dataclass(frozen=True)
class Panel:
    """One set of axes: a title, axis labels (with units) and its curves."""

    title: str
    xlabel: str
    ylabel: str
    curves: Sequence[Curve]
    xlog: bool = False
    ylog: bool = False


@dataclass(frozen=True)
class Plot:
    """A figure: a title and one or more panels, drawn in a grid of ``columns`` columns."""

    title: str
    panels: Sequence[Panel]
    columns: int = 1
    notes: Sequence[str] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not self.panels:
            raise ValueError(f"plot {self.title!r}: no panels; expected at least one")
        if self.columns < 1:
            raise ValueError(f"plot {self.title!r}: columns {self.columns}; expected ≥ 1")


# --------------------------------------------------------------------------- CSV


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v))


def to_csv(plot: Plot) -> str:
    """The numbers of every curve of ``plot`` as CSV text.

    Wide (``x`` named after the first panel's x label, then one column per
    curve, ``<panel> | <curve>``) when all curves share the same x values;
    otherwise long (``panel, curve, x, y``, one row a point). Missing or
    non-finite values are empty cells. Lines of ``plot.notes`` come first as
    ``# `` comments.
    """
    buf = io.StringIO()
    for note in plot.notes:
        buf.write(f"# {note}\n")
    w = csv.writer(buf, lineterminator="\n")
    curves = [(p, c) for p in plot.panels for c in p.curves]
    if not curves:
        w.writerow(["panel", "curve", "x", "y"])
        return buf.getvalue()
    x0 = curves[0][1].x
    shared = all(c.x.shape == x0.shape and np.array_equal(c.x, x0) for _, c in curves)
    if shared:
        many = len(plot.panels) > 1
        w.writerow([plot.panels[0].xlabel or "x",
                    *[f"{p.title} | {c.label}" if many else c.label for p, c in curves]])
        ys = np.column_stack([c.y for _, c in curves])
        for xi, row in zip(x0, ys):
            w.writerow([_fmt(xi), *(_fmt(v) for v in row)])
    else:
        w.writerow(["panel", "curve", "x", "y"])
        for p, c in curves:
            for xi, yi in zip(c.x, c.y):
                w.writerow([p.title, c.label, _fmt(xi), _fmt(yi)])
    return buf.getvalue()


# --------------------------------------------------------------------------- images


def to_image(plot: Plot, fmt: str = "svg", *, panel_size: tuple[float, float] = (4.2, 2.4), dpi: int = 110) -> bytes:
    """Draw ``plot`` and return the image file's bytes.

    Parameters
    ----------
    plot : Plot
    fmt : {"svg", "png"}
        Output format (:data:`IMAGE_FORMATS`).
    panel_size : (float, float)
        Width and height of one panel in inches.
    dpi : int
        Resolution of a PNG (dots per inch).

    Returns
    -------
    bytes
        An SVG document (UTF-8, text as ``<text>``, reproducible byte for
        byte) or a PNG file.
    """
    fmt = fmt.lower()
    if fmt not in IMAGE_FORMATS:
        raise ValueError(f"image format {fmt!r}; expected one of {sorted(IMAGE_FORMATS)}")
    from matplotlib import rc_context
    from matplotlib.figure import Figure  # the object API: no pyplot, no GUI backend

    n = len(plot.panels)
    cols = min(plot.columns, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(panel_size[0] * cols, panel_size[1] * rows + 0.5), dpi=dpi, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    colors: dict[str, str] = {}
    for k, panel in enumerate(plot.panels):
        ax = axes[k // cols][k % cols]
        for c in panel.curves:
            color = c.color or colors.setdefault(c.label, PALETTE[len(colors) % len(PALETTE)])
            if c.kind == "points":
                ax.plot(c.x, c.y, linestyle="none", marker="o", markersize=4, color=color, label=c.label)
            else:
                ax.plot(c.x, c.y, linestyle="--" if c.kind == "dashed" else "-", linewidth=1.2,
                        color=color, label=c.label)
        if panel.xlog:
            ax.set_xscale("log")
        if panel.ylog:
            ax.set_yscale("log")
        ax.set_title(panel.title, fontsize=9)
        ax.set_xlabel(panel.xlabel, fontsize=8)
        ax.set_ylabel(panel.ylabel, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.3, alpha=0.6)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    handles, labels = [], []
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels and not lab.startswith("_"):
                handles.append(h)
                labels.append(lab)
    if handles and len(labels) <= 24:
        _fitting_legend(fig, handles, labels)
    fig.suptitle(plot.title, fontsize=10)
    buf = io.BytesIO()
    # SVG text stays text (editable and searchable in a paper's figure), and no date: same plot, same bytes
    with rc_context({"svg.fonttype": "none", "svg.hashsalt": "lsdp-studio"}):
        fig.savefig(buf, format=fmt, metadata={"Date": None} if fmt == "svg" else None)
    return buf.getvalue()


def _fitting_legend(fig: Any, handles: list[Any], labels: list[str], *, max_cols: int = 5) -> Any:
    """The figure legend below the panels, with as many columns (≤ ``max_cols``)
    as fit the figure's width: a legend wider than the figure is cut at both
    sides (the ranking path's ``#10 feature 3`` labels were)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()  # measures text; the real canvas is chosen by savefig
    width = fig.get_figwidth() * fig.dpi
    legend = None
    for ncols in range(min(len(labels), max_cols), 0, -1):
        if legend is not None:
            legend.remove()
        legend = fig.legend(handles, labels, loc="outside lower center", ncols=ncols, fontsize=7, frameon=False)
        if legend.get_window_extent(renderer).width <= 0.98 * width:
            break
    return legend


# --------------------------------------------------------------------------- builders


def joint_plot(
    t: ArrayLike,
    joint_names: Sequence[str],
    series: Sequence[tuple[Any, ...]],
    *,
    derivative: int = 0,
    title: str | None = None,
    columns: int = 2,
) -> Plot:
    """The per-joint plot (the paper's Figure 3): one panel per joint, one curve per series.

    Parameters
    ----------
    t : array_like, shape (M,)
        Times [s], shared by all series.
    joint_names : sequence of str, length n
    series : sequence of (label, values[, color[, kind]])
        ``values`` of shape (M, n): the demonstration, a primitive, a ghost…
        in units of ``derivative`` (rad, rad/s, rad/s²); ``color`` a
        matplotlib colour (default: :data:`PALETTE` in order), ``kind`` as in
        :class:`Curve` (default ``"line"``). A series keeps its colour in
        every panel.
    derivative : {0, 1, 2}
        What the values are: positions, velocities or accelerations.
    title : str, optional
        Default "Joint positions" / "Joint velocities" / "Joint accelerations".
    columns : int
        Panels per row of the image.
    """
    if derivative not in _QUANTITY:
        raise ValueError(f"derivative {derivative!r}; expected 0, 1 or 2")
    word, unit = _QUANTITY[derivative]
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    names = [str(n) for n in joint_names]
    curves_per_joint: list[list[Curve]] = [[] for _ in names]
    for k, item in enumerate(series):
        label, values = str(item[0]), np.asarray(item[1], dtype=np.float64)
        color = (item[2] if len(item) > 2 else None) or PALETTE[k % len(PALETTE)]
        kind = item[3] if len(item) > 3 else "line"
        if values.ndim == 1:
            values = values[:, None]
        if values.shape != (tt.size, len(names)):
            raise ValueError(f"series {label!r}: shape {values.shape}; expected ({tt.size}, {len(names)}) "
                             "= (times, joints)")
        for j in range(len(names)):
            curves_per_joint[j].append(Curve(label, tt, values[:, j], color=color, kind=kind))
    panels = [Panel(title=name, xlabel="t [s]", ylabel=f"{word} [{unit}]", curves=cs)
              for name, cs in zip(names, curves_per_joint)]
    return Plot(title=title or f"Joint {word}s", panels=panels, columns=columns)


def ranking_path_plot(ranking: Any, *, top: int | None = None) -> Plot:
    """The regularisation path: ‖θ_j(λ1)‖₂ of each feature against ‖θ‖₂₁ / max.

    Parameters
    ----------
    ranking : app.core.rank.ranking.Ranking or its ``to_dict()``
        Needs ``order``, ``x_norm`` (L,) and ``curves`` (k, L).
    top : int, optional
        Draw only the ``top`` best-ranked features (all by default).

    Curves are labelled ``#rank feature j`` in rank order.
    """
    get = ranking.get if isinstance(ranking, Mapping) else (lambda key, default=None: getattr(ranking, key, default))
    order = [int(i) for i in get("order", [])]
    x = np.asarray(get("x_norm", []), dtype=np.float64)
    curves = np.asarray(get("curves", []), dtype=np.float64)
    if curves.ndim != 2 or curves.shape[1] != x.size:
        raise ValueError(f"ranking: curves of shape {curves.shape} and x_norm of {x.size} points; "
                         "expected curves (features, points)")
    shown = order if top is None else order[: max(0, int(top))]
    cs = [Curve(f"#{r + 1} feature {j}", x, curves[j], color=PALETTE[r % len(PALETTE)]) for r, j in enumerate(shown)]
    source = str(get("source", "") or "")
    return Plot(title="Ranking path" + (f" ({source})" if source else ""),
                panels=[Panel("Regularisation path", "‖θ‖₂₁ / max", "‖θ_j‖₂", cs)])


def tradeoff_plot(
    points: Sequence[Mapping[str, Any]],
    frontier: Any | None = None,
    *,
    title: str = "Trade-off and frontier",
) -> Plot:
    """Residual norm against acceleration norm of runs, over the frontier.

    Parameters
    ----------
    points : sequence of mapping
        One per run: ``label``, ``residual_norm`` [rad], ``acceleration_norm``
        [rad/s²], optional ``color``. Runs sharing a label (e.g. a method)
        become one series.
    frontier : app.core.evaluate.frontier.FrontierCurve or mapping, optional
        ``residual`` and ``acceleration`` arrays: the least acceleration any
        trajectory can have at each residual, drawn as a line under the points.
    """
    by_label: dict[str, list[tuple[float, float]]] = {}
    colors: dict[str, str | None] = {}
    for p in points:
        label = str(p.get("label", "run"))
        by_label.setdefault(label, []).append((float(p["residual_norm"]), float(p["acceleration_norm"])))
        colors.setdefault(label, p.get("color"))
    curves: list[Curve] = []
    if frontier is not None:
        get = frontier.get if isinstance(frontier, Mapping) else (lambda key: getattr(frontier, key))
        fr, fa = np.asarray(get("residual"), dtype=np.float64), np.asarray(get("acceleration"), dtype=np.float64)
        keep = np.isfinite(fr) & np.isfinite(fa) & (fa > 0)
        curves.append(Curve("frontier (least acceleration)", fr[keep], fa[keep], color="#444444"))
    for k, (label, xy) in enumerate(by_label.items()):
        arr = np.asarray(xy, dtype=np.float64)
        curves.append(Curve(label, arr[:, 0], arr[:, 1], color=colors[label] or PALETTE[k % len(PALETTE)],
                            kind="points"))
    return Plot(title=title, panels=[Panel(title, "residual norm ‖q − q̂‖_F [rad]",
                                           "acceleration norm ‖q̈‖_F [rad/s²]", curves, ylog=True)])


# --------------------------------------------------------------------------- runs table

#: (column title, key, digits) of the numeric columns of the runs table.
_METRICS: tuple[tuple[str, str, int], ...] = (
    ("parameters", "n_parameters", 1),
    ("vel. norm", "velocity_norm", 1),
    ("acc. norm", "acceleration_norm", 1),
    ("res. norm", "residual_norm", 3),
    ("frontier ratio", "frontier_ratio", 3),
    ("time [s]", "time", 3),
)
_TEXT = (("run", "label"), ("method", "method"), ("demonstrations", "demonstrations"),
         ("λ1", "lambda1"), ("λ2", "lambda2"))


def _mean_std(row: Mapping[str, Any], key: str) -> tuple[float, float] | None:
    """(mean, std) of a metric: ``<key>_mean``/``<key>_std`` (compare rows) or ``<key>`` (a run)."""
    if f"{key}_mean" in row and row[f"{key}_mean"] is not None:
        return float(row[f"{key}_mean"]), float(row.get(f"{key}_std") or 0.0)
    if key in row and row[key] is not None:
        v = row[key]
        if isinstance(v, Sequence) and not isinstance(v, str):
            a = np.asarray(v, dtype=np.float64)
            return float(a.mean()), float(a.std())
        return float(v), 0.0
    return None


def runs_table_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The runs table as CSV: text columns, then ``<metric>`` and ``<metric>_std`` per metric.

    Rows are mappings with any of ``label``, ``method``, ``demonstrations``,
    ``lambda1``, ``lambda2`` and the metrics ``n_parameters``,
    ``velocity_norm``, ``acceleration_norm``, ``residual_norm``,
    ``frontier_ratio``, ``time`` — each a value, a list of per-demonstration
    values, or ``<metric>_mean`` / ``<metric>_std`` (rows of
    :func:`app.core.evaluate.compare.compare`). Units: rad, rad/s, rad/s², s.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    header = [key for _, key in _TEXT]
    for _, key, _d in _METRICS:
        header += [key, f"{key}_std"]
    w.writerow(header)
    for row in rows:
        out = ["" if row.get(key) is None else str(row.get(key)) for _, key in _TEXT]
        for _, key, _d in _METRICS:
            ms = _mean_std(row, key)
            out += ["", ""] if ms is None else [_fmt(ms[0]), _fmt(ms[1])]
        w.writerow(out)
    return buf.getvalue()


_LATEX_SPECIAL = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                  "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}",
                  "±": r"$\pm$", "×": r"$\times$", "λ": r"$\lambda$"}


def _latex(text: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in str(text))


def _pm(ms: tuple[float, float] | None, digits: int) -> str:
    if ms is None or not math.isfinite(ms[0]):
        return "--"
    mean, std = ms
    return f"{mean:.{digits}f}" if std == 0 or not math.isfinite(std) else f"{mean:.{digits}f} $\\pm$ {std:.{digits}f}"


def runs_table_latex(rows: Sequence[Mapping[str, Any]], *, caption: str | None = None) -> str:
    """The runs table in the layout of the paper's Table 1, as a LaTeX ``table``.

    Columns: method (the run's ``label``, else ``method``), parameters (the
    row's ``parameters`` text when given, e.g. ``"9.4 ± 0.5 × 7"``, else
    ``n_parameters``), acceleration norm and residual norm, each ``mean ±
    std`` over demonstrations. Text is escaped for LaTeX; ``booktabs`` rules.
    """
    lines = [r"\begin{table}[t]", r"\centering", r"\begin{tabular}{lccc}", r"\toprule",
             r"Method & Parameters & Acc.\ norm [rad/s$^2$] & Res.\ norm [rad] \\", r"\midrule"]
    for row in rows:
        name = row.get("label") or row.get("method") or "run"
        params = row.get("parameters")
        ptext = _latex(params) if isinstance(params, str) and params else _pm(_mean_std(row, "n_parameters"), 1)
        lines.append(f"{_latex(name)} & {ptext} & {_pm(_mean_std(row, 'acceleration_norm'), 2)} & "
                     f"{_pm(_mean_std(row, 'residual_norm'), 3)} \\\\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if caption:
        lines.append(f"\\caption{{{_latex(caption)}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"
