"""The two services of ``lsdp policy``: fit a policy from demonstrations, query it at a context.

Both take typed options (no argparse), raise :class:`~app.policy.validate.PolicyError`
(or :class:`~app.policy.conditions.ConditionError`, both ``ValueError``) with a
message naming what is wrong, and do nothing else (no files, no printing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core import CoupledLSDP
from app.policy.conditions import Condition, conditions_of, demo_keys_of, parse_condition, read_condition_csv
from app.policy.policy import PHASE_GRID, RANGE_MARGIN, Policy, Query, fit_policy
from app.policy.validate import PolicyError

__all__ = ["PolicyFitOptions", "fit_policy_from_demonstrations", "policy_for_fit", "query_policy", "check_robot",
           "phase_grid"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PolicyFitOptions:
    """What ``lsdp policy fit`` asks for.

    Attributes
    ----------
    context : str
        ``start`` (default), ``end``, ``frame:NAME@T``; or ``values`` with ``csv_text``.
    estimator : {"auto", "ridge", "gp"}
    robot : str or None
        Recorded on the policy; its kinematics are needed for ``frame:``.
    lambda1, lambda2, max_iter, tol : optional
        cLSDP's (relative λ's unless ``raw_lambdas``); None = the estimator's defaults.
    raw_lambdas : bool
    csv_text, csv_path : str, optional
        The user's condition values (``demo,c1,c2,…``) and the file name for messages.
    correction : {"auto", "parameters", "movement", "demonstrations"}
        Posture conditions: the exact-posture correction's metric (:mod:`app.policy.correction`).
    """

    context: str = "start"
    estimator: str = "auto"
    robot: str | None = None
    lambda1: float | None = None
    lambda2: float | None = None
    max_iter: int | None = None
    tol: float | None = None
    raw_lambdas: bool = False
    csv_text: str | None = None
    csv_path: str = "conditions.csv"
    correction: str = "auto"


def phase_grid(ts: Sequence[Any], qs: Sequence[Any], points: int = PHASE_GRID) -> FloatArray:
    """The demonstrations on a phase grid of ``points`` (time-normalised, linear): (d, points, n)."""
    g = np.linspace(0.0, 1.0, points)
    out = []
    for t, q in zip(ts, qs):
        t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
        u = (t - t[0]) / (t[-1] - t[0])
        out.append(np.column_stack([np.interp(g, u, q[:, i]) for i in range(q.shape[1])]))
    return np.stack(out)


def policy_for_fit(base: Any, ts: Sequence[Any], qs: Sequence[Any], sources: Sequence[str],
                   options: PolicyFitOptions, *, robot: Any = None) -> Policy:
    """The policy over the demonstrations' conditions for a cLSDP fit ``base`` of them (same order).

    ``options.context`` / ``options.csv_text`` say which condition; the
    leave-one-demonstration-out error is taken against the demonstrations themselves.
    """
    if len(qs) < 2:
        raise PolicyError(f"a policy needs at least 2 demonstrations, got {len(qs)}")
    if getattr(base, "n_demos", None) != len(qs):
        raise PolicyError(f"the cLSDP model has {getattr(base, 'n_demos', '?')} demonstration(s), "
                          f"{len(qs)} were given")
    cond: Condition
    if options.csv_text is not None:
        cond, C = read_condition_csv(options.csv_text, demo_keys_of(sources), path=options.csv_path)
    else:
        cond, C = conditions_of(parse_condition(options.context), ts, qs, base.joint_names, robot=robot)
    return fit_policy(base, cond, C, estimator=options.estimator, refs=phase_grid(ts, qs),
                      correction=options.correction,
                      robot=options.robot if options.robot not in (None, "none") else None)


def fit_policy_from_demonstrations(ts: Sequence[Any], qs: Sequence[Any], joint_names: Sequence[str],
                                   sources: Sequence[str], options: PolicyFitOptions, *, robot: Any = None,
                                   provenance: list[dict] | None = None,
                                   callback: Callable[[dict[str, Any]], bool] | None = None) -> Policy:
    """Fit cLSDP to the demonstrations, then the policy over their conditions.

    Parameters
    ----------
    ts, qs : sequences of arrays, (N_j,) [s] and (N_j, n) [rad]
    joint_names : sequence of str, length n
    sources : sequence of str, length d
        The demonstrations' names (a CSV row may name them).
    options : PolicyFitOptions
    robot : app.robots.Robot, optional
        For ``frame:`` conditions (forward kinematics).
    provenance : list of dict, optional
        For the model's ``demonstrations``.
    callback : callable, optional
        cLSDP's per-iteration callback (return False to stop).
    """
    d = len(qs)
    if d < 2:
        raise PolicyError(f"a policy needs at least 2 demonstrations, got {d} (give more files, or "
                          "--segment D to cut several out of a stream)")
    ts = [np.asarray(t, dtype=float) for t in ts]
    qs = [np.asarray(q, dtype=float) for q in qs]
    if options.csv_text is not None:  # a bad CSV or spec fails before the fit
        read_condition_csv(options.csv_text, demo_keys_of(sources), path=options.csv_path)
    else:
        parse_condition(options.context)
    kwargs: dict[str, Any] = {"joint_names": tuple(joint_names), "penalty": "raw" if options.raw_lambdas else "relative"}
    for key in ("lambda1", "lambda2", "max_iter", "tol"):
        if getattr(options, key) is not None:
            kwargs[key] = getattr(options, key)
    est = CoupledLSDP(**kwargs).fit(ts, qs, callback=callback, demonstrations=provenance)
    policy = policy_for_fit(est.primitive_, ts, qs, sources, options, robot=robot)
    if est.resampled_:
        policy.notes.append("demonstrations of different lengths were time-normalised onto one grid")
    return policy


def check_robot(policy: Policy, robot: str | None) -> None:
    """PolicyError when ``robot`` is given and the policy was fitted for another one."""
    if robot is None or robot.lower() == "none" or policy.robot is None:
        return
    if robot != policy.robot:
        raise PolicyError(f"this policy was fitted on robot {policy.robot!r}, not {robot!r}")


def query_policy(policy: Policy, context: Any, *, extrapolate: bool = False, robot: str | None = None,
                 correct: bool = True, margin: float = RANGE_MARGIN) -> Query:
    """The primitive at ``context``; PolicyError if it lies outside the demonstrations' range.

    Parameters
    ----------
    policy : Policy
    context : array_like, shape (m,)
    extrapolate : bool
        Query even when a dimension lies outside the demonstrations' range by
        more than ``margin`` (25 %) of it (the result's ``outside`` says where).
    robot : str, optional
        The robot the primitive is for (refused when the policy is another's).
    correct : bool
        Posture conditions: pass exactly through the requested posture.
    """
    check_robot(policy, robot)
    c = policy.check_context(context)
    far = policy.outside(c, margin)
    if far and not extrapolate:
        raise PolicyError("context outside the demonstrations: " + "; ".join(o.describe() for o in far[:3])
                          + (f" (and {len(far) - 3} more)" if len(far) > 3 else "")
                          + f"; more than {100 * margin:.0f} % outside is refused (--extrapolate to query anyway)")
    return policy.query(c, correct=correct)
