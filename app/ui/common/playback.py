"""The player: one thread per dashboard that advances the playback clock and
renders frames at a fixed rate, driven by the server's clock (never the
browser's).

The thread owns every per-frame scene update (robot, ghost, markers) so two
ViserUrdf instances are never driven from two threads. GUI callbacks only
change the player's state (play, pause, seek, speed) and ask for a redraw.
"""

from __future__ import annotations

import collections
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

def _locked(name: str, doc: str) -> property:
    """A read-only property returning ``self.<name>`` under ``self._lock``."""

    def get(self: Player) -> Any:
        with self._lock:
            return getattr(self, name)

    return property(get, doc=doc)


class Player:
    """Playback clock plus the thread that renders it.

    Parameters
    ----------
    render : callable(time: float) -> None
        Draws the frame at ``time`` seconds (called from the player thread).
    on_tick : callable(time: float, playing: bool) -> None, optional
        Called after each rendered frame (e.g. to move the Time slider).
    on_state : callable(playing: bool) -> None, optional
        Called when playing starts or stops (e.g. to relabel Play/Pause).
    poll : callable() -> None, optional
        Called every ``poll_period`` seconds from the same thread (used to
        notice store changes made by another tab or process).
    rate_hz : float
        Frame rate of the player thread, 30–60 Hz.
    """

    def __init__(
        self,
        render: Callable[[float], None],
        *,
        on_tick: Callable[[float, bool], None] | None = None,
        on_state: Callable[[bool], None] | None = None,
        poll: Callable[[], None] | None = None,
        poll_period: float = 0.5,
        rate_hz: float = 30.0,
    ) -> None:
        if not 1.0 <= rate_hz <= 120.0:
            raise ValueError(f"rate_hz must be within 1..120 Hz, got {rate_hz}")
        self._render = render
        self._on_tick = on_tick
        self._on_state = on_state
        self._poll = poll
        self.poll_period = float(poll_period)
        self.rate_hz = float(rate_hz)
        self._lock = threading.RLock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._time = 0.0
        self._duration = 0.0
        self._playing = False
        self._speed = 1.0
        self._loop = True
        self._dirty = True
        self.frame_seconds: collections.deque[float] = collections.deque(maxlen=600)
        self.frames = 0

    # --- state -------------------------------------------------------------
    time = _locked("_time", "Current playback time in seconds.")
    duration = _locked("_duration", "Length of the clip being played in seconds.")
    playing = _locked("_playing", "True while the clock runs.")
    speed = _locked("_speed", "Playback speed factor, 0.25..2.")
    loop = _locked("_loop", "Start again at the end.")

    @speed.setter
    def speed(self, value: float) -> None:
        value = float(value)
        if not 0.25 <= value <= 2.0:
            raise ValueError(f"speed must be within 0.25..2, got {value}")
        with self._lock:
            self._speed = value

    @loop.setter
    def loop(self, value: bool) -> None:
        with self._lock:
            self._loop = bool(value)

    def set_duration(self, duration: float, *, rewind: bool = True) -> None:
        """Set the clip length (seconds); ``rewind`` moves the clock to 0."""
        with self._lock:
            self._duration = max(float(duration), 0.0)
            self._time = 0.0 if rewind else min(self._time, self._duration)
            self._dirty = True
        self._wake.set()

    def play(self) -> None:
        """Start playing (from the start when at the end of a clip)."""
        with self._lock:
            if self._playing:
                return
            if self._time >= self._duration:
                self._time = 0.0
            self._playing = True
        self._notify_state(True)
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            if not self._playing:
                return
            self._playing = False
            self._dirty = True
        self._notify_state(False)
        self._wake.set()

    def toggle(self) -> None:
        """Play when paused, pause when playing."""
        if self.playing:
            self.pause()
        else:
            self.play()

    def seek(self, time_s: float) -> None:
        """Move the clock to ``time_s`` seconds (clamped to the clip)."""
        with self._lock:
            self._time = min(max(float(time_s), 0.0), self._duration)
            self._dirty = True
        self._wake.set()

    def step(self, frames: int = 1) -> None:
        """Pause and move by ``frames`` player frames (negative: back)."""
        self.pause()
        self.seek(self.time + frames / self.rate_hz)

    def request_render(self) -> None:
        """Redraw the current frame soon (after the clip changed)."""
        with self._lock:
            self._dirty = True
        self._wake.set()

    # --- thread ------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="lsdp-player", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and wait for it (at most ``timeout`` seconds)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _notify_state(self, playing: bool) -> None:
        if self._on_state is not None:
            try:
                self._on_state(playing)
            except Exception:  # a broken listener must not kill playback
                traceback.print_exc()

    def _advance(self, dt: float) -> tuple[float, bool, bool, bool]:
        """Advance the clock by ``dt`` wall seconds; returns (time, playing,
        draw?, stopped-at-end?)."""
        with self._lock:
            ended = False
            if self._playing:
                self._time += dt * self._speed
                if self._time >= self._duration:
                    if self._loop and self._duration > 0:
                        self._time = self._time % self._duration
                    else:
                        self._time = self._duration
                        self._playing = False
                        ended = True
                draw = True
            else:
                draw = self._dirty
            self._dirty = False
            return self._time, self._playing, draw, ended

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        last = time.monotonic()
        next_poll = last
        deadline = last
        was_playing = False
        while not self._stop.is_set():
            now = time.monotonic()
            # The clock only runs over intervals spent playing: a pause's
            # idle wait must not be added when playing resumes.
            t, playing, draw, ended = self._advance(now - last if was_playing else 0.0)
            last = now
            was_playing = playing
            if draw:
                t0 = time.perf_counter()
                try:
                    self._render(t)
                    if self._on_tick is not None:
                        self._on_tick(t, playing)
                except Exception:
                    traceback.print_exc()
                self.frame_seconds.append(time.perf_counter() - t0)
                self.frames += 1
            if ended:
                self._notify_state(False)
            if self._poll is not None and now >= next_poll:
                next_poll = now + self.poll_period
                try:
                    self._poll()
                except Exception:
                    traceback.print_exc()
            # Sleep to the next frame on a fixed schedule (sleep overshoot does
            # not accumulate); while paused, wake early on a state change.
            if playing:
                deadline += period
                late = time.monotonic()
                if deadline < late - period:  # fell behind: do not try to catch up
                    deadline = late
                if deadline > late:
                    self._stop.wait(deadline - late)
            else:
                self._wake.wait(period if draw else min(self.poll_period, 0.1))
                self._wake.clear()
                deadline = time.monotonic()
