"""The ranking-stability job: :func:`app.core.evaluate.stability.ranking_stability` in a worker.

A stability run is a run of method ``"ranking-stability"`` whose option
``warm_start_run`` names the run whose primitive is assessed and whose
demonstrations are that primitive's. Its history is one entry per resample
(with ``progress``), and its primitive is the assessed one with the figures
in ``ranking.stability`` (and both orders in ``ranking.entry_order`` /
``ranking.contribution_order``), so the model file keeps them.

Run options: ``n_resamples`` (default 50), ``top_k`` (3), ``mode``
("refit" | "fixed"), ``order`` ("entry" | "contribution"), ``seed`` (0).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.core.model.primitive import Primitive
    from app.jobs.spec import Callback, JobSpec

__all__ = ["METHOD", "StabilityOptions", "RankOptions", "RankResult", "assess_stability", "rank_primitive",
           "fit_ranking_stability", "submit_stability", "stability_inputs"]

#: The job method's name (``BUILTIN_METHODS`` of :mod:`app.jobs.spec`).
METHOD = "ranking-stability"
_OPTIONS = ("n_resamples", "top_k", "mode", "order", "seed")


@dataclass(frozen=True)
class StabilityOptions:
    """How a ranking's stability is assessed (:func:`app.core.evaluate.stability.ranking_stability`).

    Attributes
    ----------
    n_resamples : int
        Resamples of the demonstration(s).
    top_k : int
        The top-k set and order compared.
    mode : str
        "refit" (re-fit warm-started) or "fixed" (features held, path recomputed).
    order : str
        "entry" or "contribution": which order is assessed.
    seed : int or None
        Seed of the resampling.
    """

    n_resamples: int = 50
    top_k: int = 3
    mode: str = "refit"
    order: str = "entry"
    seed: int | None = 0


def assess_stability(prim: Primitive, t: Any, qs: Any, options: StabilityOptions,
                     progress: Callable[[int, int], Any] | None = None) -> Any:
    """The ranking stability of ``prim`` on its data (``t``, ``qs`` from :func:`stability_inputs`)."""
    from app.core.evaluate.stability import ranking_stability

    return ranking_stability(prim, t, qs, n_resamples=options.n_resamples, top_k=options.top_k, mode=options.mode,
                             order=options.order, seed=options.seed, callback=progress)


@dataclass(frozen=True)
class RankOptions:
    """What ``lsdp rank`` asks of a primitive.

    Attributes
    ----------
    order : str
        "entry" (the regularisation path's) or "contribution" (backward elimination).
    top : int or None
        Keep the ``top`` best features (the result's ``model`` is that primitive).
    provenance : bool
        Without ``top``: the result's ``model`` is the primitive with its ranking
        provenance (both orders, the stability figures); False: no model.
    stability : StabilityOptions or None
        Assess the stability of the order (None: not asked).
    """

    order: str = "entry"
    top: int | None = None
    provenance: bool = False
    stability: StabilityOptions | None = None


@dataclass
class RankResult:
    """The ranking of one primitive on its data.

    Attributes
    ----------
    problem : SubsetProblem
        The re-fit problem (``target``: what the top-k re-fits are scored against).
    order : list of int
        The features, best first.
    curve : ResidualCurve
        The residual of the top-k re-fit for every k.
    report : dict
        Top vs last features of both orders (:func:`app.core.rank.topk.order_report`).
    stability : Stability or None
    model : Primitive or None
        The kept top-k primitive, or the primitive with its ranking provenance.
    """

    problem: Any
    order: list[int]
    curve: Any
    report: dict[str, Any]
    stability: Any = None
    model: Any = None
    notes: list[str] = field(default_factory=list)


def rank_primitive(prim: Primitive, t: Any, qs: Any, options: RankOptions,
                   progress: Callable[[int, int], Any] | None = None) -> RankResult:
    """Rank ``prim``'s features on its data (``qs`` None: on its own trajectory), as ``options`` ask."""
    from dataclasses import replace

    from app.core.rank.topk import feature_order, keep_top_k, order_report, residual_curve, subset_problem

    pr = subset_problem(prim, t, qs)
    order = feature_order(pr, options.order)
    curve = residual_curve(pr, order, options.order)
    report = order_report(pr, min(3, prim.n_features))
    stability = None if options.stability is None else assess_stability(prim, pr.t, qs, options.stability, progress)
    model = None
    if options.top is not None:
        model = keep_top_k(pr, options.top, options.order)
        if stability is not None:
            model.notes.append(f"ranking stability of the full model: {stability.verdict}")
    elif options.provenance:
        ranking = dict(prim.ranking or {})
        entry_pos = {int(f): i for i, f in enumerate(ranking.get("order", []))}
        lam = ranking.get("entry_lambda1", [])
        ranking.update({
            "order": order, "order_kind": options.order,
            "entry_lambda1": [float(lam[entry_pos[f]]) if f in entry_pos and entry_pos[f] < len(lam)
                              else 0.0 for f in order],
            "entry_order": report["entry"]["order"], "contribution_order": report["contribution"]["order"],
        })
        if stability is not None:
            ranking["stability"] = stability.to_dict()
        model = replace(prim, ranking=ranking)
    return RankResult(pr, order, curve, report, stability, model)


def stability_inputs(prim: Primitive, demos: Sequence[Any]) -> tuple[Any, Any]:
    """(t, q) for one demonstration or (t, [q…]) for cLSDP, on the grid the primitive was fitted on.

    Demonstrations of different lengths are resampled in normalised time onto
    the longest one's grid, as :class:`~app.core.lsdp.CoupledLSDP` does.
    """
    import numpy as np

    from app.core.lsdp import resample_normalised

    if not demos:
        raise ValueError("the ranking-stability job needs the primitive's demonstrations")
    if prim.coupling == "joint":
        d = demos[0]
        return np.asarray(d.t, float) - float(d.t[0]) + prim.t_start, np.asarray(d.q, float)
    ref = max(demos, key=lambda d: len(d.t))
    t = np.asarray(ref.t, float) - float(ref.t[0]) + prim.t_start
    qs = [np.asarray(d.q, float) if len(d.t) == len(t) else resample_normalised(t, np.asarray(d.t, float),
                                                                                   np.asarray(d.q, float))
          for d in demos]
    return t, qs


def fit_ranking_stability(spec: JobSpec, callback: Callback) -> Primitive:
    """Job method ``"ranking-stability"`` (module docstring)."""
    from dataclasses import replace

    from app.core.rank.topk import contribution_order, feature_order, subset_problem

    prim = spec.warm_start()
    if prim is None:
        raise ValueError(f"run {spec.run_id}: option 'warm_start_run' must name the run whose primitive "
                         "is assessed (it has none)")
    unknown = sorted(set(spec.options) - set(_OPTIONS))
    if unknown:
        raise ValueError(f"run {spec.run_id}: unknown option(s) {unknown} (accepted: {', '.join(_OPTIONS)})")
    if prim.n_demos != len(spec.demos):
        raise ValueError(f"run {spec.run_id}: the primitive encodes {prim.n_demos} demonstration(s), "
                         f"the run has {len(spec.demos)}")
    t, qs = stability_inputs(prim, spec.demos)
    opts = spec.options
    start = time.perf_counter()
    k = prim.n_features

    def progress(done: int, total: int) -> bool:
        info = {"iteration": done, "progress": 99.0 * done / total, "n_features": k,
                "seconds": time.perf_counter() - start, "kind_of_entry": "stability resample"}
        return callback(info) is not False

    st = assess_stability(prim, t, qs, StabilityOptions(
        n_resamples=int(opts.get("n_resamples", 50)), top_k=int(opts.get("top_k", 3)),
        mode=str(opts.get("mode", "refit")), order=str(opts.get("order", "entry")), seed=opts.get("seed", 0)),
        progress)
    if st.cancelled:
        raise RuntimeError("ranking stability cancelled")  # the worker reports the cancel
    pr = subset_problem(prim, t, qs)
    ranking = {**(prim.ranking or {}), "stability": st.to_dict(),
               "entry_order": feature_order(pr, "entry"), "contribution_order": contribution_order(pr)}
    return replace(prim, ranking=ranking,
                   notes=[*prim.notes, f"ranking stability ({st.n_resamples} resamples): {st.verdict}"])


def submit_stability(manager: Any, run_id: int, *, n_resamples: int = 50, top_k: int = 3,
                     mode: str = "refit", order: str = "entry", seed: int = 0,
                     label: str | None = None) -> int:
    """Queue the stability of run ``run_id``'s primitive on a JobManager; returns the new run's id."""
    run = manager.store.get_run(run_id)
    options: dict[str, Any] = {"warm_start_run": int(run_id), "n_resamples": int(n_resamples),
                               "top_k": int(top_k), "mode": mode, "order": order, "seed": int(seed)}
    options["label"] = label if label is not None else f"ranking stability of run {run_id}"
    return int(manager.train(METHOD, float(run.lambda1), float(run.lambda2), list(run.demo_ids), options))
