"""Generated test movements of other kinds than the WAM serves (issue 11 benchmarks).

Shapes (bumps, sines, chirps, minimum-jerk point-to-point moves, smoothed
steps), units (rad, deg, mm), durations (0.3 s … 20 s), sample counts, joint
counts (1 … 12) and mirrored joints (q2 = −q1). Deterministic (seeded).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Movement:
    name: str
    t: np.ndarray
    q: np.ndarray
    demos: list[np.ndarray]   # d demonstrations of the same kind (cLSDP), the first is q


def _shape(kind: str, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if kind == "bumps":
        out = np.zeros_like(u)
        for _ in range(rng.integers(2, 6)):
            out += rng.normal() * np.exp(-0.5 * ((u - rng.uniform(0.1, 0.9)) / rng.uniform(0.04, 0.2)) ** 2)
        return out
    if kind == "sines":
        return sum(rng.normal() * np.sin(2 * np.pi * rng.uniform(0.5, 4.0) * u + rng.uniform(0, 6)) for _ in range(3))
    if kind == "chirp":
        return np.sin(2 * np.pi * (1.0 + 4.0 * u) * u) * rng.uniform(0.5, 1.5)
    if kind == "minjerk":
        a, b = rng.normal(size=2)
        s = np.clip((u - 0.2) / 0.6, 0, 1)
        return a + (b - a) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    if kind == "steps":
        levels = np.cumsum(rng.normal(size=4))
        out = np.interp(u, [0, 0.25, 0.5, 0.75, 1.0], np.r_[levels, levels[-1]])
        k = np.exp(-0.5 * (np.linspace(-3, 3, 31)) ** 2)
        return np.convolve(np.pad(out, 15, mode="edge"), k / k.sum(), mode="valid")
    raise ValueError(kind)


SPECS = [
    # name, shape, joints, samples, duration [s], unit factor, mirrored
    ("bumps-3j-rad", "bumps", 3, 300, 1.0, 1.0, False),
    ("bumps-7j-deg", "bumps", 7, 500, 1.5, 180 / np.pi, False),
    ("bumps-2j-mm-slow", "bumps", 2, 400, 20.0, 1000.0, False),
    ("sines-1j", "sines", 1, 250, 2.0, 1.0, False),
    ("sines-4j-fast", "sines", 4, 600, 0.3, 1.0, False),
    ("sines-7j-mm", "sines", 7, 500, 5.0, 1000.0, False),
    ("chirp-2j", "chirp", 2, 800, 1.0, 1.0, False),
    ("chirp-3j-deg-slow", "chirp", 3, 500, 10.0, 180 / np.pi, False),
    ("minjerk-7j", "minjerk", 7, 500, 1.0, 1.0, False),
    ("minjerk-12j-mm", "minjerk", 12, 300, 3.0, 1000.0, False),
    ("minjerk-1j-short", "minjerk", 1, 120, 0.5, 1.0, False),
    ("steps-3j", "steps", 3, 500, 2.0, 1.0, False),
    ("steps-5j-deg", "steps", 5, 700, 4.0, 180 / np.pi, False),
    ("mirror-bumps-2j", "bumps", 1, 400, 1.0, 1.0, True),
    ("mirror-sines-4j", "sines", 2, 500, 2.0, 1.0, True),
    ("mirror-minjerk-2j-mm", "minjerk", 1, 300, 1.0, 1000.0, True),
    ("bumps-12j-long", "bumps", 12, 1500, 3.0, 1.0, False),
    ("sines-2j-dense", "sines", 2, 2000, 1.0, 1.0, False),
    ("chirp-7j-mm", "chirp", 7, 500, 1.0, 1000.0, False),
    ("steps-2j-slow", "steps", 2, 300, 8.0, 1.0, False),
    ("mix-7j", "mix", 7, 500, 1.2, 1.0, False),
    ("mirror-mix-6j-deg", "mix", 3, 500, 1.0, 180 / np.pi, True),
]


def make(spec: tuple, seed: int, d: int = 3) -> Movement:
    name, kind, n, N, T, unit, mirrored = spec
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, T, N)
    u = t / T
    kinds = ["bumps", "sines", "chirp", "minjerk", "steps"]
    base = np.column_stack([_shape(kinds[j % 5] if kind == "mix" else kind, u, rng) for j in range(n)])
    demos = []
    for _ in range(d):
        warp = u + 0.03 * rng.normal() * np.sin(np.pi * u)            # a slightly different timing
        q = np.column_stack([np.interp(warp, u, base[:, j]) for j in range(n)])
        q = q * rng.uniform(0.9, 1.1) + 0.05 * rng.normal(size=(1, n)) + 0.002 * rng.normal(size=q.shape)
        if mirrored:
            q = np.hstack([q, -q])
        demos.append(unit * q)
    return Movement(name, t, demos[0], demos)


def quality(t, q, prim, demo: int = 0, frontier_too: bool = True) -> tuple[float, float]:
    """(relative residual ‖q − q̂‖ / ‖q − mean‖, frontier ratio) of a primitive on (t, q).

    The frontier ratio is the primitive's acceleration norm over the least one any trajectory within the
    same residual has (:func:`app.core.evaluate.frontier.frontier`); NaN when ``frontier_too`` is False.
    """
    from app.core.evaluate.frontier import frontier

    qh = prim.evaluate(t, demo=demo)
    res = float(np.linalg.norm(q - qh))
    rel = res / max(float(np.linalg.norm(q - q.mean(axis=0))), 1e-300)
    if not frontier_too:
        return rel, float("nan")
    acc = float(np.linalg.norm(prim.evaluate(t, derivative=2, demo=demo)))
    fr = float(frontier(t, q, res))
    return rel, acc / fr if fr > 0 else float("inf")


def movements(d: int = 3) -> list[Movement]:
    """The ≥ 20 generated movements of the benchmarks, each with d demonstrations."""
    return [make(spec, seed=100 + i, d=d) for i, spec in enumerate(SPECS)]
