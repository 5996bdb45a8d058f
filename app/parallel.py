"""Where parallel work runs: joblib's loky processes, a Dask cluster, or this process.

One choice for every batch of independent work the studio hands out (the
fits of a λ sweep, :mod:`app.jobs.sweep`; the rollouts of a policy search,
:mod:`app.improve.service`): :func:`backend` turns ``n_jobs`` and an optional
Dask scheduler address into the keyword arguments of :class:`joblib.Parallel`
— the ``loky`` process backend with ``n_jobs`` workers, joblib's ``dask``
backend on a :class:`distributed.Client` connected to the scheduler (every
worker of the cluster), or sequential — and says which it is.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["Backend", "ParallelError", "backend"]


class ParallelError(RuntimeError):
    """The parallel backend cannot be used (e.g. the Dask scheduler cannot be reached)."""


@dataclass(frozen=True)
class Backend:
    """A chosen backend.

    Attributes
    ----------
    kwargs : dict
        Keyword arguments for :class:`joblib.Parallel`.
    description : str
        ``"sequential"``, ``"loky (n processes)"`` or ``"dask (tcp://…, n workers)"``.
    workers : int
        How many tasks run at once (1 sequential; ``n_jobs`` for loky, -1 → the
        machine's cores; the cluster's workers for Dask, at least 1).
    """

    kwargs: dict[str, Any]
    description: str
    workers: int

    @property
    def sequential(self) -> bool:
        return self.description == "sequential"


@contextlib.contextmanager
def backend(n_jobs: int = 1, dask: str | None = None, timeout: float = 10.0, *,
            error: type[Exception] = ParallelError) -> Iterator[Backend]:
    """The backend for ``n_jobs`` / ``dask`` (module docstring), open for the ``with`` block.

    Parameters
    ----------
    n_jobs : int
        loky worker processes (1: sequential, in this process; -1: all cores).
        Ignored with ``dask``.
    dask : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); the client is closed
        when the block ends.
    timeout : float
        Seconds to wait for the scheduler.
    error : exception type
        Raised (with the address and the reason) when the scheduler cannot be reached.
    """
    if dask is None:
        if n_jobs == 1:
            yield Backend({"n_jobs": 1, "backend": "sequential"}, "sequential", 1)
        else:
            import os

            workers = (os.cpu_count() or 1) if n_jobs == -1 else int(n_jobs)
            yield Backend({"n_jobs": n_jobs, "backend": "loky"}, f"loky ({n_jobs} processes)", workers)
        return
    import joblib
    from distributed import Client

    try:
        client = Client(dask, timeout=f"{timeout}s", set_as_default=True)
    except (OSError, TimeoutError, ValueError) as exc:
        raise error(f"cannot reach the Dask scheduler at {dask}: {exc}") from None
    try:
        workers = len(client.scheduler_info().get("workers", {}))
        with joblib.parallel_config(backend="dask"):
            yield Backend({"n_jobs": -1}, f"dask ({dask}, {workers} workers)", max(1, workers))
    finally:
        client.close()
