"""Scale-free penalties: the user-facing λ's and their exact conversion to eq. (1).

Eq. (1) of Koç & Peters (2019),

    f(θ, β) = ‖Y − Ψθ‖²_F + λ1 ‖θ‖_21 + λ2 ‖Ψ̈θ‖²_F,

has penalties with units: scaling q by a scales the residual by a² and the
group norm by a, so λ1 must scale with a (and with N, since the squared
residual sums over the samples); stretching time by b leaves Ψ unchanged and
scales Ψ̈ by 1/b², so λ2 must scale with b⁴. The paper's numbers are numbers
for "t in s, q in rad, 500 samples over 1 s". Here the user-facing
("relative") penalties are

=================  =====================================================
``lambda1`` (rel)  λ1 / λ1_max, where λ1_max is the smallest λ1 at which
                   every candidate start feature leaves the first Elastic
                   Net (the group-lasso analogue of scikit-learn's
                   ``alpha_max``): ``λ1_max = max_j ‖2 x_jᵀ Y‖₂`` over the
                   candidate features x_j of
                   :func:`app.core.fit.start.candidate_features`
                   (centred when the intercept is fitted). Dimensionless;
                   0 ≤ rel < 1 keeps features, rel ≥ 1 prunes every one.
``lambda2`` (rel)  λ2 / T⁴ with T = t[-1] − t[0] [s]: the acceleration
                   penalty of the same problem in normalised time
                   u = (t − t0)/T. Dimensionless and independent of N
                   (both the residual and the acceleration term sum over
                   the samples). A smoothing time scale: τ = T · rel^(1/4).
=================  =====================================================

so that a fit is invariant to the units of q, to the duration and (up to the
sampling of the same curve) to the sample rate. The conversion is exact and
linear given the data (:func:`to_raw`, :func:`to_relative`); the raw values
are what the model file's ``lambda1``/``lambda2`` hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.fit.start import candidate_scores  # the start draws its candidate features from the same set

__all__ = [
    "PENALTY_MODES",
    "Scale",
    "lambda1_max",
    "to_raw",
    "to_relative",
    "data_scale",
    "canonical_signs",
]

FloatArray = NDArray[np.float64]

#: The two ways a user may give λ1, λ2.
PENALTY_MODES = ("relative", "raw")


@dataclass(frozen=True)
class Scale:
    """The scales that make eq. (1) dimensionless for one data set.

    Attributes
    ----------
    t0 : float
        First sample time [s].
    T : float
        Duration t[-1] − t[0] [s] (> 0).
    q_scale : float
        Frobenius norm of the centred data ‖Y‖_F [rad] (0 for constant data).
    dt : float
        Smallest sample spacing [s].
    """

    t0: float
    T: float
    q_scale: float
    dt: float

    def normalise_time(self, t: FloatArray) -> FloatArray:
        """u = (t − t0) / T."""
        return (np.asarray(t, float) - self.t0) / self.T



def _as_blocks(q: Any) -> tuple[FloatArray, bool]:
    """(d, N, n) float array of the demonstrations, and whether a list was given (cLSDP)."""
    if isinstance(q, (list, tuple)):
        return np.stack([np.asarray(x, float) for x in q]), True
    a = np.asarray(q, float)
    if a.ndim == 1:
        a = a[:, None]
    return a[None], False


def data_scale(t: ArrayLike, q: Any, intercept: str = "fit") -> Scale:
    """The :class:`Scale` of ``(t, q)``; ``q`` (N, n) for LSDP or a list of (N, n) for cLSDP."""
    t = np.asarray(t, float)
    Q, _ = _as_blocks(q)
    Y = Q - Q.mean(axis=1, keepdims=True)
    dt = float(np.min(np.diff(t))) if t.size > 1 else 1.0
    return Scale(t0=float(t[0]), T=float(t[-1] - t[0]), q_scale=float(np.sqrt(np.sum(Y * Y))), dt=dt)


def lambda1_max(t: ArrayLike, q: Any, method: str = "lsdp", intercept: str = "fit") -> float:
    """λ1 (eq. (1) scale) at which every candidate start feature leaves.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    q : array_like (N, n), or list of (N, n) for ``method="clsdp"``
        Joint positions [rad] (cLSDP: one array per demonstration on the same grid).
    method : {"lsdp", "clsdp"}
        LSDP groups a feature over the joints; cLSDP over the demonstrations,
        with a feature either shared by all joints or private to one joint.
    intercept : {"fit", "mean"}
        Whether Ψ's columns are centred (fitted intercept) or not.

    Returns
    -------
    float
        ``max_j ‖2 x_jᵀ Y‖₂`` [rad · samples]; 0 for constant data.
    """
    t = np.asarray(t, float)
    Q, listed = _as_blocks(q)
    if method != "clsdp" and listed and Q.shape[0] != 1:
        raise ValueError("lambda1_max: method 'lsdp' takes one demonstration (N, n)")
    Y = Q - Q.mean(axis=1, keepdims=True)             # (d, N, n)
    scale = float(np.sqrt(np.sum(Y * Y)))
    if scale == 0.0:
        return 0.0
    u, Yn = normalised(t, Y / scale)
    return scale * normalised_lambda1_max(u, Yn, method, intercept)


def normalised(t: ArrayLike, Yn: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(u, Ŷ): times mapped to [0, 1] and data already divided by its norm, both :func:`quantise`-d."""
    t = np.asarray(t, float)
    return quantise((t - t[0]) / (t[-1] - t[0])), quantise(Yn)


def normalised_lambda1_max(u: FloatArray, Yn: FloatArray, method: str = "lsdp",
                           intercept: str = "fit") -> float:
    """λ1_max of normalised data: ``Yn`` (1, N, n) or (N, n) for LSDP, (d, N, n) for cLSDP."""
    Yn = np.asarray(Yn, float)
    if Yn.ndim == 2:
        Yn = Yn[None]
    if method == "clsdp":
        shared, private = candidate_scores(u, Yn.transpose(2, 1, 0), intercept == "fit", coupled=True)
        return float(max(shared.max(), private.max()))
    return float(candidate_scores(u, Yn[0], intercept == "fit")[0].max())


def _check_mode(penalty: str) -> None:
    if penalty not in PENALTY_MODES:
        raise ValueError(f"penalty must be one of {PENALTY_MODES}, got {penalty!r}")


def to_raw(t: ArrayLike, q: Any, lambda1: float, lambda2: float, method: str = "lsdp",
           intercept: str = "fit", *, l1max: float | None = None) -> tuple[float, float]:
    """Relative (λ1/λ1_max, λ2/T⁴) → eq. (1)'s (λ1, λ2) for these data.

    ``l1max`` may be given when already computed (:func:`lambda1_max`).
    """
    t = np.asarray(t, float)
    T = float(t[-1] - t[0])
    m = lambda1_max(t, q, method, intercept) if l1max is None else float(l1max)
    return float(lambda1) * m, float(lambda2) * T ** 4


def to_relative(t: ArrayLike, q: Any, lambda1: float, lambda2: float, method: str = "lsdp",
                intercept: str = "fit", *, l1max: float | None = None) -> tuple[float, float]:
    """Eq. (1)'s (λ1, λ2) → relative (λ1/λ1_max, λ2/T⁴); the exact inverse of :func:`to_raw`.

    For constant data (λ1_max = 0) the relative λ1 is reported as 0.
    """
    t = np.asarray(t, float)
    T = float(t[-1] - t[0])
    m = lambda1_max(t, q, method, intercept) if l1max is None else float(l1max)
    return (float(lambda1) / m if m > 0 else 0.0), float(lambda2) / T ** 4


def penalties_record(mode: str, lambda1_rel: float, lambda2_rel: float, l1max: float,
                     T: float) -> dict[str, Any]:
    """The model file's ``penalties`` entry: which λ's the user gave and the scales."""
    _check_mode(mode)
    return {"mode": mode, "lambda1_relative": float(lambda1_rel),
            "lambda2_relative": float(lambda2_rel), "lambda1_max": float(l1max),
            "time_scale": float(T)}


def check_penalty_mode(penalty: str) -> None:
    """Raise ValueError unless ``penalty`` is ``"relative"`` or ``"raw"``."""
    _check_mode(penalty)


def sequence_of_arrays(qs: Sequence[ArrayLike]) -> list[FloatArray]:
    """List of float arrays (helper for callers holding demonstrations)."""
    return [np.asarray(x, float) for x in qs]


#: Normalised data and times are rounded to multiples of 2⁻³⁰ (about 1e-9 of
#: the data's norm / of the duration), far below any sensor's resolution.
QUANTUM = 2.0 ** -30


def quantise(x: FloatArray) -> FloatArray:
    """Round normalised values to multiples of :data:`QUANTUM`.

    The same movement in other units, shifted or stretched in time normalises
    to values that differ only by roundoff; rounding makes them bit-identical
    (except, with probability ~1e-7 per value, one that sits on a rounding
    boundary), so the fit, a deterministic function of these numbers, is too.
    Without this, roundoff grows along the non-convex optimisation path and can
    end in a neighbouring local minimum with another feature count.
    """
    return np.round(np.asarray(x, float) / QUANTUM) * QUANTUM


def canonical_order(Y: FloatArray) -> NDArray[np.intp]:
    """A joint order that does not depend on how the joints were ordered or signed.

    ``Y`` (N, m) (LSDP: columns are joints) or (m, N, d) (cLSDP: blocks are
    joints), normalised and quantised. Joints are sorted by their energy
    Σy², then by Σy⁴ (both sign-free, both exact functions of the quantised
    column, whatever its position); ties keep their order.
    """
    if Y.ndim == 2:
        cols = Y.T
    else:
        cols = Y.reshape(Y.shape[0], -1)
    e2 = np.array([float(np.sum(c * c)) for c in cols])
    e4 = np.array([float(np.sum((c * c) ** 2)) for c in cols])
    return np.lexsort((e4, e2))


def canonical_signs(Yb: FloatArray) -> FloatArray:
    """A sign per joint (n,) that makes cLSDP's data the same however the joints were signed.

    ``Yb`` (n, N, d): centred data, joints × samples × demonstrations. Joint
    i's sign is that of its loading on the first principal component of the
    joints (the leading eigenvector of the n × n Gram Σ_t,j y_i y_l over
    samples and demonstrations), relative to the joint with the largest
    loading, which keeps +1. Flipping a joint of the input flips its sign
    here (the Gram of the flipped data is D G D exactly, D = diag(±1)), so
    ``signs[:, None, None] · Yb`` does not change, and neither does the fit;
    flipping the joint with the largest loading flips all the others, which
    negates all the aligned data: the same fit with −θ. A joint that is
    (numerically) orthogonal to the component, or constant, keeps +1.
    """
    n = Yb.shape[0]
    if n == 1:
        return np.ones(1)
    M = Yb.reshape(n, -1)
    G = M @ M.T
    if not np.any(G):
        return np.ones(n)
    v = np.linalg.eigh(G)[1][:, -1]
    big = int(np.argmax(np.abs(v)))
    v = v * np.sign(v[big])
    return np.where(np.abs(v) > 1e-8 * abs(v[big]), np.sign(v), 1.0)
