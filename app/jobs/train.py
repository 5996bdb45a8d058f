"""One fit, here and now: the primitive of some demonstrations, with the λ's given or chosen.

What ``lsdp train`` does once it has read its files: :func:`train_primitive`
takes typed options (:class:`TrainOptions`), checks that the method fits the
demonstrations, chooses the λ's when asked (:func:`app.jobs.choose.choose_lambdas`),
builds the estimator, fits it (BLAS on one thread; a callback that can stop it)
and returns the primitive with what the fit had to say (:class:`TrainResult`).
Reading files, printing and writing the model file stay with the caller.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from app.jobs.choose import ChoiceOptions, Chosen, FitSettings, choose_lambdas

__all__ = ["TrainOptions", "TrainResult", "train_primitive", "TRAIN_METHODS"]

#: The methods :func:`train_primitive` fits.
TRAIN_METHODS = ("lsdp", "clsdp", "dmp", "ridge")


@dataclass(frozen=True)
class TrainOptions:
    """What to fit.

    Attributes
    ----------
    method : str
        One of :data:`TRAIN_METHODS`; lsdp, dmp and ridge fit one demonstration, clsdp all jointly.
    lambda1, lambda2 : float or None
        The penalties (None: the estimator's defaults); scale-free unless ``raw_lambdas``.
    raw_lambdas : bool
        The λ's (and ridge's width) are eq. (1)'s numbers (t in s, q in the data's units).
    max_iter : int or None
        Outer iterations (lsdp, clsdp).
    tol : float or None
        Stop when the cost changes less (lsdp, clsdp).
    n_basis : int
        Basis functions per joint (dmp) / features (ridge).
    choice : ChoiceOptions
        λ's chosen for you (lsdp, clsdp); by default none are.
    """

    method: str = "lsdp"
    lambda1: float | None = None
    lambda2: float | None = None
    raw_lambdas: bool = False
    max_iter: int | None = None
    tol: float | None = None
    n_basis: int = 10
    choice: ChoiceOptions = field(default_factory=ChoiceOptions)


@dataclass
class TrainResult:
    """A finished (or stopped) fit.

    Attributes
    ----------
    primitive : Primitive
        The learned model (``metrics`` filled; ``notes`` carry the λ choice).
    estimator : object
        The fitted estimator (``history_``: one entry per iteration).
    seconds : float
        Wall time of the fit (the λ choice not included) [s].
    chosen : Chosen or None
        The λ's chosen for you (None: as given).
    stopped : bool
        ``stop()`` asked the fit to end early.
    caught : list of warnings.WarningMessage
        The warnings the fit raised (``FitWarning``: what to change), in order.
    """

    primitive: Any
    estimator: Any
    seconds: float
    chosen: Chosen | None
    stopped: bool
    caught: list[Any]

    @property
    def iterations(self) -> int:
        """Iterations the fit ran."""
        return len(getattr(self.estimator, "history_", []) or [])


class _NoStop:
    requested = False

    def __enter__(self) -> _NoStop:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def _estimator(options: TrainOptions, names: Sequence[str], warn: Callable[[str], None]) -> Any:
    """The estimator ``options`` ask for (warning about options that do not apply)."""
    method = options.method
    kwargs: dict[str, Any] = {}
    if method in ("lsdp", "clsdp"):
        for key in ("lambda1", "lambda2", "max_iter", "tol"):
            if getattr(options, key) is not None:
                kwargs[key] = getattr(options, key)
        kwargs["joint_names"] = names
        kwargs["penalty"] = "raw" if options.raw_lambdas else "relative"
    else:
        if options.lambda1 is not None:
            warn(f"--lambda1 does not apply to --method {method}; ignored")
        if options.max_iter is not None or options.tol is not None:
            warn(f"--max-iter/--tol do not apply to --method {method}; ignored")
    from app.core.baselines import DMP, RidgeRBF
    from app.core.lsdp import LSDP, CoupledLSDP

    if method == "lsdp":
        return LSDP(**kwargs)
    if method == "clsdp":
        return CoupledLSDP(**kwargs)
    if method == "dmp":
        if options.lambda2 is not None:
            warn("--lambda2 does not apply to --method dmp; ignored")
        return DMP(n_basis=options.n_basis, joint_names=names)
    ridge: dict[str, Any] = {"n_features": options.n_basis, "joint_names": names,
                             "penalty": "raw" if options.raw_lambdas else "relative"}
    if options.lambda2 is not None:
        ridge["lambda2"] = options.lambda2
    return RidgeRBF(**ridge)


def train_primitive(
    demos: Sequence[Any],
    options: TrainOptions,
    *,
    progress: Callable[[int | None], Callable[[dict[str, Any]], Any]] | None = None,
    interrupt: Callable[[], Any] = _NoStop,
    warn: Callable[[str], None] = lambda _msg: None,
    say: Callable[[str], None] | None = None,
) -> TrainResult:
    """Fit ``options.method`` to ``demos`` and return the result.

    Parameters
    ----------
    demos : sequence of Demonstration
        ``t`` (N,) [s], ``q`` (N, n), ``joint_names``, ``source`` each.
    options : TrainOptions
    progress : callable(max_iter) -> callable(info), optional
        Makes the per-iteration callback, given the estimator's iteration cap
        (None for the closed-form baselines).
    interrupt : callable() -> context manager, optional
        Entered around the fit (not the λ choice); its ``requested`` attribute
        turning true stops the fit after the current iteration.
    warn : callable(str)
        Gets a line for every option that does not apply to the method.
    say : callable(str), optional
        Gets the λ choice's progress lines (None: quiet).

    Raises
    ------
    ValueError
        A method that does not fit these demonstrations, demonstrations of
        different joints, or a λ choice that cannot be made (naming the option).
    """
    method = options.method
    if method not in TRAIN_METHODS:
        raise ValueError(f"--method {method}: expected one of {', '.join(TRAIN_METHODS)}")
    if method != "clsdp" and len(demos) != 1:
        raise ValueError(
            f"--method {method} fits one demonstration, got {len(demos)}; give one file, pick one with "
            f"--demo K, or use --method clsdp to fit them jointly"
        )
    names = demos[0].joint_names
    if any(d.joint_names != names for d in demos):
        raise ValueError("the demonstrations have different joint names: " +
                         "; ".join(f"{d.source}: {list(d.joint_names)}" for d in demos[:2]))
    fit = FitSettings(method, options.lambda1, options.lambda2, options.raw_lambdas, options.max_iter, options.tol)
    chosen = choose_lambdas(demos, fit, options.choice, say=say)
    if chosen is not None:
        options = dataclasses.replace(options, lambda1=chosen.lambda1, lambda2=chosen.lambda2)
    est = _estimator(options, names, warn)
    from threadpoolctl import threadpool_limits

    from app.core.lsdp import FitWarning

    show = progress(getattr(est, "max_iter", None) if method in ("lsdp", "clsdp") else None) if progress else None
    started = time.perf_counter()
    with interrupt() as stop, threadpool_limits(limits=1, user_api="blas"), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FitWarning)

        def callback(info: dict[str, Any]) -> bool:
            if show is not None:
                show(info)
            return not stop.requested

        if method == "clsdp":
            est.fit([d.t for d in demos], [d.q for d in demos], callback=callback)
        else:
            est.fit(demos[0].t, demos[0].q, callback=callback)
    seconds = time.perf_counter() - started
    prim = est.primitive_
    if chosen is not None:
        prim.notes = [*prim.notes, chosen.note]
    return TrainResult(prim, est, seconds, chosen, bool(stop.requested), list(caught))

