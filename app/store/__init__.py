"""The session store (SQLite): recordings, demonstrations, runs, primitives.

See :class:`app.store.store.Store`. The default file is
:func:`default_store_path` (``<user data dir>/lsdp-studio/session.sqlite``).
"""

from app.store.executions import ExecutionInfo
from app.store.parse import DamagedRowError
from app.store.schema import SCHEMA_VERSION, STATUSES, StoreError, StoreVersionError
from app.store.store import (
    ANALYSIS_METHODS,
    INTERRUPTED_QUEUED,
    INTERRUPTED_RUNNING,
    TERMINAL_STATUSES,
    DemoInfo,
    PrimitiveInfo,
    RecordingInfo,
    RunInfo,
    SetInfo,
    Store,
    TrashInfo,
    array_to_blob,
    blob_to_array,
    default_store_path,
)

__all__ = [
    "ANALYSIS_METHODS",
    "INTERRUPTED_QUEUED",
    "INTERRUPTED_RUNNING",
    "SCHEMA_VERSION",
    "STATUSES",
    "TERMINAL_STATUSES",
    "DamagedRowError",
    "DemoInfo",
    "ExecutionInfo",
    "PrimitiveInfo",
    "RecordingInfo",
    "RunInfo",
    "SetInfo",
    "Store",
    "TrashInfo",
    "StoreError",
    "StoreVersionError",
    "array_to_blob",
    "blob_to_array",
    "default_store_path",
]
