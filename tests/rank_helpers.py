"""Synthetic primitives whose true features are known (for the ranking tests)."""

from __future__ import annotations

import numpy as np

from app.core.fit.basis import rbf_design
from app.core.model.primitive import Primitive
from app.core.rank.ranking import regularisation_path

T = np.linspace(0.0, 1.2, 240)
CENTERS = np.linspace(0.05, 1.15, 8)
WIDTHS = np.full(8, 0.005)
STRONG = (1, 4, 6)          # the features that carry the movement


def true_theta(n: int, rng: np.random.Generator, strong: float = 1.0, weak: float = 0.02) -> np.ndarray:
    """θ (8, n): rows STRONG of size ~``strong``, the others ~``weak``."""
    scale = np.full(8, weak)
    scale[list(STRONG)] = strong * np.array([1.0, 0.8, 0.6])
    signs = rng.choice([-1.0, 1.0], size=(8, n))
    return signs * scale[:, None] * rng.uniform(0.7, 1.3, size=(8, n))


def ranked_primitive(t: np.ndarray, q: np.ndarray | list[np.ndarray], *, lambda1: float = 1e-3,
                     lambda2: float = 1e-8, coupling: str = "joint",
                     centers: np.ndarray = CENTERS, widths: np.ndarray = WIDTHS) -> Primitive:
    """A primitive with fixed features, θ by least squares (+λ2) on q and the path ranking."""
    qs = [q] if coupling == "joint" else list(q)
    n = qs[0].shape[1]
    C = np.tile(centers, (n, 1))
    S = np.tile(widths, (n, 1))
    psi = rbf_design(t, C, S)                      # (n, N, k)
    pdd = rbf_design(t, C, S, 2)
    Xc = psi - psi.mean(axis=1, keepdims=True)
    Q = np.stack(qs, axis=2)                       # (N, n, d)
    means = Q.mean(axis=0)
    Yc = Q - means
    if coupling == "joint":
        X, Xdd, Y = Xc[0], pdd[0], Yc[:, :, 0]
    else:
        N = t.size
        X, Xdd = Xc.reshape(n * N, -1), pdd.reshape(n * N, -1)
        Y = np.transpose(Yc, (1, 0, 2)).reshape(n * N, -1)
    G = X.T @ X + lambda2 * Xdd.T @ Xdd
    theta = np.linalg.solve(G, X.T @ Y)
    if coupling == "joint":
        intercepts = (means[:, 0] - psi.mean(axis=1)[0] @ theta)[:, None]
    else:
        intercepts = means - psi.mean(axis=1) @ theta
    r = regularisation_path(X, Xdd, Y, lambda1=lambda1, lambda2=lambda2)
    return Primitive(
        method="lsdp" if coupling == "joint" else "clsdp", joint_names=tuple(f"j{i}" for i in range(n)),
        t_start=float(t[0]), t_end=float(t[-1]), lambda1=lambda1, lambda2=lambda2,
        centers=C, widths=S, theta=theta, intercepts=intercepts, coupling=coupling,
        ranking=r.to_dict(), demonstrations=[{"source": "synthetic", "n_samples": int(t.size)}] * len(qs),
    )


def signal(rng: np.random.Generator, n: int = 3, noise: float = 0.002, t: np.ndarray = T) -> np.ndarray:
    """q (N, n) from the true θ plus white noise and an offset."""
    th = true_theta(n, rng)
    return rbf_design(t, CENTERS, WIDTHS) @ th + 0.3 + noise * rng.normal(size=(t.size, n))


def coupled_signals(rng: np.random.Generator, d: int = 5, n: int = 2, spread: float = 0.05,
                    noise: float = 0.003, strong: tuple[int, ...] = STRONG) -> list[np.ndarray]:
    """d demonstrations of a cLSDP-shaped model: θ_j (8,) shared by the n joints, rows ``strong`` large."""
    scale = np.full(8, 0.02)
    scale[list(strong)] = np.array([1.0, 0.8, 0.6])[: len(strong)]
    base = scale * rng.choice([-1.0, 1.0], size=8)
    psi = rbf_design(T, CENTERS, WIDTHS)
    out = []
    for _ in range(d):
        th = base * (1.0 + spread * rng.normal(size=8))
        q = np.tile((psi @ th)[:, None], (1, n)) + np.arange(n) * 0.1
        out.append(q + noise * rng.normal(size=q.shape))
    return out
