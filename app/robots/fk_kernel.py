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
    for m in range(M):
        r00, r01, r02 = 1.0, 0.0, 0.0
        r10, r11, r12 = 0.0, 1.0, 0.0
        r20, r21, r22 = 0.0, 0.0, 1.0
        p0 = 0.0
        p1 = 0.0
        p2 = 0.0
        for s in range(S):
            o0, o1, o2 = opos[s, 0], opos[s, 1], opos[s, 2]
            p0 += r00 * o0 + r01 * o1 + r02 * o2
            p1 += r10 * o0 + r11 * o1 + r12 * o2
            p2 += r20 * o0 + r21 * o1 + r22 * o2
            if kind[s] == 1:
                q = cfg[m, column[s]] * mult[s] + off[s]
                sq = math.sin(q)
                cq = 1.0 - math.cos(q)
                f00 = origin[s, 0, 0] + sq * o_k[s, 0, 0] + cq * o_k2[s, 0, 0]
                f01 = origin[s, 0, 1] + sq * o_k[s, 0, 1] + cq * o_k2[s, 0, 1]
                f02 = origin[s, 0, 2] + sq * o_k[s, 0, 2] + cq * o_k2[s, 0, 2]
                f10 = origin[s, 1, 0] + sq * o_k[s, 1, 0] + cq * o_k2[s, 1, 0]
                f11 = origin[s, 1, 1] + sq * o_k[s, 1, 1] + cq * o_k2[s, 1, 1]
                f12 = origin[s, 1, 2] + sq * o_k[s, 1, 2] + cq * o_k2[s, 1, 2]
                f20 = origin[s, 2, 0] + sq * o_k[s, 2, 0] + cq * o_k2[s, 2, 0]
                f21 = origin[s, 2, 1] + sq * o_k[s, 2, 1] + cq * o_k2[s, 2, 1]
                f22 = origin[s, 2, 2] + sq * o_k[s, 2, 2] + cq * o_k2[s, 2, 2]
            else:
                f00, f01, f02 = origin[s, 0, 0], origin[s, 0, 1], origin[s, 0, 2]
                f10, f11, f12 = origin[s, 1, 0], origin[s, 1, 1], origin[s, 1, 2]
                f20, f21, f22 = origin[s, 2, 0], origin[s, 2, 1], origin[s, 2, 2]
            t00 = r00 * f00 + r01 * f10 + r02 * f20
            t01 = r00 * f01 + r01 * f11 + r02 * f21
            t02 = r00 * f02 + r01 * f12 + r02 * f22
            t10 = r10 * f00 + r11 * f10 + r12 * f20
            t11 = r10 * f01 + r11 * f11 + r12 * f21
            t12 = r10 * f02 + r11 * f12 + r12 * f22
            t20 = r20 * f00 + r21 * f10 + r22 * f20
            t21 = r20 * f01 + r21 * f11 + r22 * f21
            t22 = r20 * f02 + r21 * f12 + r22 * f22
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = t00, t01, t02, t10, t11, t12, t20, t21, t22
            if kind[s] == 2:
                q = cfg[m, column[s]] * mult[s] + off[s]
                a0, a1, a2 = axis[s, 0], axis[s, 1], axis[s, 2]
                p0 += q * (r00 * a0 + r01 * a1 + r02 * a2)
                p1 += q * (r10 * a0 + r11 * a1 + r12 * a2)
                p2 += q * (r20 * a0 + r21 * a1 + r22 * a2)
        rot[m, 0, 0], rot[m, 0, 1], rot[m, 0, 2] = r00, r01, r02
        rot[m, 1, 0], rot[m, 1, 1], rot[m, 1, 2] = r10, r11, r12
        rot[m, 2, 0], rot[m, 2, 1], rot[m, 2, 2] = r20, r21, r22
        pos[m, 0] = p0
        pos[m, 1] = p1
        pos[m, 2] = p2


chain_kernel = _Kernel(_chain_kernel)
