"""The searched parameters: a subset of a primitive's features, chosen from its ranking.

``--params top:K | bottom:K | random:K | all`` picks K features (θ rows) —
the first or last K of the ranking in the chosen ``--order`` (``entry``: the
λ1 at which a feature enters the regularisation path, the paper's;
``contribution``: backward elimination on the re-fitted residual,
:func:`app.core.topk.contribution_order`), K drawn at random (seeded), or all.
A θ row is one feature's coefficient for every joint (LSDP, ridge: n values)
or for the one demonstration the task is about (cLSDP: 1 value, shared by the
joints). ``--with-basis`` also searches those features' centres μ [s] and log
widths log σ² of every joint.

The search vector is ``x = x0 + scale ⊙ z`` (z ∈ R^P, starting at 0): θ in
units of ``theta_scale`` [rad], centres in ``center_scale`` × the duration
[s], log widths in ``log_width_scale``; so one exploration magnitude suits
all. Nothing outside the subset changes: the rollouts are the parent's
trajectory plus the subset's change, and :meth:`ParameterSubset.primitive`
writes back exactly the subset's entries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PARAM_MODES", "parse_params", "feature_order", "select_features", "ParameterSubset",
           "primitive_with"]

FloatArray = NDArray[np.float64]

#: ``--params`` modes.
PARAM_MODES = ("top", "bottom", "random", "all")


def parse_params(text: str) -> tuple[str, int | None]:
    """``"top:5"`` → ("top", 5); ``"all"`` → ("all", None); ValueError naming what was expected."""
    s = str(text).strip().lower()
    if s == "all":
        return "all", None
    mode, sep, k = s.partition(":")
    if mode not in PARAM_MODES or mode == "all" or not sep:
        raise ValueError(f"--params: expected top:K, bottom:K, random:K or all, got {text!r}")
    try:
        kk = int(k)
    except ValueError:
        raise ValueError(f"--params: K in {text!r} must be a whole number") from None
    if kk < 1:
        raise ValueError(f"--params: K must be at least 1, got {kk}")
    return mode, kk


def feature_order(prim: Any, order: str) -> list[int]:
    """The primitive's features in ranking order ``order`` ("entry" | "contribution"), best first."""
    if order not in ("entry", "contribution"):
        raise ValueError(f"--order: expected entry or contribution, got {order!r}")
    k = prim.n_features
    r = prim.ranking or {}
    key = "entry_order" if order == "entry" else "contribution_order"
    stored = r.get(key)
    if stored is None and r.get("order_kind", "entry") == order:
        stored = r.get("order")
    if stored is not None and sorted(int(i) for i in stored) == list(range(k)):
        return [int(i) for i in stored]
    if order == "entry" and r.get("order") is not None and len(r["order"]) == k and r.get("order_kind") is None:
        return [int(i) for i in r["order"]]
    from app.core.rank.topk import feature_order as topk_order  # not exported by app.core
    from app.core.rank.topk import subset_problem

    return list(topk_order(subset_problem(prim), order))


def select_features(prim: Any, params: str, order: str = "entry", seed: int = 0) -> list[int]:
    """Feature indices of ``--params`` (module docstring), in ranking order for top/bottom."""
    mode, k = parse_params(params)
    total = prim.n_features
    if mode == "all":
        return list(range(total))
    assert k is not None
    if k > total:
        raise ValueError(f"--params {params}: K = {k} is larger than the model's {total} features")
    if mode == "random":
        rng = np.random.default_rng(seed)
        return sorted(int(i) for i in rng.choice(total, size=k, replace=False))
    ranked = feature_order(prim, order)
    return ranked[:k] if mode == "top" else ranked[-k:]


def _design(t: FloatArray, mu: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ψ, ψ̇, ψ̈ for centres/widths (..., n, K) at t (N,) → (..., n, N, K) each."""
    d = t[:, None] - mu[..., None, :]
    inv = 1.0 / s[..., None, :]
    psi = np.exp(-0.5 * d * d * inv)
    dpsi = -d * inv * psi
    ddpsi = (d * d * inv - 1.0) * inv * psi
    return psi, dpsi, ddpsi


@dataclass
class ParameterSubset:
    """A subset of a primitive's features as a search vector (module docstring).

    Parameters
    ----------
    primitive : Primitive
        The parent (lsdp, clsdp or ridge).
    features : list of int
        The searched features.
    t : ndarray (N,)
        The rollout grid [s].
    demo : int
        cLSDP: the demonstration column of θ that is searched.
    with_basis : bool
        Also search the features' centres and log widths.
    theta_scale, center_scale, log_width_scale : float
        Units of the search vector (rad; fraction of the duration; log σ²).
    """

    primitive: Any
    features: list[int]
    t: FloatArray
    demo: int = 0
    with_basis: bool = False
    theta_scale: float = 0.05
    center_scale: float = 0.02
    log_width_scale: float = 0.1

    def __post_init__(self) -> None:
        p = self.primitive
        if p.method == "dmp":
            raise ValueError("a DMP has no RBF features to search")
        idx = np.asarray(self.features, dtype=np.intp)
        if idx.size == 0 or len(set(idx.tolist())) != idx.size or idx.min() < 0 or idx.max() >= p.n_features:
            raise ValueError(f"features: expected distinct indices in 0 … {p.n_features - 1}, got {self.features}")
        for name in ("theta_scale", "center_scale", "log_width_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a number > 0, got {v!r}")
        self._idx = idx
        self._joint = p.coupling == "joint"
        n, K = p.n_joints, idx.size
        self._signs = p.joint_signs
        self._theta0 = (p.theta[idx] if self._joint else p.theta[idx, self.demo]).copy()   # (K, n) or (K,)
        self._mu0 = p.centers[:, idx].copy()                                               # (n, K)
        self._s0 = p.widths[:, idx].copy()
        duration = float(p.t_end - p.t_start)
        parts = [self._theta0.ravel()]
        scales = [np.full(self._theta0.size, self.theta_scale)]
        if self.with_basis:
            parts += [self._mu0.ravel(), np.log(self._s0).ravel()]
            scales += [np.full(n * K, self.center_scale * duration), np.full(n * K, self.log_width_scale)]
        self.x0 = np.concatenate(parts)
        self.scale = np.concatenate(scales)
        self._base = [p.evaluate(self.t, derivative=d, demo=self.demo) for d in (0, 1, 2)]  # (N, n) each
        self._psi0 = _design(self.t, self._mu0, self._s0)                                  # (n, N, K) each

    @property
    def size(self) -> int:
        """P, the number of searched parameters."""
        return int(self.x0.size)

    def x_of(self, z: FloatArray) -> FloatArray:
        """Parameters x (…, P) of search coordinates z (…, P)."""
        return self.x0 + self.scale * np.asarray(z, float)

    def _split(self, x: FloatArray) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        B = x.shape[0]
        n, K = self.primitive.n_joints, self._idx.size
        m = self._theta0.size
        theta = x[:, :m].reshape((B,) + self._theta0.shape)
        if not self.with_basis:
            return theta, None, None
        mu = x[:, m:m + n * K].reshape(B, n, K)
        s = np.exp(x[:, m + n * K:].reshape(B, n, K))
        return theta, mu, s

    def trajectories(self, z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q, q̇, q̈ (B, N, n) of search coordinates z (B, P), the parent's plus the subset's change."""
        x = self.x_of(np.atleast_2d(z))
        theta, mu, s = self._split(x)
        signs = self._signs
        out = []
        if mu is None:
            dth = theta - self._theta0
            for base, D in zip(self._base, self._psi0, strict=True):
                if self._joint:   # per joint i: (N, K) @ (K, B), one batched BLAS product
                    dq = np.matmul(D, np.transpose(dth, (2, 1, 0))).transpose(2, 1, 0)
                else:
                    dq = np.matmul(D, dth.T).transpose(2, 1, 0) * signs
                out.append(base[None] + dq)
            return out[0], out[1], out[2]
        new = _design(self.t, mu, s)                            # (B, n, N, K) each
        for base, D0, D in zip(self._base, self._psi0, new, strict=True):
            if self._joint:
                dq = np.einsum("bitk,bki->bti", D, theta) - np.einsum("itk,ki->ti", D0, self._theta0)[None]
            else:
                dq = (np.einsum("bitk,bk->bti", D, theta) - np.einsum("itk,k->ti", D0, self._theta0)[None]) * signs
            out.append(base[None] + dq)
        return out[0], out[1], out[2]

    def primitive_of(self, z: FloatArray) -> Any:
        """The parent with the subset's entries set from z (P,); every other number is the parent's."""
        return primitive_with(self.primitive, self.features, self.x_of(np.asarray(z, float)), demo=self.demo,
                              with_basis=self.with_basis)

    def describe(self) -> dict[str, Any]:
        return {"features": [int(i) for i in self._idx], "with_basis": self.with_basis, "n_parameters": self.size,
                "demo": self.demo, "theta_scale": self.theta_scale, "center_scale": self.center_scale,
                "log_width_scale": self.log_width_scale}


def primitive_with(parent: Any, features: list[int], x: FloatArray, *, demo: int = 0,
                   with_basis: bool = False) -> Any:
    """The parent with the searched entries set to the parameters x (P,) of :class:`ParameterSubset`.

    x is θ of the K features (K × n for coupling "joint", K for "demo", the
    demonstration column ``demo``), then with ``with_basis`` their centres
    (n × K) [s] and log widths log σ² (n × K); every other number is the
    parent's. What the Improve tab plays from a search's progress.
    """
    idx = np.asarray(features, dtype=np.intp)
    n, K = parent.n_joints, idx.size
    joint = parent.coupling == "joint"
    m = K * n if joint else K
    x = np.asarray(x, float).ravel()
    if x.size != m + (2 * n * K if with_basis else 0):
        raise ValueError(f"x: expected {m + (2 * n * K if with_basis else 0)} parameters for {K} features, "
                         f"got {x.size}")
    th = parent.theta.copy()
    if joint:
        th[idx] = x[:m].reshape(K, n)
    else:
        th[idx, demo] = x[:m]
    centers, widths = parent.centers.copy(), parent.widths.copy()
    if with_basis:
        centers[:, idx] = x[m:m + n * K].reshape(n, K)
        widths[:, idx] = np.exp(x[m + n * K:].reshape(n, K))
    return replace(parent, theta=th, centers=centers, widths=widths, lineage=None)
