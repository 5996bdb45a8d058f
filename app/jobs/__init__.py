"""Training runs in worker processes: queue, progress, cancel (see :mod:`app.jobs.manager`).

The names below are imported lazily so that a spawned worker importing
:mod:`app.jobs.worker` does not load the store (and numpy) before it has set
its thread limits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.jobs.manager import JobManager, describe_exit
    from app.jobs.spec import (
        BUILTIN_METHODS,
        DemoData,
        JobSpec,
        build_spec,
        register_method,
        registered_methods,
        unregister_method,
    )

__all__ = [
    "BUILTIN_METHODS",
    "DemoData",
    "JobManager",
    "JobSpec",
    "build_spec",
    "describe_exit",
    "register_method",
    "registered_methods",
    "unregister_method",
]

_WHERE = {
    "JobManager": "app.jobs.manager",
    "describe_exit": "app.jobs.manager",
    "BUILTIN_METHODS": "app.jobs.spec",
    "DemoData": "app.jobs.spec",
    "JobSpec": "app.jobs.spec",
    "build_spec": "app.jobs.spec",
    "register_method": "app.jobs.spec",
    "registered_methods": "app.jobs.spec",
    "unregister_method": "app.jobs.spec",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'app.jobs' has no attribute {name!r}")
