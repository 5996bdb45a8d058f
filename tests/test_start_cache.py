"""The candidate design of the start is cached per time grid, read-only, and equals a fresh one."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.fit import start
from app.core.fit.basis import rbf_design


def test_cached_design_is_shared_read_only_and_exact() -> None:
    u = np.linspace(0.0, 1.0, 300)
    a = start._candidate_design(u, True)
    b = start._candidate_design(u.copy(), True)         # same grid, another array: a cache hit
    assert a is b and not a.flags.writeable
    _, c, s, _ = start.candidate_features(u.size)
    fresh = rbf_design(u, c, s)
    np.testing.assert_array_equal(a, fresh - fresh.mean(axis=0))
    assert start._candidate_design(u, False) is not a    # the intercept choice is part of the key
    with pytest.raises(ValueError):
        a[0, 0] = 1.0


def test_another_grid_gets_its_own_design_and_the_cache_stays_bounded() -> None:
    grids = [np.linspace(0.0, 1.0, n) for n in (50, 60, 70, 80, 90, 100)]
    designs = [start._candidate_design(u, True) for u in grids]
    assert len({id(d) for d in designs}) == len(grids)
    assert len(start._design_cache) <= start._DESIGN_CACHE_SIZE
    # a non-uniform grid of the same length is another key
    u = np.sort(np.random.default_rng(0).uniform(0, 1, 100))
    u[0], u[-1] = 0.0, 1.0
    assert start._candidate_design(u, True) is not designs[-1]
