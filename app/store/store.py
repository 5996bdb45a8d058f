"""The session store: one SQLite file holding everything a session has.

Recordings (arrays as ``.npy`` blobs), demonstrations (windows into
recordings), training runs (settings, status, progress, history, timings) and
the primitives they learned (``Primitive.to_json()`` text). The store is the
only place state lives; the dashboard holds handles to it, not truth.

Concurrency
-----------
One :class:`Store` owns one connection guarded by a re-entrant lock, so it can
be shared by the dashboard's threads. The file is in WAL mode, so several
``Store`` objects (threads, processes) may open the same file: readers never
block, writers queue (``busy_timeout``). Every write transaction bumps a
``data_version`` counter kept in the ``meta`` table, so it is visible to every
connection and process; the UI polls :attr:`Store.data_version` to refresh.

Times are Unix times in seconds (``time.time()``).
"""

from __future__ import annotations

from app.store.base import StoreBase, default_store_path
from app.store.curation import CurationMixin
from app.store.blobs import array_to_blob, blob_to_array
from app.store.demos import DemosMixin
from app.store.executions import ExecutionsMixin
from app.store.primitives import PrimitivesMixin
from app.store.recordings import RecordingsMixin
from app.store.rows import (
    ANALYSIS_METHODS,
    INTERRUPTED_QUEUED,
    INTERRUPTED_RUNNING,
    TERMINAL_STATUSES,
    DemoInfo,
    PrimitiveInfo,
    RecordingInfo,
    RunInfo,
    SetInfo,
    TrashInfo,
)
from app.store.runs import RunsMixin
from app.store.schema import SCHEMA_VERSION, StoreError
from app.store.trash import TrashMixin


class Store(RecordingsMixin, DemosMixin, RunsMixin, PrimitivesMixin, CurationMixin, TrashMixin, ExecutionsMixin,
            StoreBase):
    """The session store on a SQLite file.

    Parameters
    ----------
    path : str or Path
        The database file; created (with its directory) when missing, migrated
        when older.
    read_only : bool
        Open without write access (no creation, no migration).
    timeout : float
        Seconds to wait for another writer before failing (``busy_timeout``).

    Raises
    ------
    StoreError
        ``path`` is a directory, not a SQLite database, or another
        application's database.
    StoreVersionError
        The file was written by a newer lsdp-studio.

    Notes
    -----
    Thread-safe: one connection, guarded by a re-entrant lock. Use as a
    context manager or call :meth:`close`.
    """


__all__ = [
    "ANALYSIS_METHODS",
    "INTERRUPTED_QUEUED",
    "INTERRUPTED_RUNNING",
    "DemoInfo",
    "PrimitiveInfo",
    "RecordingInfo",
    "RunInfo",
    "SetInfo",
    "TrashInfo",
    "SCHEMA_VERSION",
    "Store",
    "StoreError",
    "TERMINAL_STATUSES",
    "array_to_blob",
    "blob_to_array",
    "default_store_path",
]
