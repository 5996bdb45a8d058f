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
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.core.model.primitive import Primitive
    from app.jobs.spec import Callback, JobSpec

__all__ = ["METHOD", "fit_ranking_stability", "submit_stability", "stability_inputs"]

#: The job method's name (``BUILTIN_METHODS`` of :mod:`app.jobs.spec`).
METHOD = "ranking-stability"
_OPTIONS = ("n_resamples", "top_k", "mode", "order", "seed")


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

    from app.core.evaluate.stability import ranking_stability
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

    st = ranking_stability(prim, t, qs, n_resamples=int(opts.get("n_resamples", 50)),
                           top_k=int(opts.get("top_k", 3)), mode=str(opts.get("mode", "refit")),
                           order=str(opts.get("order", "entry")), seed=opts.get("seed", 0), callback=progress)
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
