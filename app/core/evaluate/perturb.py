"""What one θ does: the spread of θ under the residual bootstrap, and a family of perturbed primitives.

Perturbation
------------
:func:`theta_std` gives the standard deviation of θ used by
:func:`perturb_family`: the spread of θ re-fitted (on all the primitive's
features, centres and widths fixed, the smooth part of eq. (1) as in
:mod:`app.core.rank.topk`) to residual block-bootstrap resamples of the
demonstration(s). The re-fit is linear in the data, so B resamples cost one
matrix product: δθ_b = G⁻¹ Xᵀ R*_b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.evaluate.joint_limits import LimitReport, check_limits
from app.core.evaluate.resample import centre_blocks, layout_rows, resample_rows, block_indices, block_length
from app.core.model.primitive import Primitive
from app.core.rank.topk import subset_problem

__all__ = ["ThetaStd", "PerturbFamily", "theta_std", "perturb_family"]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- θ spread and perturbation


@dataclass
class ThetaStd:
    """Standard deviation of θ (see the module docstring).

    Attributes
    ----------
    std : ndarray, shape (k, m)
        Per coefficient [rad per unit feature].
    source : str
        How it was obtained (shown to the user).
    n_resamples : int
    block_length : int or None
    """

    std: FloatArray
    source: str
    n_resamples: int
    block_length: int | None


def theta_std(
    primitive: Primitive,
    t: ArrayLike | None,
    qs: ArrayLike | Sequence[ArrayLike] | None,
    *,
    n_resamples: int = 200,
    seed: int | None = 0,
    fallback: float = 0.1,
) -> ThetaStd:
    """Standard deviation of every θ entry from a residual block bootstrap.

    Parameters
    ----------
    primitive : Primitive
    t, qs : as for :func:`app.core.rank.topk.subset_problem`
        The demonstration(s). Without them there is no residual to resample:
        the spread is then ``fallback`` × |θ| per entry, and ``source`` says so.
    n_resamples : int
    seed : int or None

    Returns
    -------
    ThetaStd
    """
    p = primitive
    if qs is None:
        return ThetaStd(fallback * np.abs(p.theta), f"no demonstration at hand: {fallback:g} × |θ|", 0, None)
    data = subset_problem(p, t, qs)
    fit = subset_problem(p, data.t, None)
    R = data.Y - fit.Y                                       # (P, nb·N, c), centred
    N = data.t.size
    nb = layout_rows(data)
    L = block_length(np.moveaxis(R.reshape(R.shape[0], nb, N, -1), 2, 0))
    rng = np.random.default_rng(seed)
    idx = block_indices(rng, N, L, int(n_resamples))
    Rs = centre_blocks(resample_rows(R, idx, N), N)               # (B, P, rows, c)
    Xt_R = np.einsum("prk,bprc->bpkc", data.X, Rs)
    G = data.G
    diag = np.einsum("pii->pi", G).mean(axis=1)
    G = G + 1e-12 * diag[:, None, None] * np.eye(G.shape[1])
    d_theta = np.linalg.solve(G[None], Xt_R)                 # (B, P, k, c)
    sd = d_theta.std(axis=0)                                 # (P, k, c)
    std = sd[0] if sd.shape[0] == 1 else sd[:, :, 0].T
    return ThetaStd(std, f"residual block bootstrap of θ (B = {int(n_resamples)}, blocks of {L} samples)",
                    int(n_resamples), int(L))


@dataclass
class PerturbFamily:
    """Movements from changing one feature's θ row by ± a few standard deviations.

    Attributes
    ----------
    feature : int
    scales : ndarray, shape (S,)
        Multiples of the standard deviation (0 = the primitive itself).
    primitives : list of Primitive
        One per scale; row ``feature`` of θ moved by ``scale × std``.
    reports : list of LimitReport or None
        Limit check of each member (None when no limits were given).
    std : ndarray, shape (m,)
        The standard deviation used for the row.
    std_source : str
    """

    feature: int
    scales: FloatArray
    primitives: list[Primitive]
    reports: list[LimitReport | None]
    std: FloatArray
    std_source: str

    @property
    def all_ok(self) -> bool:
        """True when every checked member is within the limits."""
        return all(r is None or r.ok for r in self.reports)


def perturb_family(
    primitive: Primitive,
    feature: int,
    std: ThetaStd,
    *,
    n_std: float = 2.0,
    steps: int = 5,
    limits: dict[str, Any] | None = None,
    n_samples: int = 501,
) -> PerturbFamily:
    """The family of movements from moving feature ``feature``'s θ row.

    Every coefficient of the row (one per joint for LSDP, one per
    demonstration for cLSDP) moves together by ``s × std`` for ``steps``
    values of s evenly spaced in [−n_std, n_std].

    Parameters
    ----------
    primitive : Primitive
    feature : int
        Feature index (column of ``centers``, row of θ).
    std : ThetaStd
        From :func:`theta_std`.
    n_std : float
        Largest multiple of the standard deviation.
    steps : int
        Members of the family (odd numbers include the primitive itself).
    limits : dict, optional
        Keyword arguments of :func:`app.core.evaluate.joint_limits.check_limits`
        (``lower``, ``upper``, ``vel_limits``, ``acc_limits``) applied to
        every member (all demonstrations of a cLSDP primitive).
    n_samples : int
        Samples over the domain for the limit check.

    Returns
    -------
    PerturbFamily
    """
    p = primitive
    k = p.n_features
    if isinstance(feature, bool) or not isinstance(feature, (int, np.integer)) or not 0 <= feature < k:
        raise ValueError(f"feature: expected an index in [0, {k}), got {feature!r}")
    if not (math.isfinite(n_std) and n_std >= 0):
        raise ValueError(f"n_std: expected a finite number >= 0, got {n_std!r}")
    if int(steps) < 1:
        raise ValueError(f"steps: expected >= 1, got {steps!r}")
    scales = np.linspace(-n_std, n_std, int(steps)) if int(steps) > 1 else np.zeros(1)
    row = np.asarray(std.std, dtype=float)[int(feature)]
    members, reports = [], []
    for s in scales:
        th = p.theta.copy()
        th[int(feature)] += s * row
        m = replace(p, theta=th, notes=list(p.notes) + [f"θ of feature {int(feature)} moved by {s:+.3g} std"])
        members.append(m)
        if limits:
            worst: LimitReport | None = None
            for j in range(p.n_demos):
                rep = check_limits(m, demo=j, n_samples=n_samples, **limits)
                if worst is None or not rep.ok:
                    worst = rep
                if not rep.ok:
                    break
            reports.append(worst)
        else:
            reports.append(None)
    return PerturbFamily(int(feature), scales, members, reports, row, std.source)
