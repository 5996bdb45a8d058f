"""Input checks and defaults shared by the estimators of :mod:`app.core`.

One validator for a demonstration ``(t, q)`` serves :class:`~app.core.lsdp.LSDP`,
:class:`~app.core.lsdp.CoupledLSDP`, :class:`~app.core.baselines.dmp.DMP`,
:class:`~app.core.baselines.ridge.RidgeRBF`, :func:`~app.core.evaluate.compare.compare` and
the frontier functions of :mod:`app.core.model.metrics`, so all of them reject bad
input with the same :class:`ValueError` messages (each names the array, and
the row / joint where that helps).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["check_trajectory", "check_joint_names", "array_provenance"]

FloatArray = NDArray[np.float64]


def check_trajectory(
    t: ArrayLike, q: ArrayLike, *, min_samples: int = 2, name: str = "q", t_name: str = "t"
) -> tuple[FloatArray, FloatArray]:
    """Validate one demonstration and return ``(t (N,), q (N, n))`` as float64.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s]: finite and strictly increasing.
    q : array_like, shape (N, n) or (N,)
        Joint angles [rad], finite; a 1-D ``q`` is one joint (returned as (N, 1)).
    min_samples : int, default 2
        Fewest samples N accepted.
    name, t_name : str
        How the messages call ``q`` and ``t`` (e.g. ``"q[1]"`` for the second
        demonstration of a list).

    Returns
    -------
    t : ndarray, shape (N,)
    q : ndarray, shape (N, n)

    Raises
    ------
    ValueError
        If t is not 1-D, q is not (N, n), their lengths differ, there are
        fewer than ``min_samples`` samples, a value is NaN or infinite, or t
        is not strictly increasing. The message names the array and, where
        it applies, the first offending row (and joint).
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"{t_name}: expected a 1-D array of times in seconds, got shape {t.shape}")
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D array of joint angles (N samples, n joints), "
                         f"got shape {q.shape}")
    if q.shape[0] != t.shape[0]:
        raise ValueError(f"{t_name} and {name} do not match: {t_name} has {t.shape[0]} samples, "
                         f"{name} has {q.shape[0]} rows")
    if t.shape[0] < min_samples:
        raise ValueError(f"{name}: needs at least {min_samples} samples, got {t.shape[0]}")
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"{t_name}: contains NaN or infinity (a non-finite value at row {bad})")
    if not np.all(np.isfinite(q)):
        row, col = np.argwhere(~np.isfinite(q))[0]
        raise ValueError(f"{name}: contains NaN or infinity (a non-finite value at row {row}, joint {col})")
    steps = np.diff(t)
    if np.any(steps <= 0):
        bad = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ValueError(f"{t_name}: times must be strictly increasing; they are not at row {bad}")
    return t, q


def check_joint_names(joint_names: Sequence[Any] | None, n: int) -> tuple[str, ...]:
    """Joint names for ``n`` joints: the given ones as strings, or ``q1 … qn``.

    Raises
    ------
    ValueError
        If ``joint_names`` does not have exactly ``n`` entries.
    """
    if joint_names is None:
        return tuple(f"q{i + 1}" for i in range(n))
    names = tuple(str(s) for s in joint_names)
    if len(names) != n:
        raise ValueError(f"joint_names: got {len(names)} names for {n} joints (the columns of q)")
    return names


def array_provenance(n_samples: int) -> dict[str, Any]:
    """Provenance entry (``Primitive.demonstrations``) of a demonstration given as arrays."""
    return {"source": "array", "recording_id": None, "start": 0, "stop": int(n_samples),
            "n_samples": int(n_samples)}
