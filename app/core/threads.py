"""One BLAS thread inside a fit, applied once per fit.

The matrices of a fit are small (k ≤ a few hundred columns), where a
multi-threaded BLAS only adds synchronisation; worse, the dashboard and
sweep workers run several fits side by side. ``threadpoolctl.threadpool_limits``
re-scans the loaded shared libraries on every call (about 1.5 ms, a visible
share of a 50 ms fit), so a nested limit (a fit calling the ranking path,
which limits too) only counts instead of scanning again. The count is per
thread: a limit is applied and restored by the thread that entered it, as
``threadpool_limits`` itself requires. (A controller cached for the whole
process would miss libraries loaded after it was made.)
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from typing import Iterator

from threadpoolctl import threadpool_limits

__all__ = ["one_blas_thread"]

_local = threading.local()


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit BLAS to one thread for the ``with`` block (re-entrant).

    The outermost entry of a thread applies the limit and its exit restores
    the previous thread counts; inner entries only count.
    """
    depth = getattr(_local, "depth", 0)
    limiter = threadpool_limits(limits=1, user_api="blas") if depth == 0 else None
    _local.depth = depth + 1
    try:
        yield
    finally:
        _local.depth = depth
        if limiter is not None:
            limiter.restore_original_limits()
