"""The paper's Table 1 on a set of demonstrations: LSDP, cLSDP, DMP, ridge, frontier.

:func:`compare` fits every method and returns one row (a dict) per method;
:func:`format_table` renders the rows as a plain-text table (what
``lsdp compare`` and ``tests/benchmarks/bench_compare.py`` print).

Rows
----
``lsdp``
    :class:`~app.core.lsdp.LSDP` on each demonstration separately (mean ± std
    over the demonstrations).
``clsdp``
    :class:`~app.core.lsdp.CoupledLSDP` on all demonstrations jointly; the
    parameter count is that of the one joint model, the norms are per
    demonstration (mean ± std), the time is the one joint fit. Demonstrations
    of different lengths are measured on the model's common grid against their
    data resampled the same way (normalised time).
``dmp``, ``ridge``
    :class:`~app.core.baselines.dmp.DMP` and :class:`~app.core.baselines.ridge.RidgeRBF`
    per demonstration.
``frontier``
    Per demonstration, the common-λ cubic smoothing spline
    (:func:`app.core.evaluate.frontier.smoothing_spline_at`) at the LSDP's residual on
    that demonstration (or at ``frontier_residual`` when given, 0.6 rad when
    LSDP is not run): the least acceleration norm any trajectory that close to
    the data can have. Its parameters are the spline's coefficients.

Every row carries, for ``n_parameters``, ``velocity_norm``,
``acceleration_norm``, ``residual_norm``, ``frontier_ratio`` and ``time``
(seconds per fit), the keys ``<name>_mean`` and ``<name>_std`` (population
std over demonstrations; 0 for single values), plus ``method``, ``label``,
``parameters`` (display text, e.g. ``"9.4 ± 0.5 × 7"``), ``lambda1``,
``lambda2``, ``n_demos`` and ``per_demo`` (the raw values per
demonstration). The frontier ratio of a row is, per demonstration, its
acceleration norm over the frontier's at the row's own residual.
Velocity / acceleration norms are analytic for the RBF models and by finite
differences of the rollout for the DMP (see :mod:`app.core.model.metrics`).
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from app.core.model import metrics
from app.core.evaluate.frontier import frontier_ratio, smoothing_spline_at
from app.core.baselines import DMP, RidgeRBF
from app.core.model.validation import check_trajectory

__all__ = ["compare", "format_table", "METHOD_LABELS"]

METHOD_LABELS = {
    "lsdp": "LSDP (per demo)",
    "clsdp": "cLSDP (jointly)",
    "dmp": "DMP",
    "ridge": "l2-regularised RBF",
    "frontier": "frontier (spline)",
}
_STATS = ("n_parameters", "velocity_norm", "acceleration_norm", "residual_norm", "frontier_ratio", "time")


def _stats(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=np.float64)
    return float(np.mean(arr)), float(np.std(arr))


def _row(method: str, per_demo: list[dict[str, Any]], *, n_joints: int, lambda1: float | None,
         lambda2: float | None, shared_params: bool = False, total_time: float | None = None) -> dict[str, Any]:
    row: dict[str, Any] = {"method": method, "label": METHOD_LABELS[method], "n_demos": len(per_demo),
                           "lambda1": lambda1, "lambda2": lambda2, "per_demo": per_demo}
    for key in _STATS:
        if key == "time" and total_time is not None:
            row["time_mean"], row["time_std"] = float(total_time), 0.0
            continue
        row[f"{key}_mean"], row[f"{key}_std"] = _stats([d[key] for d in per_demo])
    mean, std = row["n_parameters_mean"], row["n_parameters_std"]
    if shared_params:
        row["parameters"] = f"{mean:.0f}"
    else:
        per_joint_mean, per_joint_std = mean / n_joints, std / n_joints
        if per_joint_std == 0:
            row["parameters"] = f"{per_joint_mean:.0f} × {n_joints}"
        else:
            row["parameters"] = f"({per_joint_mean:.1f} ± {per_joint_std:.1f}) × {n_joints}"
    return row


def _estimator_kwargs(options: dict[str, Any] | None, lambda1: float | None,
                      lambda2: float | None) -> dict[str, Any]:
    """Constructor arguments of an LSDP estimator: ``options`` plus the λ's that are given."""
    kwargs = dict(options or {})
    if lambda1 is not None:
        kwargs["lambda1"] = lambda1
    if lambda2 is not None:
        kwargs["lambda2"] = lambda2
    return kwargs


def _metrics_entry(prim: Any, t: np.ndarray, q: np.ndarray, seconds: float, demo: int = 0) -> dict[str, Any]:
    m = metrics.table1(prim, t, q, demo=demo)
    return {
        "n_parameters": m["n_parameters"],
        "velocity_norm": m["velocity_norm"],
        "acceleration_norm": m["acceleration_norm"],
        "residual_norm": m["residual_norm"],
        "frontier_ratio": frontier_ratio(t, q, m["residual_norm"], m["acceleration_norm"]),
        "time": seconds,
    }


def compare(
    demos: Sequence[tuple[ArrayLike, ArrayLike]],
    *,
    lambda1: float | None = None,
    lambda2: float | None = None,
    clsdp_lambda1: float | None = None,
    clsdp_lambda2: float | None = None,
    ridge_lambda2: float = 1e-4,
    n_basis: int = 10,
    n_features: int = 10,
    width: float = 0.05,
    methods: Sequence[str] = ("lsdp", "clsdp", "dmp", "ridge", "frontier"),
    frontier_residual: float | None = None,
    lsdp_options: dict[str, Any] | None = None,
    clsdp_options: dict[str, Any] | None = None,
    joint_names: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Fit all methods on the demonstrations and return the Table-1 rows.

    Parameters
    ----------
    demos : sequence of (t (N_j,), q (N_j, n))
        The demonstrations (times in s, joint angles in rad), all with the same n.
    lambda1, lambda2 : float, optional
        Penalties of eq. (1) for LSDP (None: the estimator's defaults).
    clsdp_lambda1, clsdp_lambda2 : float, optional
        Penalties for cLSDP (None: the estimator's defaults).
    ridge_lambda2 : float
        Acceleration penalty of the l2-regularised regression.
    n_basis : int
        DMP basis functions per joint.
    n_features, width : int, float
        Ridge features and their common width σ² [s²].
    methods : sequence of str
        Any of "lsdp", "clsdp", "dmp", "ridge", "frontier" (table order kept).
    frontier_residual : float, optional
        Residual norm [rad] for the frontier row (default: LSDP's per demo).
    lsdp_options, clsdp_options : dict, optional
        Extra constructor arguments for the LSDP estimators.
    joint_names : sequence of str, optional
        Passed to the baselines' primitives.

    Returns
    -------
    list of dict
        One row per method, in the order of ``methods`` (see the module doc).
    """
    unknown = [m for m in methods if m not in METHOD_LABELS]
    if unknown:
        raise ValueError(f"methods: unknown {unknown}, expected some of {list(METHOD_LABELS)}")
    if len(demos) == 0:
        raise ValueError("demos: need at least one (t, q) demonstration")
    data = []
    for j, demo in enumerate(demos):
        try:
            t, q = demo
        except (TypeError, ValueError):
            raise ValueError(f"demos[{j}]: expected a (t, q) pair") from None
        try:
            data.append(check_trajectory(t, q, min_samples=3))
        except ValueError as exc:
            raise ValueError(f"demos[{j}]: {exc}") from None
    n = data[0][1].shape[1]
    if any(q.shape[1] != n for _, q in data):
        raise ValueError(f"demos: all demonstrations need the same number of joints ({n})")

    rows: dict[str, dict[str, Any]] = {}
    lsdp_residuals: list[float] | None = None

    if "lsdp" in methods:
        from app.core.lsdp import LSDP

        kwargs = _estimator_kwargs(lsdp_options, lambda1, lambda2)
        per = []
        used: tuple[Any, Any] = (None, None)
        for t, q in data:
            start = time.perf_counter()
            model = LSDP(**kwargs).fit(t, q)
            seconds = time.perf_counter() - start
            used = (model.primitive_.lambda1, model.primitive_.lambda2)
            per.append(_metrics_entry(model.primitive_, t, q, seconds))
        rows["lsdp"] = _row("lsdp", per, n_joints=n, lambda1=used[0], lambda2=used[1])
        lsdp_residuals = [d["residual_norm"] for d in per]

    if "clsdp" in methods:
        from app.core.lsdp import CoupledLSDP, resample_normalised

        kwargs = _estimator_kwargs(clsdp_options, clsdp_lambda1, clsdp_lambda2)
        start = time.perf_counter()
        model = CoupledLSDP(**kwargs).fit([t for t, _ in data], [q for _, q in data])
        seconds = time.perf_counter() - start
        prim = model.primitive_
        targets = data
        if model.resampled_:
            # demonstrations of different lengths were fitted on one grid in normalised time:
            # measure each against its own data resampled the same way
            grid = np.asarray(model.t_, dtype=np.float64)
            targets = [(grid, resample_normalised(grid, t, q)) for t, q in data]
        per = [_metrics_entry(prim, t, q, seconds, demo=j) for j, (t, q) in enumerate(targets)]
        rows["clsdp"] = _row("clsdp", per, n_joints=n, lambda1=prim.lambda1, lambda2=prim.lambda2,
                             shared_params=True, total_time=seconds)

    if "dmp" in methods:
        per = []
        for t, q in data:
            start = time.perf_counter()
            model = DMP(n_basis=n_basis).fit(t, q, joint_names=joint_names)
            per.append(_metrics_entry(model.primitive_, t, q, time.perf_counter() - start))
        rows["dmp"] = _row("dmp", per, n_joints=n, lambda1=None, lambda2=None)

    if "ridge" in methods:
        per = []
        for t, q in data:
            start = time.perf_counter()
            model = RidgeRBF(n_features=n_features, width=width, lambda2=ridge_lambda2).fit(
                t, q, joint_names=joint_names)
            per.append(_metrics_entry(model.primitive_, t, q, time.perf_counter() - start))
        rows["ridge"] = _row("ridge", per, n_joints=n, lambda1=None, lambda2=ridge_lambda2)

    if "frontier" in methods:
        per = []
        for j, (t, q) in enumerate(data):
            if frontier_residual is not None:
                target = float(frontier_residual)
            elif lsdp_residuals is not None:
                target = lsdp_residuals[j]
            else:
                target = 0.6
            start = time.perf_counter()
            spl = smoothing_spline_at(t, q, target)
            seconds = time.perf_counter() - start
            per.append({
                "n_parameters": (t.shape[0] + 2) * n,  # natural cubic spline: N + 2 B-spline coefficients
                "velocity_norm": spl["velocity_norm"],
                "acceleration_norm": spl["acceleration_norm"],
                "residual_norm": spl["residual_norm"],
                "frontier_ratio": 1.0,
                "time": seconds,
                "lam": spl["lam"],
            })
        rows["frontier"] = _row("frontier", per, n_joints=n, lambda1=None, lambda2=None)

    return [rows[m] for m in methods]


def _pm(mean: float, std: float, digits: int) -> str:
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Render :func:`compare` rows as an aligned plain-text table (Table 1 layout)."""
    header = ("method", "parameters", "vel. norm", "acc. norm", "res. norm", "frontier ratio", "time [s]")
    body = []
    for r in rows:
        body.append((
            r["label"],
            r["parameters"],
            _pm(r["velocity_norm_mean"], r["velocity_norm_std"], 1),
            _pm(r["acceleration_norm_mean"], r["acceleration_norm_std"], 1),
            _pm(r["residual_norm_mean"], r["residual_norm_std"], 3),
            _pm(r["frontier_ratio_mean"], r["frontier_ratio_std"], 3),
            _pm(r["time_mean"], r["time_std"], 3),
        ))
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(b, widths)) for b in body]
    n_demos = rows[0]["n_demos"] if rows else 0
    lines.append(f"({n_demos} demonstrations; mean ± std over demonstrations; norms are Frobenius over "
                 "all samples and joints; DMP derivatives by finite differences of the rollout)")
    return "\n".join(lines)
