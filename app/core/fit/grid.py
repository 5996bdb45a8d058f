"""The uniform start grids: the ladder of grid sizes and each grid's centres and widths (normalised time).

The start (:mod:`app.core.fit.start`) chooses its grid from this ladder and
λ1_max (:mod:`app.core.fit.scaling`) is taken over the same candidate features,
so both draw on this one definition.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["GRID_LADDER", "GRID_WIDTH_FACTOR", "MAX_START", "grid_ladder", "grid_features"]

FloatArray = NDArray[np.float64]

#: Sizes of the uniform start grids (centres including both ends) an adaptive
#: start chooses from; λ1_max is taken over all of them that the sampling supports.
GRID_LADDER = (5, 7, 9, 11, 13, 17, 21, 25, 33, 41, 49, 65, 81, 97, 129)

#: Initial σ = this × grid spacing (the start's width factor).
GRID_WIDTH_FACTOR = 1.5

#: Largest ladder grid a start (and hence λ1_max) draws candidate features from.
MAX_START = 65


def grid_ladder(n_samples: int) -> tuple[int, ...]:
    """Grid sizes of :data:`GRID_LADDER` (≤ :data:`MAX_START`) with a spacing of at least two samples."""
    top = min(max(5, (int(n_samples) - 1) // 2 + 1), MAX_START)
    return tuple(k for k in GRID_LADDER if k <= top) or (GRID_LADDER[0],)


def grid_features(k: int, width_factor: float = GRID_WIDTH_FACTOR) -> tuple[FloatArray, FloatArray]:
    """Centres (k,) and widths σ² (k,) of a uniform grid on normalised time [0, 1]."""
    if k <= 1:
        return np.array([0.5]), np.array([(0.5 * width_factor) ** 2])
    c = np.linspace(0.0, 1.0, k)
    return c, np.full(k, (width_factor / (k - 1)) ** 2)
