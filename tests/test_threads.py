"""app.core.fit.threads: one BLAS thread inside a fit, re-entrant, restored on exit."""

from __future__ import annotations

import sys
import types

from threadpoolctl import threadpool_info, threadpool_limits

from app.core.fit import threads
from app.core.fit.threads import one_blas_thread


def _blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_limit_applies_nests_and_restores() -> None:
    with threadpool_limits(limits=2, user_api="blas"):   # so that a limit of 1 is visible on any machine
        _limit_applies_nests_and_restores()


def _limit_applies_nests_and_restores() -> None:
    before = _blas_threads()
    assert set(before) == {2}
    assert before, "no BLAS library loaded"
    with one_blas_thread():
        assert set(_blas_threads()) == {1}
        with one_blas_thread():
            assert set(_blas_threads()) == {1}
        assert set(_blas_threads()) == {1}          # the inner exit only counts
    assert _blas_threads() == before


def test_restored_after_an_exception() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        _restored_after_an_exception()


def _restored_after_an_exception() -> None:
    before = _blas_threads()
    assert set(before) == {2}
    try:
        with one_blas_thread():
            raise KeyError("boom")
    except KeyError:
        pass
    assert _blas_threads() == before
    with one_blas_thread():               # and the depth count is back to zero
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == before


def test_the_library_scan_is_kept_until_modules_change() -> None:
    with one_blas_thread():
        pass
    first = threads._controller()
    assert threads._controller() is first           # no re-scan per fit
    name = "_lsdp_probe_module"
    sys.modules[name] = types.ModuleType(name)      # an import since the scan
    try:
        assert threads._controller() is not first
    finally:
        del sys.modules[name]
