"""What ``lsdp serve`` runs for live capture: the sources, the live pose, the recorder.

:class:`LiveHub` owns one :class:`~app.live.sources.Ingest` fed by a UDP
source and/or a ZeroMQ source. Source threads only validate and queue
samples; a processing thread drains the queue every :data:`TICK_S` s into
the recorder (while recording), which detects movements and commits the
samples to the store. The dashboard reads :meth:`LiveHub.status` and
:meth:`LiveHub.latest_pose`; it never waits on a source.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from app.live.recorder import Recorder, recover
from app.live.sources import Ingest, LiveSourceError, Source, UdpSource, ZmqSource
from app.live.strip import SpeedStrip

if TYPE_CHECKING:
    from app.store.store import Store

__all__ = ["LiveHub", "TICK_S", "SILENT_S", "LiveSourceError"]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: period (s) of the processing thread
TICK_S = 0.05
#: seconds without a sample after which the source counts as silent
SILENT_S = 1.0


class LiveHub:
    """Live sources, the latest pose and the recording in progress (thread-safe).

    Parameters
    ----------
    store : Store
        Where recordings go.
    joint_names : sequence of str
        The robot's joints; packets are checked and ordered against them.
    listen : (str, int) or None, default ("127.0.0.1", 9870)
        UDP address to listen on; None for no UDP source.
    zmq : str, optional
        ``tcp://HOST:PORT`` of a ZeroMQ publisher to subscribe to.
    segment : dict, optional
        Options of the online segmentation (see :class:`~app.live.recorder.Recorder`).
    """

    def __init__(self, store: Store, joint_names: Sequence[str], *,
                 listen: tuple[str, int] | None = ("127.0.0.1", 9870), zmq: str | None = None,
                 segment: dict[str, float] | None = None) -> None:
        self.store = store
        self.joint_names = tuple(joint_names)
        self.segment_options = dict(segment or {})
        self.ingest = Ingest(self._on_samples, self.joint_names)
        self.sources: list[Source] = []
        if listen is not None:
            self.sources.append(UdpSource(self.ingest, *listen))
        if zmq:
            self.sources.append(ZmqSource(self.ingest, zmq))
        self._lock = threading.Lock()
        self._inbox_t: list[FloatArray] = []
        self._inbox_q: list[FloatArray] = []
        self._latest: tuple[float, FloatArray, float] | None = None  # robot time, q, receive time
        self.strip = SpeedStrip()
        self._pose_version = 0
        self.recorder: Recorder | None = None
        self._rec_lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.recovered: list[int] = []
        self.unavailable: list[str] = []  # messages of the sources that could not open
        self.last_result: tuple[int | None, int] | None = None
        self.last_parts: list[tuple[int | None, int]] = []  # (recording id, demonstrations) of each part
        self.error = ""

    # -- life cycle -------------------------------------------------------------------------
    def start(self, *, strict: bool = False) -> LiveHub:
        """Recover interrupted recordings, open the sources and start processing.

        A source that cannot open (a UDP port another server holds, a host
        that does not resolve) is left out and listed in :attr:`unavailable`
        with its message; the rest of the server goes on (``strict=True``
        raises :class:`LiveSourceError` instead).
        """
        import scipy.signal  # noqa: F401 - import now: a first import mid-stream would stall the sources

        try:
            self.recovered = recover(self.store)
        except Exception as exc:  # noqa: BLE001 - a bad leftover must not stop the server
            log.warning("could not recover an interrupted live recording: %s", exc)
        started: list[Source] = []
        for src in self.sources:
            try:
                started.append(src.start())
            except LiveSourceError as exc:
                if strict:
                    for other in started:
                        other.stop()
                    raise
                src.state, src.error = "unavailable", str(exc)
                self.unavailable.append(str(exc))
                log.warning("live: %s", exc)
        self.sources = started
        self._thread = threading.Thread(target=self._loop, name="lsdp-live-hub", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the sources; a recording in progress is stored with what arrived."""
        for src in self.sources:
            src.stop()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._drain()
        if self.recorder is not None:
            try:
                self.stop_recording()
            except Exception:  # noqa: BLE001 - left for recovery on the next start
                log.exception("could not store the live recording on shutdown")

    @property
    def addresses(self) -> list[str]:
        """The sources' addresses (``udp://HOST:PORT``, ``tcp://…``)."""
        return [s.address for s in self.sources]

    # -- samples ----------------------------------------------------------------------------
    def _on_samples(self, t: FloatArray, q: FloatArray) -> None:
        """From a source thread: queue the samples, remember the latest pose (fast)."""
        with self._lock:
            self._inbox_t.append(t)
            self._inbox_q.append(q)
            self._latest = (float(t[-1]), q[-1], time.monotonic())
            self._pose_version += 1

    def pose_age(self) -> float | None:
        """Seconds since the newest sample arrived (None before any)."""
        with self._lock:
            return None if self._latest is None else time.monotonic() - self._latest[2]

    def latest_pose(self, max_age: float | None = None) -> tuple[int, float, FloatArray] | None:
        """(version, robot time s, q (n,) rad) of the newest sample, or None before any (or, with
        ``max_age``, when it arrived more than ``max_age`` s ago: the source has stopped)."""
        with self._lock:
            if self._latest is None:
                return None
            if max_age is not None and time.monotonic() - self._latest[2] > max_age:
                return None
            return self._pose_version, self._latest[0], self._latest[1]

    def _loop(self) -> None:
        while not self._stop.wait(TICK_S):
            try:
                self._drain()
            except Exception as exc:  # noqa: BLE001 - keep processing; show the error
                self.error = f"{type(exc).__name__}: {exc}"
                log.exception("live processing failed")

    def _drain(self) -> None:
        with self._rec_lock:
            with self._lock:
                ts, qs = self._inbox_t, self._inbox_q
                self._inbox_t, self._inbox_q = [], []
            t = np.concatenate(ts) if ts else np.zeros(0)
            q = np.concatenate(qs) if qs else np.zeros((0, len(self.joint_names)))
            if t.size:
                self.strip.push(t, q)
            rec = self.recorder
            if rec is None:
                return
            try:
                if t.size:
                    rec.add(t, q)
            finally:
                rec.flush()  # what was added reaches the store even if detection failed

    # -- recording --------------------------------------------------------------------------
    def start_recording(self, name: str | None = None) -> Recorder:
        """Start recording (samples from now on); ValueError when one is in progress."""
        with self._rec_lock:
            if self.recorder is not None:
                raise ValueError("already recording; press Stop recording first")
            with self._lock:  # what came before the button is not part of it
                self._inbox_t, self._inbox_q = [], []
            label = name or time.strftime("live %Y-%m-%d %H:%M:%S")
            self.recorder = Recorder(self.store, self.joint_names, label, segment=self.segment_options)
            return self.recorder

    def stop_recording(self) -> tuple[int | None, int]:
        """Stop and store the recording with its kept candidates: (recording id or None, demonstrations)."""
        with self._rec_lock:
            if self.recorder is None:
                raise ValueError("not recording")
            self._drain()
            rec, self.recorder = self.recorder, None
            result = rec.stop()
            self.last_result = result
            self.last_parts = list(rec.stored)
            return result

    # -- status -----------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """State and counters for the dashboard: ``state`` is "off", "unavailable" (no source could
        open: ``unavailable`` says why), "listening", "receiving",
        "refusing" (packets arrive, every one is refused: ``last_error`` says why) or "silent"
        (``silent_s`` s without data); plus the counters, the addresses and,
        while recording, ``recording`` {name, n_samples, duration_s, candidates}."""
        snap = self.ingest.counters.snapshot()
        packets_arrive = snap["packet_silent_s"] is not None and snap["packet_silent_s"] < SILENT_S
        if not self.sources:
            state = "off"
        elif snap["silent_s"] is not None and snap["silent_s"] < SILENT_S:
            state = "receiving"
        elif packets_arrive:
            state = "refusing"  # packets arrive, none is taken: never "no data" then
        elif snap["silent_s"] is None:
            state = "listening"
        else:
            state = "silent"
        if not self.sources and self.unavailable:
            state = "unavailable"
        out: dict[str, Any] = {"state": state, "addresses": self.addresses, **snap}
        out["source_errors"] = [s.error for s in self.sources if s.error]
        out["unavailable"] = list(self.unavailable)
        rec = self.recorder
        if rec is not None:
            cands = rec.candidates()
            rate = rec.segmenter.rate if rec.segmenter is not None else 0.0
            out["recording"] = {
                "name": rec.name,
                "n_samples": rec.n_samples,
                "duration_s": rec.n_samples / rate if rate else 0.0,
                "candidates": len([c for c in cands if c.kept]),
            }
        return out
