"""app.core.threads: one BLAS thread inside fits, re-entrant, restored afterwards."""

from __future__ import annotations

from threadpoolctl import threadpool_info

from app.core.threads import one_blas_thread


def _blas_threads() -> list[int]:
    return [int(i["num_threads"]) for i in threadpool_info() if i.get("user_api") == "blas"]


def test_limit_applies_nests_and_restores() -> None:
    before = _blas_threads()
    with one_blas_thread():
        assert all(n == 1 for n in _blas_threads())
        with one_blas_thread():                      # nested: still one thread
            assert all(n == 1 for n in _blas_threads())
        assert all(n == 1 for n in _blas_threads())  # the inner exit did not restore
    assert _blas_threads() == before


def test_restored_after_an_exception() -> None:
    before = _blas_threads()
    try:
        with one_blas_thread():
            raise KeyError("boom")
    except KeyError:
        pass
    assert _blas_threads() == before
    with one_blas_thread():               # and the depth count is back to zero
        assert all(n == 1 for n in _blas_threads())
    assert _blas_threads() == before
