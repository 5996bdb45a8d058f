"""What a worker needs to run one training job, and the registry of methods.

A :class:`JobSpec` is built in the parent from the store (demonstration arrays,
the warm-start primitive's JSON) and sent to a worker process, so the worker
never touches the database. A *method* is a function
``fit(spec: JobSpec, callback) -> Primitive | str`` named by an import path
``"module:function"``; the worker imports it by that path, so methods
registered in the parent (for example by a test module) work in the spawned
worker as long as their module is importable there.

This module imports no numpy at import time (the worker sets its thread
limits before numpy loads).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from app.core.model.primitive import Primitive
    from app.store.store import RunInfo, Store

#: Run options that configure the job, not the estimator.
JOB_OPTIONS = ("warm_start_run", "label")

#: Built-in methods: name -> import path of the fit function (see app.jobs.methods).
BUILTIN_METHODS: dict[str, str] = {
    "lsdp": "app.jobs.methods:fit_lsdp",
    "clsdp": "app.jobs.methods:fit_clsdp",
    "dmp": "app.jobs.methods:fit_dmp",
    "ridge": "app.jobs.methods:fit_ridge",
    "sweep": "app.jobs.sweep:fit_sweep",
    "ranking-stability": "app.jobs.ranking:fit_ranking_stability",  # rank's hook (app/jobs/ranking.py)
    "improve": "app.jobs.improve:fit_improve",  # policy search (app/jobs/improve.py)
}

_registry: dict[str, str] = dict(BUILTIN_METHODS)

#: ``callback(info) -> bool | None``; info has iteration, cost, residual,
#: n_features, seconds (and optionally progress, 0..100). False stops the fit.
Callback = Callable[[dict[str, Any]], "bool | None"]
MethodFn = Callable[["JobSpec", Callback], "Primitive | str"]


def register_method(name: str, target: str | MethodFn) -> None:
    """Register (or replace) a training method.

    Parameters
    ----------
    name : str
        Method name used in runs (``store.create_run(name, ...)``).
    target : str or callable
        ``"package.module:function"`` or a module-level function (its
        ``__module__`` and ``__qualname__`` give the path). The function is
        called in the worker as ``fn(spec, callback)`` and returns a
        :class:`~app.core.model.primitive.Primitive` or its JSON text.
    """
    if callable(target):
        module, qualname = target.__module__, target.__qualname__
        if "<" in qualname or module == "__main__":
            raise ValueError(
                f"method {name!r}: {qualname} in {module} cannot be imported by a worker "
                "process; use a module-level function of an importable module"
            )
        path = f"{module}:{qualname}"
    else:
        path = str(target)
        if ":" not in path:
            raise ValueError(f"method {name!r}: target {path!r} must look like 'module:function'")
    _registry[str(name)] = path


def unregister_method(name: str) -> None:
    """Remove a registered method (built-ins come back to their defaults)."""
    _registry.pop(name, None)
    if name in BUILTIN_METHODS:
        _registry[name] = BUILTIN_METHODS[name]


def registered_methods() -> dict[str, str]:
    """A copy of the registry: method name -> ``"module:function"``."""
    return dict(_registry)


def method_target(name: str) -> str:
    """Import path of method ``name``; ValueError naming the known methods."""
    try:
        return _registry[name]
    except KeyError:
        raise ValueError(
            f"unknown method {name!r} (known: {', '.join(sorted(_registry))})"
        ) from None


def resolve_target(path: str) -> MethodFn:
    """Import ``"module:function"`` and return the function."""
    module_name, _, attr = path.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import method {path!r}: {exc}") from None
    if not callable(obj):
        raise ValueError(f"method {path!r} is not callable")
    return obj  # type: ignore[no-any-return]


@dataclass
class DemoData:
    """One demonstration's arrays and provenance, as sent to the worker.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Seconds from 0.
    q : ndarray, shape (M, n)
        Radians.
    joint_names : tuple of str
    provenance : dict
        ``demo_id``, ``recording_id``, ``start``, ``stop``, ``n_samples``, ``source``.
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]
    provenance: dict[str, Any]


@dataclass
class JobSpec:
    """Everything one training job needs; picklable, no database handles.

    Attributes
    ----------
    run_id : int
    method : str
    target : str
        ``"module:function"`` of the method.
    lambda1, lambda2 : float
    demos : list of DemoData
    options : dict
        Estimator keyword arguments (job options removed).
    warm_start_run : int or None
    warm_start_json : str or None
        The warm-start primitive (JSON), when ``warm_start_run`` has one.
    notes : list of str
        Remarks made while building the spec (e.g. a warm start that was skipped).
    """

    run_id: int
    method: str
    target: str
    lambda1: float
    lambda2: float
    demos: list[DemoData]
    options: dict[str, Any] = field(default_factory=dict)
    warm_start_run: int | None = None
    warm_start_json: str | None = None
    notes: list[str] = field(default_factory=list)

    def warm_start(self) -> Primitive | None:
        """The warm-start primitive, decoded (None for a cold start)."""
        if self.warm_start_json is None:
            return None
        from app.core.model.primitive import Primitive

        return Primitive.from_json(self.warm_start_json)


def finish_primitive(prim: Primitive, spec: JobSpec) -> Primitive:
    """Complete a method's primitive in place: store provenance and the spec's notes.

    Fills ``demo_id``, ``recording_id``, ``start``, ``stop``, ``n_samples``
    and ``source`` of each demonstration entry the estimator left empty (it
    does not know the store), or replaces the list when its length differs.
    """
    provenance = [d.provenance for d in spec.demos]
    if len(prim.demonstrations) == len(provenance):
        for rec, prov in zip(prim.demonstrations, provenance, strict=True):
            for key, value in prov.items():
                if rec.get(key) in (None, "", "array"):
                    rec[key] = value
    else:
        prim.demonstrations = [dict(p) for p in provenance]
    if spec.notes:
        prim.notes = list(prim.notes) + [n for n in spec.notes if n not in prim.notes]
    return prim


def build_spec(store: Store, run: RunInfo) -> JobSpec:
    """Build the job spec of ``run`` from ``store``.

    Raises
    ------
    ValueError
        Unknown method, a demonstration that no longer exists, a bad
        ``warm_start_run``.
    """
    target = method_target(run.method)
    demos = []
    for demo_id in run.demo_ids:
        try:
            demo = store.get_demonstration(demo_id)
        except KeyError:
            raise ValueError(
                f"run {run.id}: demonstration {demo_id} no longer exists in the store"
            ) from None
        demos.append(
            DemoData(
                t=demo.t,
                q=demo.q,
                joint_names=demo.joint_names,
                provenance={
                    "demo_id": int(demo_id),
                    "recording_id": demo.recording_id,
                    "start": demo.start,
                    "stop": demo.stop,
                    "n_samples": demo.n_samples,
                    "source": demo.source,
                },
            )
        )
    options = {k: v for k, v in run.options.items() if k not in JOB_OPTIONS}
    notes: list[str] = []
    warm_run = run.options.get("warm_start_run")
    warm_json = None
    if warm_run is not None:
        if isinstance(warm_run, bool) or not isinstance(warm_run, int):
            raise ValueError(
                f"run {run.id}: option 'warm_start_run' must be a run id (int), got {warm_run!r}"
            )
        try:
            store.get_run(warm_run)
        except KeyError:
            raise ValueError(
                f"run {run.id}: option 'warm_start_run' names run {warm_run}, which does not exist"
            ) from None
        warm_json = store.primitive_json_for_run(warm_run)
        if warm_json is None:
            notes.append(f"warm start skipped: run {warm_run} has no primitive; started cold")
    return JobSpec(
        run_id=run.id,
        method=run.method,
        target=target,
        lambda1=run.lambda1,
        lambda2=run.lambda2,
        demos=demos,
        options=options,
        warm_start_run=warm_run,
        warm_start_json=warm_json,
        notes=notes,
    )
