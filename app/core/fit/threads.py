"""One BLAS thread inside a fit, applied once per fit.

The matrices of a fit are small (k ≤ a few hundred columns), where a
multi-threaded BLAS only adds synchronisation; worse, the dashboard and
sweep workers run several fits side by side. ``threadpoolctl.threadpool_limits``
re-scans the loaded shared libraries on every call (about 1.5–3 ms, a visible
share of a 50 ms fit), so the scan is kept in a ``ThreadpoolController``
(a limit through it costs ~0.04 ms) and made again only when modules were
imported since (a library loaded after the scan comes with an import), and a
nested limit (a fit calling the ranking path, which limits too) only counts.
The count is per thread: a limit is applied and restored by the thread that
entered it, as ``threadpool_limits`` itself requires.
"""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager
from typing import Iterator

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]

_local = threading.local()
_lock = threading.Lock()
_scan: tuple[int, ThreadpoolController] | None = None


def _controller() -> ThreadpoolController:
    """The scan of the loaded thread pools, made again when ``sys.modules`` has grown or shrunk."""
    global _scan
    key = len(sys.modules)
    with _lock:
        if _scan is None or _scan[0] != key:
            _scan = (key, ThreadpoolController())
        return _scan[1]


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit BLAS to one thread for the ``with`` block (re-entrant).

    The outermost entry of a thread applies the limit and its exit restores
    the previous thread counts; inner entries only count.
    """
    depth = getattr(_local, "depth", 0)
    limiter = _controller().limit(limits=1, user_api="blas") if depth == 0 else None
    _local.depth = depth + 1
    try:
        yield
    finally:
        _local.depth = depth
        if limiter is not None:
            limiter.restore_original_limits()
