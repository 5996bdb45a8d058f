"""Row types of the session store (what the ``list_*``/``get_run`` methods return)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: Statuses a run cannot leave.
TERMINAL_STATUSES = ("done", "failed", "cancelled")

#: Error written to runs a crashed server left running / queued.
INTERRUPTED_RUNNING = "server stopped while running"
INTERRUPTED_QUEUED = "server stopped before the run started"


@dataclass(frozen=True)
class RecordingInfo:
    """Summary of a stored recording (no arrays).

    Attributes
    ----------
    id : int
    name, source : str
    n_samples, n_joints : int
    sample_rate : float
        Hz.
    duration : float
        Seconds, ``t[-1] - t[0]``.
    joint_names : tuple of str
    notes : tuple of str
    has_balls : bool
    n_demonstrations : int
    created : float
        Unix time, s.
    """

    id: int
    name: str
    source: str
    n_samples: int
    n_joints: int
    sample_rate: float
    duration: float
    joint_names: tuple[str, ...]
    notes: tuple[str, ...]
    has_balls: bool
    n_demonstrations: int
    created: float


@dataclass(frozen=True)
class DemoInfo:
    """A demonstration window ``[start, stop)`` (sample indices) of a recording.

    Attributes
    ----------
    id, recording_id, start, stop : int
    name : str
    n_samples : int
        ``stop - start``.
    duration : float
        Seconds, ``n_samples / sample_rate`` of the recording.
    created : float
        Unix time, s.
    """

    id: int
    recording_id: int
    start: int
    stop: int
    name: str
    n_samples: int
    duration: float
    created: float


@dataclass(frozen=True)
class RunInfo:
    """One training run as stored.

    Attributes
    ----------
    id : int
    method : str
        ``"lsdp" | "clsdp" | "dmp" | "ridge"`` (or a registered test method).
    lambda1, lambda2 : float
        Regularisers of eq. (1).
    demo_ids : tuple of int
    options : dict
        Estimator keyword arguments plus job options (``warm_start_run``).
    status : str
        ``"queued" | "running" | "done" | "failed" | "cancelled"``.
    progress : float
        Percent, 0..100.
    history : list of dict
        One entry per fit iteration (iteration, cost, residual, n_features, seconds, ...).
    timings : dict
        Seconds: ``queued`` (submit to start), ``fit``, ``total`` (submit to done), ...
    error : str or None
        Why the run failed or was cancelled.
    created, started, finished : float or None
        Unix times, s.
    primitive_id : int or None
        The primitive the run produced (latest), if any.
    """

    id: int
    method: str
    lambda1: float
    lambda2: float
    demo_ids: tuple[int, ...]
    options: dict[str, Any]
    status: str
    progress: float
    history: list[dict[str, Any]]
    timings: dict[str, Any]
    error: str | None
    created: float
    started: float | None
    finished: float | None
    primitive_id: int | None

    @property
    def is_finished(self) -> bool:
        """True when the status is terminal (done, failed, cancelled)."""
        return self.status in TERMINAL_STATUSES


@dataclass(frozen=True)
class PrimitiveInfo:
    """A stored primitive without decoding it: id, run_id, method, created."""

    id: int
    run_id: int | None
    method: str
    created: float
    size: int = field(default=0)
