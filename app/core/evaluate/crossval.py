"""The fits of a λ sweep and of cross-validation: one task → one row of numbers.

Numerics only (no files, processes or GUI): :func:`plan` lists the fits a
sweep needs, :func:`run_task` does one of them; :mod:`app.jobs.sweep` runs the
tasks in parallel (joblib, or a Dask cluster) and :mod:`app.core.evaluate.selection`
chooses from the rows.

Folds
-----
``cv="demos"`` (cross-validation over demonstrations)
    cLSDP: leave one demonstration out — fit the other d − 1 jointly, then
    score the held-out one on the learned features. LSDP fits one
    demonstration at a time, so each fit is scored on the *other*
    demonstrations instead (its full-data fit is the fold: no extra fits).
``cv="samples"`` (one demonstration is enough)
    k interleaved folds of the samples (every k-th sample, the first and last
    always kept for training, so nothing is extrapolated): fit on the rest,
    predict the held-out samples.

Scoring a held-out demonstration (:func:`project`)
    Its coefficients are fitted on the model's features (centres and widths
    kept; θ by eq. (1) with λ1 = 0 and the model's raw λ2 — the features are
    what is validated, the held-out demonstration has its own θ, as every
    demonstration of a cLSDP model has), in normalised time when its
    duration differs. The score is its relative residual
    ``‖q − q̂‖_F / ‖q − mean(q)‖_F``, pooled over the held-out demonstrations
    of a fold.

Rows
----
``kind`` ("fit": a fit on all of its data; "cv": a fold fit), ``method``,
``lambda1``, ``lambda2`` (as given to the estimator), ``lambda1_raw``,
``lambda2_raw`` (eq. (1) values used), ``demo`` (indices fitted, e.g. "3" or
"0 1 2 3"), ``fold`` (e.g. "demo 2 out", "samples 1/5"), ``n_features``,
``n_parameters``, ``residual_norm`` [rad], ``relative_residual``,
``rms_residual`` [rad], ``velocity_norm`` [rad/s], ``acceleration_norm``
[rad/s²], ``frontier_ratio`` (cLSDP: means over the demonstrations; the
relative and RMS residuals are pooled over them), ``n_iterations``,
``seconds`` (the fit), ``cv_relative_residual``, ``cv_rms_residual``,
``cv_acceleration_norm`` (NaN without cross-validation), ``status`` ("ok" or
the error), ``warnings`` (the distinct warnings the fit raised, "" if none)
and ``task`` (the task's index in the plan).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.model import metrics
from app.core.evaluate.frontier import frontier_ratio
from app.core.fit.basis import rbf_design
from app.core.fit.enet import elastic_net
from app.core.model.primitive import Primitive
from app.core.model.validation import check_trajectory

__all__ = ["METHODS", "ROW_KEYS", "Task", "plan", "run_task", "fit_model", "fit_row", "project",
           "sample_folds"]

FloatArray = NDArray[np.float64]
Demo = tuple[ArrayLike, ArrayLike]

#: Methods a sweep can fit (the ones with both λ's).
METHODS = ("lsdp", "clsdp")
CV_MODES = ("none", "demos", "samples")

#: Column order of a sweep's rows (the CSV header).
ROW_KEYS = ("task", "kind", "method", "lambda1", "lambda2", "lambda1_raw", "lambda2_raw", "demo", "fold",
            "n_features", "n_parameters", "residual_norm", "relative_residual", "rms_residual",
            "velocity_norm", "acceleration_norm", "frontier_ratio", "n_iterations", "seconds",
            "cv_relative_residual", "cv_rms_residual", "cv_acceleration_norm", "status", "warnings")

#: Options a sweep gives the estimators unless told otherwise (the ranking is not in the rows).
SWEEP_DEFAULTS: dict[str, Any] = {"compute_ranking": False}


@dataclass(frozen=True)
class Task:
    """One fit of a sweep.

    Attributes
    ----------
    index : int
        Position in the plan.
    method : {"lsdp", "clsdp"}
    lambda1, lambda2 : float
        As given to the estimator.
    train : tuple of int
        Demonstrations fitted.
    kind : {"fit", "cv"}
    fold : str
        Label of the fold ("" for a full-data fit).
    test : tuple of int
        Demonstrations scored on the fit's features (:func:`project`).
    samples : (int, int) or None
        ``(f, k)``: sample fold f of k is held out of the fit and scored.
    frontier : bool
        Measure the frontier ratio (a smoothing-spline root search per
        demonstration, ~50 ms at 500 × 7).
    options : dict
        Further estimator keyword arguments.
    """

    index: int
    method: str
    lambda1: float
    lambda2: float
    train: tuple[int, ...]
    kind: str = "fit"
    fold: str = ""
    test: tuple[int, ...] = ()
    samples: tuple[int, int] | None = None
    frontier: bool = True
    options: dict[str, Any] = field(default_factory=dict)


def plan(
    method: str,
    n_demos: int,
    lambda1s: ArrayLike,
    lambda2s: ArrayLike,
    *,
    cv: str = "none",
    k: int = 5,
    options: dict[str, Any] | None = None,
    frontier: bool = True,
) -> list[Task]:
    """Every fit of a sweep over the grid ``lambda1s × lambda2s`` (λ2 outer, λ1 inner).

    Parameters
    ----------
    method : {"lsdp", "clsdp"}
        LSDP fits each demonstration separately (one task per λ pair and
        demonstration); cLSDP fits them jointly (one task per λ pair).
    n_demos : int
        Number of demonstrations.
    lambda1s, lambda2s : array_like
        The grid.
    cv : {"none", "demos", "samples"}
        Cross-validation folds to add (module docstring).
    k : int
        Sample folds for ``cv="samples"`` (≥ 2).
    options : dict, optional
        Estimator keyword arguments (on top of :data:`SWEEP_DEFAULTS`).
    frontier : bool
        Measure the frontier ratio of the full-data fits.

    Raises
    ------
    ValueError
        Unknown method or cv mode, an empty grid, or ``cv="demos"`` with
        fewer than 2 demonstrations.
    """
    if method not in METHODS:
        raise ValueError(f"method {method!r}: a sweep fits one of {', '.join(METHODS)}")
    if cv not in CV_MODES:
        raise ValueError(f"cv {cv!r}: expected one of {', '.join(CV_MODES)}")
    if n_demos < 1:
        raise ValueError("a sweep needs at least one demonstration")
    if cv == "demos" and n_demos < 2:
        raise ValueError("cross-validation over demonstrations needs at least 2 demonstrations "
                         "(use cv='samples' for one)")
    if cv == "samples" and k < 2:
        raise ValueError(f"sample folds: k must be >= 2, got {k}")
    l1 = np.asarray(lambda1s, float).ravel()
    l2 = np.asarray(lambda2s, float).ravel()
    if l1.size == 0 or l2.size == 0:
        raise ValueError("the λ grid is empty")
    opts = {**SWEEP_DEFAULTS, **(options or {})}
    everyone = tuple(range(n_demos))
    tasks: list[Task] = []

    def add(**kw: Any) -> None:
        tasks.append(Task(index=len(tasks), method=method, options=opts, **kw))

    for b in l2:
        for a in l1:
            lam = {"lambda1": float(a), "lambda2": float(b)}
            if method == "lsdp":
                for j in everyone:
                    test = tuple(i for i in everyone if i != j) if cv == "demos" else ()
                    add(**lam, train=(j,), test=test, frontier=frontier,
                        fold=f"demo {j} in" if test else "")
                    if cv == "samples":
                        for f in range(k):
                            add(**lam, train=(j,), kind="cv", fold=f"samples {f + 1}/{k}",
                                samples=(f, k), frontier=False)
            else:
                add(**lam, train=everyone, frontier=frontier)
                if cv == "demos":
                    for h in everyone:
                        add(**lam, train=tuple(i for i in everyone if i != h), test=(h,), kind="cv",
                            fold=f"demo {h} out", frontier=False)
                elif cv == "samples":
                    for f in range(k):
                        add(**lam, train=everyone, kind="cv", fold=f"samples {f + 1}/{k}",
                            samples=(f, k), frontier=False)
    return tasks


def sample_folds(n_samples: int, k: int) -> list[tuple[NDArray[np.intp], NDArray[np.intp]]]:
    """k interleaved folds of ``range(n_samples)``: ``(train, test)`` index arrays.

    Sample i (0 < i < N − 1) is in the test part of fold ``i mod k``; the
    first and last samples are always trained on.
    """
    if k < 2 or n_samples < k + 2:
        raise ValueError(f"{k} sample folds need at least {k + 2} samples, got {n_samples}")
    idx = np.arange(n_samples)
    inner = (idx > 0) & (idx < n_samples - 1)
    return [(idx[~(inner & (idx % k == f))], idx[inner & (idx % k == f)]) for f in range(k)]


# --------------------------------------------------------------------------- fitting


def fit_model(method: str, lambda1: float | None, lambda2: float | None, ts: Sequence[ArrayLike],
              qs: Sequence[ArrayLike], options: dict[str, Any] | None = None,
              callback: Any = None) -> Any:
    """Fit ``method`` at (λ1, λ2): LSDP on the one demonstration, cLSDP on all; returns the estimator.

    A λ that is None is left to the estimator's default.
    """
    from app.core.lsdp import LSDP, CoupledLSDP

    kwargs = dict(options or {})
    kwargs.update({k: v for k, v in (("lambda1", lambda1), ("lambda2", lambda2)) if v is not None})
    if method == "lsdp":
        if len(qs) != 1:
            raise ValueError(f"LSDP fits one demonstration, got {len(qs)}")
        return LSDP(**kwargs).fit(ts[0], qs[0], callback=callback)
    if method == "clsdp":
        t_all: Any = list(ts)
        if all(np.shape(t) == np.shape(ts[0]) and np.array_equal(t, ts[0]) for t in ts):
            t_all = ts[0]
        return CoupledLSDP(**kwargs).fit(t_all, list(qs), callback=callback)
    raise ValueError(f"method {method!r}: expected one of {', '.join(METHODS)}")


def _raw_lambdas(est: Any) -> tuple[float, float]:
    prim = est.primitive_
    return (float(getattr(est, "lambda1_", prim.lambda1)), float(getattr(est, "lambda2_", prim.lambda2)))


def _targets(est: Any, ts: Sequence[FloatArray], qs: Sequence[FloatArray]) -> list[tuple[FloatArray, FloatArray]]:
    """Each fitted demonstration as the model sees it (cLSDP: on its common grid)."""
    if getattr(est, "resampled_", False):
        from app.core.lsdp import resample_normalised

        grid = np.asarray(est.t_, float)
        return [(grid, resample_normalised(grid, t, q)) for t, q in zip(ts, qs)]
    if hasattr(est, "t_"):
        return [(np.asarray(est.t_, float), q) for q in qs]
    return list(zip(ts, qs))


def fit_row(est: Any, ts: Sequence[FloatArray], qs: Sequence[FloatArray], *,
            frontier: bool = True) -> dict[str, Any]:
    """The metrics of a fitted estimator on the demonstrations it was fitted on.

    Norms are per demonstration (means for cLSDP); ``relative_residual`` and
    ``rms_residual`` are pooled over all samples of all demonstrations.
    """
    prim: Primitive = est.primitive_
    per = []
    res2 = sig2 = 0.0
    size = 0
    for j, (t, q) in enumerate(_targets(est, ts, qs)):
        m = metrics.table1(prim, t, q, demo=j if prim.coupling == "demo" else 0)
        fr = frontier_ratio(t, q, m["residual_norm"], m["acceleration_norm"]) if frontier else math.nan
        per.append((m["residual_norm"], m["velocity_norm"], m["acceleration_norm"], fr))
        res2 += m["residual_norm"] ** 2
        sig2 += float(np.sum((q - q.mean(axis=0)) ** 2))
        size += q.size
    arr = np.array(per)
    l1, l2 = _raw_lambdas(est)
    rel = math.sqrt(res2 / sig2) if sig2 > 0 else (0.0 if res2 == 0 else math.inf)
    return {
        "lambda1_raw": l1, "lambda2_raw": l2,
        "n_features": int(est.n_features_), "n_parameters": int(metrics.n_parameters(prim)),
        "residual_norm": float(arr[:, 0].mean()), "relative_residual": rel,
        "rms_residual": math.sqrt(res2 / max(size, 1)),
        "velocity_norm": float(arr[:, 1].mean()), "acceleration_norm": float(arr[:, 2].mean()),
        "frontier_ratio": float(arr[:, 3].mean()), "n_iterations": len(getattr(est, "history_", [])),
    }


def project(primitive: Primitive, t: ArrayLike, q: ArrayLike, *,
            lambda2: float | None = None) -> dict[str, Any]:
    """Fit a demonstration's own coefficients on ``primitive``'s features and measure the fit.

    Parameters
    ----------
    primitive : Primitive
        An LSDP (coupling "joint") or cLSDP (coupling "demo") model.
    t : array_like, shape (N,)
        The demonstration's times [s]; mapped linearly onto the model's
        ``[t_start, t_end]`` (normalised time) when its span differs.
    q : array_like, shape (N, n)
        Its joint angles (n = the model's joints).
    lambda2 : float, optional
        Raw eq. (1) acceleration penalty in the model's time (default the
        model's ``lambda2``). λ1 is 0: the features are kept as they are.

    Returns
    -------
    dict
        ``q_hat`` (N, n), ``theta``, ``residual_norm`` [rad],
        ``relative_residual``, ``rms_residual`` [rad], ``acceleration_norm``
        [rad/s², in the demonstration's own time], ``signal_norm``
        ‖q − mean(q)‖_F.
    """
    if primitive.coupling not in ("joint", "demo") or primitive.method == "dmp":
        raise ValueError(f"cannot project onto a {primitive.method} model (RBF models only)")
    tt, qq = check_trajectory(t, q, min_samples=3)
    N, n = qq.shape
    if n != primitive.n_joints:
        raise ValueError(f"q has {n} joints, the model has {primitive.n_joints}")
    span, model_span = float(tt[-1] - tt[0]), float(primitive.t_end - primitive.t_start)
    s = model_span / span
    tau = primitive.t_start + (tt - tt[0]) * s
    lam2 = float(primitive.lambda2 if lambda2 is None else lambda2)
    C, S = np.asarray(primitive.centers, float), np.asarray(primitive.widths, float)
    k = C.shape[1]
    mean = qq.mean(axis=0)
    Y = qq - mean
    if k == 0:
        fit, acc, theta = np.zeros_like(Y), np.zeros_like(Y), np.zeros((0, 1))
    elif primitive.coupling == "joint":
        psi, pdd = rbf_design(tau, C[0], S[0], 0), rbf_design(tau, C[0], S[0], 2)
        pc = psi - psi.mean(axis=0)
        theta = elastic_net(pc, pdd, Y, 0.0, lam2).theta
        fit, acc = pc @ theta, (pdd @ theta) * s**2
    else:
        blocks, bdd = primitive.design(tau, 0), primitive.design(tau, 2)   # (n, N, k), signed
        pc = (blocks - blocks.mean(axis=1, keepdims=True)).reshape(n * N, k)
        theta = elastic_net(pc, bdd.reshape(n * N, k), Y.T.reshape(n * N, 1), 0.0, lam2).theta
        fit = (pc @ theta).reshape(n, N).T
        acc = (bdd.reshape(n * N, k) @ theta).reshape(n, N).T * s**2
    res = float(np.linalg.norm(Y - fit))
    sig = float(np.linalg.norm(Y))
    return {"q_hat": fit + mean, "theta": theta, "residual_norm": res,
            "relative_residual": res / sig if sig > 0 else (0.0 if res == 0 else math.inf),
            "rms_residual": res / math.sqrt(qq.size), "acceleration_norm": float(np.linalg.norm(acc)),
            "signal_norm": sig}


def _pooled(parts: Sequence[tuple[float, float, int, float]]) -> dict[str, float]:
    """(residual norm, signal norm, values, acceleration norm) per scored demonstration → cv_* fields."""
    res2 = sum(p[0] ** 2 for p in parts)
    sig2 = sum(p[1] ** 2 for p in parts)
    size = sum(p[2] for p in parts)
    return {"cv_relative_residual": math.sqrt(res2 / sig2) if sig2 > 0 else math.nan,
            "cv_rms_residual": math.sqrt(res2 / max(size, 1)),
            "cv_acceleration_norm": float(np.mean([p[3] for p in parts]))}


def run_task(task: Task, demos: Sequence[Demo]) -> dict[str, Any]:
    """Do one task of :func:`plan` on ``demos`` ((t, q) pairs) and return its row.

    A fit that raises gives a row with ``status`` = the error and NaN
    metrics; it never raises for bad numerics (only for a bad task).
    Warnings raised by the fit are not passed on: the row's ``warnings``
    says which ones there were.
    """
    row: dict[str, Any] = {key: math.nan for key in ROW_KEYS}
    row.update(task=task.index, kind=task.kind, method=task.method, lambda1=task.lambda1,
               lambda2=task.lambda2, demo=" ".join(str(j) for j in task.train), fold=task.fold,
               status="ok", warnings="")
    # own, writable, C-ordered copies: arrays that came over the wire (a Dask worker) can be read-only views
    data = [check_trajectory(np.array(demos[j][0], dtype=np.float64), np.array(demos[j][1], dtype=np.float64),
                             min_samples=3) for j in task.train]
    ts, qs = [d[0] for d in data], [d[1] for d in data]
    held: list[tuple[FloatArray, FloatArray]] = []
    if task.samples is not None:
        f, k = task.samples
        folds = [sample_folds(t.shape[0], k)[f] for t in ts]
        held = [(t[te], q[te]) for (t, q), (_, te) in zip(data, folds)]
        ts = [t[tr] for t, (tr, _) in zip(ts, folds)]
        qs = [q[tr] for q, (tr, _) in zip(qs, folds)]
    start = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est = fit_model(task.method, task.lambda1, task.lambda2, ts, qs, task.options)
            row["seconds"] = time.perf_counter() - start
            row.update(fit_row(est, ts, qs, frontier=task.frontier))
            prim = est.primitive_
            if task.samples is not None:
                parts = []
                for j, (th, qh) in enumerate(held):
                    demo = j if prim.coupling == "demo" else 0
                    pred = prim.evaluate(th, 0, demo)
                    full_t = data[j][0]
                    acc = float(np.linalg.norm(prim.evaluate(full_t, 2, demo)))
                    parts.append((float(np.linalg.norm(qh - pred)), float(np.linalg.norm(qh - qh.mean(axis=0))),
                                  qh.size, acc))
                row.update(_pooled(parts))
            elif task.test:
                parts = []
                for j in task.test:
                    tj, qj = check_trajectory(np.array(demos[j][0], dtype=np.float64),
                                              np.array(demos[j][1], dtype=np.float64), min_samples=3)
                    p = project(prim, tj, qj)
                    parts.append((p["residual_norm"], p["signal_norm"], qj.size, p["acceleration_norm"]))
                row.update(_pooled(parts))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        row["seconds"] = time.perf_counter() - start
        row["status"] = f"{type(exc).__name__}: {exc}"
    else:
        seen = dict.fromkeys(f"{w.category.__name__}: {str(w.message).splitlines()[0][:120]}" for w in caught)
        row["warnings"] = " | ".join(list(seen)[:3])
    return row
