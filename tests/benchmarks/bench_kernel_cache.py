"""The numba kernel's cache, damaged every way (moved from ``make test`` for its time:
four processes that each compile the kernel, tens of seconds on 2 cores): a truncated
index file, then a truncated data file, each costing one recompilation and rewritten,
then a process that reads the rewritten cache. ``make test`` keeps the data-file case
(tests/test_engine.py::test_kernel_recovers_from_a_damaged_cache)."""

from __future__ import annotations

from pathlib import Path

from test_engine import check_damaged_cache


def test_kernel_recovers_from_every_damaged_cache_file(tmp_path: Path) -> None:
    env = {"NUMBA_CACHE_LOCATOR_CLASSES": "UserProvidedCacheLocator", "NUMBA_CACHE_DIR": str(tmp_path)}
    check_damaged_cache(tmp_path, env, damages=("index", "data"), reload=True)
