"""Compiled forward kinematics of one frame chain over many configurations.

The chain of :class:`app.robots.kinematics.FrameChain` is flattened into
arrays (constant factor O, its products with the axis' cross-product matrix
O K and O K², the joint kind, column, mimic multiplier and offset) and the
running product ``T ← T · O · Rot(axis, q)`` is evaluated per configuration in
one compiled pass (numba), with Rot written as ``I + sin q K + (1 − cos q) K²``
(Rodrigues): about 20× faster than composing stacks of 3 × 3 matrices in numpy
for the (B·N) configurations of a batch of rollouts. The numbers are those of
the numpy composition up to rounding (same products, possibly fused).

Compiled code is cached like :mod:`app.core.fit.kernels` (one compilation per
machine, ~1 s; a damaged cache is recompiled).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from app.core.fit.kernels import _Kernel

__all__ = ["chain_kernel"]

FloatArray = NDArray[np.float64]


def _chain_kernel(cfg: FloatArray, origin: FloatArray, o_k: FloatArray, o_k2: FloatArray,
                  opos: FloatArray, kind: NDArray[np.int64], axis: FloatArray, column: NDArray[np.int64],
                  mult: FloatArray, off: FloatArray, rot: FloatArray, pos: FloatArray) -> None:
    """Fill ``rot`` (M, 3, 3) and ``pos`` (M, 3) for configurations ``cfg`` (M, n_cfg).

    ``kind`` 0 fixed, 1 revolute, 2 prismatic; per step s: ``origin[s]``,
    ``o_k[s]``, ``o_k2[s]`` (3, 3), ``opos[s]`` (3,), ``axis[s]`` (3,),
    ``column[s]``, ``mult[s]``, ``off[s]``.
    """
    M = cfg.shape[0]
    S = kind.shape[0]
    R = np.empty((3, 3))
    F = np.empty((3, 3))
    T = np.empty((3, 3))
    for m in range(M):
        for i in range(3):
            for j in range(3):
                R[i, j] = 1.0 if i == j else 0.0
        p0 = 0.0
        p1 = 0.0
        p2 = 0.0
        for s in range(S):
            # p <- p + R @ opos
            p0 += R[0, 0] * opos[s, 0] + R[0, 1] * opos[s, 1] + R[0, 2] * opos[s, 2]
            p1 += R[1, 0] * opos[s, 0] + R[1, 1] * opos[s, 1] + R[1, 2] * opos[s, 2]
            p2 += R[2, 0] * opos[s, 0] + R[2, 1] * opos[s, 1] + R[2, 2] * opos[s, 2]
            if kind[s] == 1:
                q = cfg[m, column[s]] * mult[s] + off[s]
                sq = math.sin(q)
                cq = 1.0 - math.cos(q)
                for i in range(3):
                    for j in range(3):
                        F[i, j] = origin[s, i, j] + sq * o_k[s, i, j] + cq * o_k2[s, i, j]
            else:
                for i in range(3):
                    for j in range(3):
                        F[i, j] = origin[s, i, j]
            for i in range(3):
                for j in range(3):
                    T[i, j] = R[i, 0] * F[0, j] + R[i, 1] * F[1, j] + R[i, 2] * F[2, j]
            for i in range(3):
                for j in range(3):
                    R[i, j] = T[i, j]
            if kind[s] == 2:
                q = cfg[m, column[s]] * mult[s] + off[s]
                p0 += q * (R[0, 0] * axis[s, 0] + R[0, 1] * axis[s, 1] + R[0, 2] * axis[s, 2])
                p1 += q * (R[1, 0] * axis[s, 0] + R[1, 1] * axis[s, 1] + R[1, 2] * axis[s, 2])
                p2 += q * (R[2, 0] * axis[s, 0] + R[2, 1] * axis[s, 1] + R[2, 2] * axis[s, 2])
        for i in range(3):
            for j in range(3):
                rot[m, i, j] = R[i, j]
        pos[m, 0] = p0
        pos[m, 1] = p1
        pos[m, 2] = p2


chain_kernel = _Kernel(_chain_kernel)
