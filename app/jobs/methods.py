"""The built-in training methods: LSDP, cLSDP, DMP and RidgeRBF.

Each is a function ``fit_<method>(spec, callback) -> Primitive`` run inside the
worker process. The run's λ's go to the estimator's ``lambda1`` / ``lambda2``
(where it has them); every other run option is passed through as a keyword
argument of the estimator's constructor, after checking that the estimator
accepts it. ``app.core`` is imported lazily, inside the functions.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from app.jobs.spec import Callback, JobSpec

if TYPE_CHECKING:
    from app.core.model.primitive import Primitive


def _init_parameters(cls: type) -> tuple[set[str], bool]:
    params = inspect.signature(cls.__init__).parameters  # type: ignore[misc]
    names = {n for n, p in params.items() if n != "self" and p.kind is not p.VAR_POSITIONAL}
    var_kw = any(p.kind is p.VAR_KEYWORD for p in params.values())
    return names - {"kwargs"} if var_kw else names, var_kw


def make_estimator(cls: type, spec: JobSpec) -> Any:
    """Construct ``cls`` with the run's λ's and options.

    Raises
    ------
    ValueError
        An option the estimator does not accept (naming the accepted ones).
    """
    names, var_kw = _init_parameters(cls)
    kwargs: dict[str, Any] = {}
    if "lambda1" in names:
        kwargs["lambda1"] = spec.lambda1
    if "lambda2" in names:
        kwargs["lambda2"] = spec.lambda2
    for key, value in spec.options.items():
        if key in ("lambda1", "lambda2"):
            raise ValueError(
                f"run {spec.run_id}: option {key!r}: give λ's as the run's lambda1/lambda2, "
                "not as options"
            )
        if key not in names and not var_kw:
            raise ValueError(
                f"run {spec.run_id}: option {key!r} is not accepted by {cls.__name__} "
                f"(accepted: {', '.join(sorted(names))})"
            )
        kwargs[key] = value
    if "joint_names" in names and "joint_names" not in kwargs and spec.demos:
        kwargs["joint_names"] = spec.demos[0].joint_names
    return cls(**kwargs)


def progress_callback(estimator: Any, callback: Callback) -> Callback:
    """Wrap ``callback`` so every info carries ``progress`` (percent, 0..99).

    The estimate is the larger of ``iteration / max_iter`` and how far the
    relative cost change has come down towards ``tol`` on a log scale
    (monotone: it never goes back).
    """
    max_iter = getattr(estimator, "max_iter", None)
    tol = getattr(estimator, "tol", None)
    state: dict[str, float] = {"best": 0.0}
    last: dict[str, float] = {}

    def wrapped(info: dict[str, Any]) -> bool | None:
        if "progress" not in info:
            p = 0.0
            it = info.get("iteration")
            if isinstance(max_iter, (int, float)) and max_iter > 0 and isinstance(it, (int, float)):
                p = 100.0 * float(it) / float(max_iter)
            cost = info.get("cost")
            if isinstance(cost, (int, float)) and math.isfinite(cost):
                prev = last.get("cost")
                if prev is not None and isinstance(tol, (int, float)) and tol > 0:
                    rel = abs(prev - cost) / max(abs(cost), 1e-300)
                    if "rel0" not in last and rel > 0:
                        last["rel0"] = rel
                    rel0 = last.get("rel0")
                    if rel0 is not None and rel0 > tol and rel > 0:
                        frac = math.log(rel0 / rel) / math.log(rel0 / tol)
                        p = max(p, 100.0 * min(max(frac, 0.0), 1.0))
                last["cost"] = float(cost)
            state["best"] = max(state["best"], min(p, 99.0))
            info = {**info, "progress": state["best"]}
        return callback(info)

    return wrapped


def _fit(est: Any, spec: JobSpec, callback: Callback, t: Any, q: Any) -> Primitive:
    params = inspect.signature(est.fit).parameters
    kwargs: dict[str, Any] = {}
    if "callback" in params:
        kwargs["callback"] = progress_callback(est, callback)
    warm = spec.warm_start()
    if warm is not None:
        if "warm_start_from" in params:
            kwargs["warm_start_from"] = warm
        else:
            spec.notes.append(f"{spec.method} has no warm start; run {spec.warm_start_run} ignored")
    if "joint_names" in params:
        kwargs["joint_names"] = spec.demos[0].joint_names
    provenance = [d.provenance for d in spec.demos]
    if "demonstration" in params and len(provenance) == 1:
        kwargs["demonstration"] = dict(provenance[0])
    elif "demonstrations" in params:
        kwargs["demonstrations"] = [dict(p) for p in provenance]
    est.fit(t, q, **kwargs)
    prim: Primitive = est.primitive_
    return prim


def _one_demo(spec: JobSpec) -> None:
    if len(spec.demos) != 1:
        raise ValueError(
            f"run {spec.run_id}: method {spec.method!r} trains on exactly one demonstration, "
            f"got {len(spec.demos)}" + ("; use 'clsdp' for several" if spec.demos else "")
        )


def _core(name: str) -> Callable[..., Any]:
    """The estimator class ``name`` from ``app.core`` (or its defining module)."""
    import importlib

    for module in ("app.core", "app.core.lsdp", "app.core.baselines"):
        try:
            return getattr(importlib.import_module(module), name)  # type: ignore[no-any-return]
        except (ImportError, AttributeError):
            continue
    raise ValueError(f"app.core has no {name} estimator (is the core installed?)")


def _fit_one_demo(estimator: str, spec: JobSpec, callback: Callback) -> Primitive:
    """Fit the ``app.core`` estimator named ``estimator`` on the run's one demonstration."""
    _one_demo(spec)
    est = make_estimator(_core(estimator), spec)
    d = spec.demos[0]
    return _fit(est, spec, callback, d.t, d.q)


def fit_lsdp(spec: JobSpec, callback: Callback) -> Primitive:
    """LSDP on one demonstration (features shared across joints)."""
    return _fit_one_demo("LSDP", spec, callback)


def fit_clsdp(spec: JobSpec, callback: Callback) -> Primitive:
    """Coupled LSDP on the run's demonstrations (parameters shared by all joints)."""
    if not spec.demos:
        raise ValueError(f"run {spec.run_id}: clsdp needs at least one demonstration")
    names = {d.joint_names for d in spec.demos}
    if len(names) != 1:
        raise ValueError(
            f"run {spec.run_id}: clsdp needs demonstrations with the same joints, got "
            f"{sorted(len(n) for n in names)} joint sets"
        )
    est = make_estimator(_core("CoupledLSDP"), spec)
    ts = [d.t for d in spec.demos]
    same_t = all(len(t) == len(ts[0]) and (t == ts[0]).all() for t in ts)
    return _fit(est, spec, callback, ts[0] if same_t else ts, [d.q for d in spec.demos])


def fit_dmp(spec: JobSpec, callback: Callback) -> Primitive:
    """DMP baseline on one demonstration (λ's unused)."""
    return _fit_one_demo("DMP", spec, callback)


def fit_ridge(spec: JobSpec, callback: Callback) -> Primitive:
    """l2-regularised RBF regression on one demonstration (λ2 only)."""
    return _fit_one_demo("RidgeRBF", spec, callback)
