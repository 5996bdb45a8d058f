"""Row types of the session store (what the ``list_*``/``get_run`` methods return)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: Job methods whose runs are analyses (a λ sweep, a ranking-stability check),
#: not trainings: kept out of the runs table and never a "latest run".
ANALYSIS_METHODS = ("sweep", "ranking-stability")

#: Flags a demonstration can have (None: not judged yet).
FLAGS = ("keep", "reject")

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
    flag : str or None
        ``"keep"``, ``"reject"`` (left out of training sets unless asked for) or None (not judged).
    note : str
        Free text.
    recording_name : str
        Name of its recording (lists across recordings).
    recording_samples : int
        Samples of its recording (the limit of a trim).
    """

    id: int
    recording_id: int
    start: int
    stop: int
    name: str
    n_samples: int
    duration: float
    created: float
    flag: str | None = None
    note: str = ""
    recording_name: str = ""
    recording_samples: int = 0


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
    name, note : str
        A name and a note the user gave ("" when none).
    pinned : bool
        Kept at the top of the runs table.
    metrics : dict
        Table-1 numbers cached per demonstration: ``{"<demo_id>": {"start", "stop",
        "n_parameters", "parameters", "residual_norm", "acceleration_norm"}}``
        (``{"start", "stop", "none": True}`` when the primitive cannot play it).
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
    name: str = ""
    note: str = ""
    pinned: bool = False
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def kind(self) -> str:
        """``"analysis"`` for the job methods that assess rather than train
        (:data:`ANALYSIS_METHODS`: λ sweeps, ranking stability), else ``"training"``."""
        return "analysis" if self.method in ANALYSIS_METHODS else "training"

    @property
    def is_partial(self) -> bool:
        """True for a cancelled run that kept the model reached so far."""
        return self.status == "cancelled" and self.primitive_id is not None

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


@dataclass(frozen=True)
class SetInfo:
    """A named set of demonstrations (from any recordings), in the user's order.

    Attributes
    ----------
    id : int
    name, note : str
    demo_ids : tuple of int
        Members in order (rejected ones included; see ``Store.set_demo_ids``).
    created : float
        Unix time, s.
    """

    id: int
    name: str
    note: str
    demo_ids: tuple[int, ...]
    created: float


@dataclass(frozen=True)
class TrashInfo:
    """A deleted item that :meth:`Store.undo_delete` can bring back.

    Attributes
    ----------
    id : int
    kind : str
        ``"recording" | "demonstration" | "run" | "set"``.
    label : str
        What was deleted ("recording 3 'serve'").
    deleted : float
        Unix time, s.
    """

    id: int
    kind: str
    label: str
    deleted: float
