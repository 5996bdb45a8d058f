"""Acting on the ranking (the lower part of the Ranking tab).

Three sections under the path plot and the ranked list of
:mod:`app.ui.ranking.panel`, all built on :mod:`app.core.rank.topk` and
:mod:`app.core.evaluate.stability` (the UI does no numerics itself):

- **Keep top k**: an order chooser ("entry", the paper's, or "contribution",
  backward elimination), a checkbox and a slider k. While the box is ticked
  the ghost and the joint plots show the primitive re-expressed with its k
  best features (θ re-fitted to the run's demonstration(s), or to the full
  primitive's own trajectory for an uploaded model), with its residual and
  acceleration norms; beside it the curve "residual against k" for both
  orders and, where trying every subset is cheap, the exhaustive best.
  "Download top-k model" sends the kept primitive as a model file.
- **Perturb**: for the feature selected above, the family of movements from
  moving its θ row by s standard deviations (s evenly in ± n, the standard
  deviation from a residual block bootstrap of θ,
  :func:`app.core.evaluate.perturb.theta_std`): their racket paths in the 3D
  scene, the selected joint's curves in a plot, and the robot's limits
  checked on every member.
- **Ranking stability**: runs the "ranking-stability" job in the worker
  (progress bar), then plots how often the feature at each rank lands in the
  top k and how often the top-s set is the same, with the verdict. A shown
  primitive that carries ``ranking.stability`` shows it at once.
"""

from __future__ import annotations

import html
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from app.ui.common.plots import PLOT_PADDING

if TYPE_CHECKING:  # pragma: no cover
    from app.core import Primitive

__all__ = ["RankingTools", "curve_plot_arrays", "stability_plot_arrays", "family_colors", "problem_for_run"]

_ORDERS = {"entry (paper: path entry)": "entry", "contribution (backward elimination)": "contribution"}
_MODES = {"re-fit each resample": "refit", "features fixed": "fixed"}
_EXHAUSTIVE_CAP = 5000  # subsets per k tried for the "exhaustive best" curve
#: Per run (id, hash of its θ): the keep-top-k problem, orders, residual curves, exhaustive
#: best subsets and θ spread, computed once (0.4–0.75 s for a serve) and reused when the run
#: is shown again, in any tab; at most this many runs, oldest dropped first.
_ANALYSIS_CACHE: dict[tuple[int, int], tuple] = {}
_ANALYSIS_LOCK = threading.Lock()
_ANALYSIS_CACHE_SIZE = 16
_LARGEST = "largest change"


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


# --------------------------------------------------------------------------- data (pure)


def problem_for_run(store: Any, run_id: int | None, primitive: Primitive) -> Any:
    """The :class:`~app.core.rank.topk.SubsetProblem` of ``primitive`` on its run's demonstrations.

    Falls back to the primitive's own trajectory when the run or its
    demonstrations are gone, or do not match the primitive (an uploaded model).
    """
    from app.core.rank.topk import subset_problem
    from app.jobs.ranking import stability_inputs

    demos = []
    if run_id is not None:
        try:
            ids = list(store.get_run(int(run_id)).demo_ids)
            demos = [store.get_demonstration(i) for i in ids]
        except Exception:
            demos = []
    if demos and len(demos) == primitive.n_demos and all(
            tuple(d.joint_names) == tuple(primitive.joint_names) for d in demos):
        try:
            t, qs = stability_inputs(primitive, demos)
            return subset_problem(primitive, t, qs)
        except ValueError:
            pass
    return subset_problem(primitive)


def curve_plot_arrays(curves: dict[str, Any], best: np.ndarray, k: int) -> tuple[list[np.ndarray], list[dict]]:
    """uPlot data/series: residual against k for both orders, the exhaustive best, a marker at ``k``."""
    entry = curves["entry"]
    x = entry.k[1:].astype(float)
    marker = np.full(x.size, np.nan)
    chosen = curves.get("_chosen", "entry")
    if 1 <= k <= x.size:
        marker[k - 1] = curves[chosen].residual[k]
    data = [x, entry.residual[1:], curves["contribution"].residual[1:], best, marker]
    series = [
        {"label": "k"},
        {"label": "entry order", "stroke": "#1f77b4", "width": 1.5},
        {"label": "contribution order", "stroke": "#d62728", "width": 1.5, "dash": (5.0, 3.0)},
        {"label": "best k (every subset)", "stroke": "#7f7f7f", "width": 1.0, "dash": (2.0, 3.0),
         "points": {"show": True, "size": 4}},
        {"label": f"kept ({chosen})", "stroke": "#000000", "width": 0, "points": {"show": True, "size": 9}},
    ]
    return data, series


def stability_plot_arrays(st: dict[str, Any]) -> tuple[list[np.ndarray], list[dict]]:
    """uPlot data/series of a ``ranking.stability`` dict: per rank, in-top-k frequency and set agreement [%]."""
    ref = [int(i) for i in (st.get("reference") or range(len(st["top_k_frequency"])))]
    freq = np.asarray(st["top_k_frequency"], float)
    x = np.arange(1, len(ref) + 1, dtype=float)
    data = [x, 100.0 * freq[ref], 100.0 * np.asarray(st["set_agreement"], float),
            np.full(x.size, 100.0 * 0.9)]
    series = [
        {"label": "rank"},
        {"label": f"feature at this rank in the top {st['top_k']} [%]", "stroke": "#1f77b4", "width": 0,
         "points": {"show": True, "size": 8}, "fill": "rgba(31,119,180,0.15)"},
        {"label": "same top-s set [%]", "stroke": "#2ca02c", "width": 1.5},
        {"label": "stable (90 %)", "stroke": "#adb5bd", "width": 1, "dash": (4.0, 4.0)},
    ]
    return data, series


def family_colors(scales: np.ndarray) -> list[tuple[int, int, int]]:
    """Blue (−) through the ghost's blue (0) to red (+) for the members of a family."""
    s = np.asarray(scales, float)
    top = max(float(np.max(np.abs(s))), 1e-12)
    out = []
    for v in s / top:
        if v < 0:
            out.append((int(40 - 40 * v), int(120 + 80 * v), 255))
        else:
            out.append((int(40 + 200 * v), int(120 - 80 * v), int(255 - 215 * v)))
    return out


# --------------------------------------------------------------------------- the sections


class RankingTools:
    """Keep top k, perturb and stability for the primitive the Ranking tab shows.

    Parameters
    ----------
    view : app.ui.common.view.ClientView
        The tab's view (``gui``, ``store``, ``jobs``, ``robot``, ``ctx``, ``target``,
        ``show_primitive``, ``notify``, ``guard``, ``atomic``, ``client``).

    Notes
    -----
    Public methods are what the widgets call (tests call them directly):
    :meth:`show`, :meth:`set_keep`, :meth:`set_order`, :meth:`set_k`,
    :meth:`select_feature`, :meth:`set_perturb`, :meth:`start_stability`.
    """

    def __init__(self, view: Any) -> None:
        self.view = view
        self._lock = threading.RLock()
        self._busy = False
        self.primitive: Primitive | None = None
        self.run_id: int | None = None
        self.problem: Any = None
        self.orders: dict[str, list[int]] = {}
        self.curves: dict[str, Any] = {}
        self.best: np.ndarray = np.zeros(0)
        self.kept: Primitive | None = None
        self.std: Any = None
        self.feature: int | None = None
        self.family: Any = None
        self.stability_run: int | None = None
        self.stability: dict[str, Any] | None = None
        self._unsubscribe = None
        gui = view.gui
        guard = view.guard

        with gui.add_folder("Keep top k", expand_by_default=True):
            self.order = gui.add_dropdown("Order", tuple(_ORDERS), initial_value=next(iter(_ORDERS)),
                                          hint="Which order 'Keep top k' follows: the paper's (by entry λ1 "
                                               "along the path) or by contribution (backward elimination "
                                               "on the re-fitted residual).")
            self.keep = gui.add_checkbox("Keep top k", False, disabled=True,
                                         hint="Show the primitive re-expressed with its k best features "
                                              "(θ re-fitted) as the ghost and on the joint plots.")
            self.k = gui.add_slider("k", min=1, max=2, step=1, initial_value=1, disabled=True,
                                    hint="Features kept.")
            self.keep_line = gui.add_markdown("")
            self.curve_plot = gui.add_uplot(
                data=(np.array([1.0, 2.0]), np.array([np.nan, np.nan])),
                series=({"label": "k"}, {"label": "–", "stroke": "#adb5bd"}),
                title="residual against k", legend={"show": True}, aspect=1.6, visible=False, padding=PLOT_PADDING,
                scales={"x": {"time": False}, "y": {"distr": 3}},
                axes=({"label": "features kept k"}, {"label": "‖q − q̂‖_F [rad]"}),
            )
            self.download = gui.add_button("Download top-k model", disabled=True)
        with gui.add_folder("Perturb a feature", expand_by_default=False):
            self.perturb = gui.add_checkbox("Perturb selected feature", False, disabled=True,
                                            hint="The family of movements from moving the selected "
                                                 "feature's θ by ± n standard deviations.")
            self.n_std = gui.add_slider("± std", min=0.5, max=4.0, step=0.5, initial_value=2.0)
            self.joint = gui.add_dropdown("Family on joint", (_LARGEST,), initial_value=_LARGEST)
            self.perturb_line = gui.add_markdown("*Select a feature above.*")
            self.family_plot = gui.add_uplot(
                data=(np.array([0.0, 1.0]), np.array([np.nan, np.nan])),
                series=({"label": "t [s]"}, {"label": "–", "stroke": "#adb5bd"}),
                title="perturbed movements", legend={"show": False}, aspect=1.8, visible=False, padding=PLOT_PADDING,
                scales={"x": {"time": False}},
            )
        with gui.add_folder("Ranking stability", expand_by_default=True):
            self.resamples = gui.add_number("resamples", 50, min=5, max=1000, step=1)
            self.mode = gui.add_dropdown("resample fit", tuple(_MODES), initial_value=next(iter(_MODES)))
            self.top_k = gui.add_number("top k", 3, min=1, max=50, step=1)
            self.stab_button = gui.add_button("Ranking stability", disabled=True)
            self.stab_progress = gui.add_progress_bar(0.0, animated=False, visible=False)
            self.verdict = gui.add_markdown("")
            self.stab_plot = gui.add_uplot(
                data=(np.array([1.0, 2.0]), np.array([np.nan, np.nan])),
                series=({"label": "rank"}, {"label": "–", "stroke": "#adb5bd"}),
                title="ranking stability", legend={"show": True}, aspect=1.6, visible=False, padding=PLOT_PADDING,
                scales={"x": {"time": False}, "y": {"range": (0.0, 105.0)}},
                axes=({"label": "rank / top s"}, {"label": "% of resamples"}),
            )

        self.order.on_update(guard(lambda _e: self._if_idle(lambda: self.set_order(self._order_kind()))))
        self.keep.on_update(guard(lambda _e: self._if_idle(lambda: self.set_keep(bool(self.keep.value)))))
        self.k.on_update(guard(lambda _e: self._if_idle(lambda: self.set_k(int(self.k.value)))))
        self.download.on_click(guard(self._on_download, title="Not downloaded"))
        self.perturb.on_update(guard(lambda _e: self._if_idle(lambda: self.set_perturb(bool(self.perturb.value)))))
        self.n_std.on_update(guard(lambda _e: self._if_idle(self._refresh_family)))
        self.joint.on_update(guard(lambda _e: self._if_idle(self._draw_family_plot)))
        self.stab_button.on_click(guard(lambda e: self.start_stability(client=e.client), title="Not started"))
        if view.jobs is not None:
            self._unsubscribe = view.jobs.subscribe(self._on_event)

    # ------------------------------------------------------------------ helpers
    def _if_idle(self, fn: Any) -> None:
        if not self._busy:
            fn()

    def _set_quietly(self, handle: Any, **values: Any) -> None:
        with self._lock:
            self._busy = True
            try:
                for key, value in values.items():
                    setattr(handle, key, value)
            finally:
                self._busy = False

    def _order_kind(self) -> str:
        return _ORDERS.get(str(self.order.value), "entry")

    # ------------------------------------------------------------------ showing a primitive
    def show(self, run_id: int | None, primitive: Primitive | None) -> None:
        """Fill the sections for ``primitive`` (None or a DMP: disable them)."""
        self.clear_family()
        with self._lock:
            self.primitive, self.run_id = primitive, run_id
            self.problem, self.kept, self.std, self.feature, self.family = None, None, None, None, None
            self.orders, self.curves, self.best = {}, {}, np.zeros(0)
            self.stability = None
        ok = primitive is not None and primitive.method != "dmp" and primitive.n_features > 0
        self._set_quietly(self.keep, value=False, disabled=not ok)
        self._set_quietly(self.perturb, value=False, disabled=True)
        self.download.disabled = True
        self.stab_button.disabled = not ok or run_id is None or self.view.jobs is None
        self.stab_progress.visible = False
        if not ok:
            self.keep_line.content = "" if primitive is None else "*No RBF features to keep (a DMP).*"
            self.curve_plot.visible = False
            self.perturb_line.content = "*Select a feature above.*"
            self.verdict.content = ""
            self.stab_plot.visible = False
            return
        from app.core.evaluate.perturb import theta_std
        from app.core.rank.topk import best_subset, feature_order, residual_curve

        key = None if run_id is None else (
            int(run_id), hash(np.ascontiguousarray(primitive.theta, dtype=float).tobytes()))
        with _ANALYSIS_LOCK:
            hit = _ANALYSIS_CACHE.get(key) if key is not None else None
        if hit is not None:  # a run shown again: its analysis does not change
            pr, orders, curves, best, std = hit
        else:
            pr = problem_for_run(self.view.store, run_id, primitive)
            orders = {kind: feature_order(pr, kind) for kind in ("entry", "contribution")}
            curves = {kind: residual_curve(pr, o, kind) for kind, o in orders.items()}
            K = pr.n_features
            best = np.full(K, np.nan)
            for s in range(1, K + 1):
                fit = best_subset(pr, s, max_subsets=_EXHAUSTIVE_CAP)
                if fit is not None:
                    best[s - 1] = fit.residual_norm
            std = theta_std(primitive, pr.t, pr.qs) if pr.target == "demonstrations" else \
                theta_std(primitive, None, None)
            if key is not None:
                with _ANALYSIS_LOCK:
                    _ANALYSIS_CACHE[key] = (pr, orders, curves, best, std)
                    while len(_ANALYSIS_CACHE) > _ANALYSIS_CACHE_SIZE:
                        _ANALYSIS_CACHE.pop(next(iter(_ANALYSIS_CACHE)))
        K = pr.n_features
        with self._lock:
            self.problem, self.orders, self.curves, self.best, self.std = pr, orders, curves, best, std
        k0 = min(3, K)
        self._set_quietly(self.k, min=1, max=max(K, 2), value=k0, disabled=False)
        names = tuple(f"q{i + 1} {n}" for i, n in enumerate(primitive.joint_names))
        self._set_quietly(self.joint, options=(_LARGEST, *names), value=_LARGEST)
        self._describe_keep()
        self._draw_curve()
        self.curve_plot.visible = True
        self.perturb_line.content = "*Select a feature above to perturb it.*"
        st = (primitive.ranking or {}).get("stability")
        if isinstance(st, dict):
            self._show_stability(st)
        else:
            self.verdict.content = ("*Not assessed yet: **Ranking stability** recomputes the ranking on "
                                    "resampled data in the worker.*" if run_id is not None else
                                    "*An uploaded model: stability needs its demonstrations (train it here).*")
            self.stab_plot.visible = False

    # ------------------------------------------------------------------ keep top k
    def set_order(self, kind: str) -> None:
        """Follow the ``kind`` order ("entry" or "contribution")."""
        label = next(lab for lab, v in _ORDERS.items() if v == kind)
        if str(self.order.value) != label:
            self._set_quietly(self.order, value=label)
        self._apply()

    def set_keep(self, on: bool) -> None:
        """Tick/untick "Keep top k": the ghost shows the kept primitive or the full one."""
        if bool(self.keep.value) != bool(on):
            self._set_quietly(self.keep, value=bool(on))
        self._apply()

    def set_k(self, k: int) -> None:
        """Keep the ``k`` best features (ghost and plots update at once when "Keep top k" is ticked)."""
        if int(self.k.value) != int(k):
            self._set_quietly(self.k, value=int(k))
        self._apply()

    def _apply(self) -> None:
        from app.core.rank.topk import keep_top_k

        with self._lock:
            pr, prim, run_id = self.problem, self.primitive, self.run_id
            if pr is None or prim is None:
                return
            kind = self._order_kind()
            k = int(np.clip(int(self.k.value), 1, pr.n_features))
            on = bool(self.keep.value)
            kept = keep_top_k(pr, k, self.orders[kind], metrics=False, path=False, order_kind=kind) if on else None
            was_kept, self.kept = self.kept is not None, kept
        if kept is not None or was_kept:  # unticked and not kept before: the full one is shown already
            self.view.show_primitive(kept if kept is not None else prim, run_id=run_id)
        self.download.disabled = kept is None
        self._describe_keep()
        self._draw_curve()

    def _describe_keep(self) -> None:
        with self._lock:
            pr, kept, curves = self.problem, self.kept, self.curves
        if pr is None:
            return
        kind = self._order_kind()
        k = int(self.k.value)
        c = curves[kind]
        full = c.residual[-1]
        target = "its demonstration(s)" if pr.target == "demonstrations" else \
            "the full primitive's own trajectory (no demonstration at hand)"
        order = " ".join(str(f) for f in self.orders[kind][:k])
        state = "shown as the ghost" if kept is not None else "tick **Keep top k** to show it"
        self.keep_line.content = (
            f"Top **{k}** of {pr.n_features} ({kind} order: features {_esc(order)}): residual "
            f"**{c.residual[k]:.3g}** rad (all {pr.n_features}: {full:.3g}), acceleration "
            f"**{c.acceleration[k]:.4g}** rad/s², θ re-fitted to {target}; {state}.")

    def _draw_curve(self) -> None:
        with self._lock:
            curves = dict(self.curves)
            best = self.best
        if not curves:
            return
        curves["_chosen"] = self._order_kind()
        data, series = curve_plot_arrays(curves, best, int(self.k.value))
        with self.view.atomic():
            self.curve_plot.series = tuple(series)  # type: ignore[assignment]
            self.curve_plot.data = tuple(data)  # type: ignore[assignment]

    def _on_download(self, event: Any) -> None:
        from app.core.rank.topk import keep_top_k

        with self._lock:
            pr, prim, run_id = self.problem, self.primitive, self.run_id
        if pr is None or prim is None:
            raise ValueError("no primitive shown")
        kind = self._order_kind()
        k = int(self.k.value)
        kept = keep_top_k(pr, k, kind)
        name = f"run{run_id if run_id is not None else ''}-top{k}-{kind}.json"
        client = event.client if event is not None else self.view.client
        if client is None:
            raise ValueError("no browser to send the file to")
        client.send_file_download(name, (kept.to_json(indent=2) + "\n").encode("utf-8"), save_immediately=True)

    # ------------------------------------------------------------------ perturb
    def select_feature(self, feature: int | None) -> None:
        """The feature selected in the ranked list (None: none)."""
        with self._lock:
            self.feature = feature if self.std is not None else None
        self._set_quietly(self.perturb, disabled=self.feature is None)
        if self.feature is None:
            self.clear_family()
            self._set_quietly(self.perturb, value=False)
            self.perturb_line.content = "*Select a feature above to perturb it.*"
            return
        if bool(self.perturb.value):
            self._refresh_family()
        else:
            self.perturb_line.content = (f"Feature {self.feature}: tick **Perturb selected feature** to see "
                                         f"the movements ± {float(self.n_std.value):g} std of its θ produce.")

    def set_perturb(self, on: bool) -> None:
        """Show (or hide) the perturbation family of the selected feature."""
        if bool(self.perturb.value) != bool(on):
            self._set_quietly(self.perturb, value=bool(on))
        if on:
            self._refresh_family()
        else:
            self.clear_family()

    def _refresh_family(self) -> None:
        from app.core.evaluate.perturb import perturb_family

        with self._lock:
            prim, std, feature = self.primitive, self.std, self.feature
        if prim is None or std is None or feature is None or not bool(self.perturb.value):
            return
        limits = None
        robot = self.view.robot
        try:
            _, limits, _ = robot.limits_for(prim.joint_names, "primitive")
        except Exception:
            limits = None
        fam = perturb_family(prim, int(feature), std, n_std=float(self.n_std.value), steps=5, limits=limits)
        with self._lock:
            self.family = fam
        self._draw_family_scene(fam)
        self._draw_family_plot()
        parts = []
        for s, rep in zip(fam.scales, fam.reports):
            if rep is None:
                parts.append(f"{s:+g} σ: not checked")
            elif rep.ok:
                parts.append(f"{s:+g} σ ✓")
            else:
                parts.append(f"{s:+g} σ ✗ {_esc(rep.violations[0])}")
        head = (f"Feature {feature}: θ ± {float(self.n_std.value):g} std (std: {_esc(fam.std_source)}). "
                + ("**All within the robot's limits.**" if fam.all_ok and limits else
                   "**Limits not checked** (robot limits unknown)." if not limits else
                   "**Some members exceed the robot's limits:**"))
        self.perturb_line.content = head + "<br/>" + "<br/>".join(parts)

    def _member_paths(self, fam: Any) -> list[np.ndarray]:
        from app.ui.common.clips import evaluate_on

        prim = fam.primitives[0]
        t = np.linspace(0.0, prim.t_end - prim.t_start, 200)
        col = 0
        paths = []
        for m in fam.primitives:
            q, _ = evaluate_on(m, t, col, self.view.robot)
            paths.append(np.asarray(self.view.robot.fk_path(q), float))
        return paths

    def _draw_family_scene(self, fam: Any) -> None:
        try:
            paths = self._member_paths(fam)
        except Exception:
            return
        segs = np.concatenate([np.stack([p[:-1], p[1:]], axis=1) for p in paths], axis=0)
        cols = np.concatenate([np.tile(np.asarray(c, np.uint8)[None, None, :], (len(p) - 1, 2, 1))
                               for p, c in zip(paths, family_colors(fam.scales))], axis=0)
        self.view.target.scene.add_line_segments("/traces/ranking_family", segs, cols, thickness=0.004)

    def clear_family(self) -> None:
        """Remove the family from the scene and the plot."""
        with self._lock:
            self.family = None
        try:
            self.view.target.scene.add_line_segments(
                "/traces/ranking_family", np.zeros((1, 2, 3)), (0, 0, 0), thickness=0.001, visible=False)
        except Exception:
            pass
        self.family_plot.visible = False

    def _draw_family_plot(self) -> None:
        with self._lock:
            fam, prim = self.family, self.primitive
        if fam is None or prim is None:
            self.family_plot.visible = False
            return
        t = np.linspace(prim.t_start, prim.t_end, 250)
        qs = np.stack([m.evaluate(t) for m in fam.primitives])          # (S, T, n)
        choice = str(self.joint.value)
        if choice == _LARGEST or not choice.startswith("q"):
            i = int(np.argmax(np.ptp(qs, axis=0).max(axis=0)))
        else:
            i = int(choice.split()[0][1:]) - 1
        data = [t] + [qs[s, :, i] for s in range(qs.shape[0])]
        series = [{"label": "t [s]"}] + [
            {"label": f"{s:+g} σ", "stroke": "rgb({},{},{})".format(*c), "width": 2.2 if s == 0 else 1.2}
            for s, c in zip(fam.scales, family_colors(fam.scales))]
        with self.view.atomic():
            self.family_plot.title = f"q{i + 1} {prim.joint_names[i]} [rad]: feature {fam.feature} perturbed"
            self.family_plot.series = tuple(series)  # type: ignore[assignment]
            self.family_plot.data = tuple(data)  # type: ignore[assignment]
            self.family_plot.visible = True

    # ------------------------------------------------------------------ stability
    def start_stability(self, client: Any = None) -> int:
        """Queue the ranking-stability job for the shown run; returns its run id."""
        from app.jobs.ranking import submit_stability

        with self._lock:
            run_id, prim = self.run_id, self.primitive
        if self.view.jobs is None:
            raise ValueError("no worker: the dashboard runs without a job manager")
        if run_id is None or prim is None:
            raise ValueError("no trained run shown: stability needs the run's demonstrations")
        mode = _MODES.get(str(self.mode.value), "refit")
        if prim.method not in ("lsdp", "clsdp"):
            mode = "fixed"
        stab = submit_stability(self.view.jobs, int(run_id), n_resamples=int(self.resamples.value),
                                top_k=int(self.top_k.value), mode=mode, order=self._order_kind())
        with self._lock:
            self.stability_run = stab
        self.stab_progress.value = 0.0
        self.stab_progress.visible = True
        self.stab_button.disabled = True
        self.verdict.content = f"*Resampling ({int(self.resamples.value)} resamples, run #{stab}) …*"
        return stab

    def _on_event(self, event: dict[str, Any]) -> None:
        with self._lock:
            mine = event.get("run_id") == self.stability_run and self.stability_run is not None
        if not mine:
            return
        kind = event.get("kind")
        if kind == "progress" and event.get("progress") is not None:
            self.stab_progress.value = float(np.clip(event["progress"], 0.0, 100.0))
            return
        if kind not in ("done", "failed", "cancelled"):
            return
        self.stab_progress.visible = False
        self.stab_button.disabled = False
        with self._lock:
            run_id = self.stability_run
            self.stability_run = None
        if kind != "done":
            self.verdict.content = f"*Stability run #{run_id} {kind}: {_esc(event.get('message') or '')}*"
            return
        prim = self.view.store.primitive_for_run(int(run_id))
        st = (prim.ranking or {}).get("stability") if prim is not None else None
        if isinstance(st, dict):
            self._show_stability(st)

    def _show_stability(self, st: dict[str, Any]) -> None:
        data, series = stability_plot_arrays(st)
        with self.view.atomic():
            self.stab_plot.series = tuple(series)  # type: ignore[assignment]
            self.stab_plot.data = tuple(data)  # type: ignore[assignment]
            self.stab_plot.visible = True
        self.verdict.content = (f"**{_esc(st['verdict'])}** ({_esc(st['scheme'])}, {_esc(st['mode'])}, "
                                f"{int(st['n_resamples'])} resamples)")
        with self._lock:  # published last: whoever sees it sees the plot and the verdict too
            self.stability = st

    def close(self) -> None:
        """Unsubscribe from the job manager."""
        if self._unsubscribe is not None:
            try:
                self._unsubscribe()
            except Exception:
                pass
            self._unsubscribe = None
