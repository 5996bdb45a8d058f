"""Playing the clip (a mixin of :class:`~app.ui.common.view.ClientView`): frames, the time slider, the keys.

The player thread (:class:`~app.ui.common.playback.Player`) calls
``_render`` for every frame and ``_on_tick`` / ``_on_play_state`` when its
clock or state changes; the Playback folder's widgets and the tab's hotkeys
move it. It reads the view's ``_clip``, ``scene``, ``plots``, ``player`` and
the Playback folder's widgets.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import viser

__all__ = ["PlayerControls"]


class PlayerControls:
    """The playback of a :class:`~app.ui.common.view.ClientView` (see the module docstring)."""

    def _finish_build(self) -> None:
        """The view is whole: a Play click that came before is played now."""
        with self.lock:
            self._built = True
            if self._early_play:
                self._early_play = False
                self.player.toggle()

    def _on_play_click(self, _event: Any) -> None:
        with self.lock:
            if not self._built:  # (the page shows Play before the rest of the view is built)
                self._early_play = not self._early_play
                return
        self.player.toggle()

    def playback_time(self) -> float:
        """Current playback time in seconds."""
        return self.player.time

    # ------------------------------------------------------------ player
    def _render(self, time_s: float) -> None:
        """Draw the frame at ``time_s`` (player thread)."""
        if self.closed:
            return
        clip = self._clip
        i = clip.index_at(time_s)
        tracks = clip.extras.get("tracks")
        marker = None if clip.path is None else clip.path[i]
        ghost_marker = None if clip.ghost_path is None else clip.ghost_path[i]
        if tracks is None:
            self.scene.set_pose(
                clip.q[i], None if clip.q_ghost is None else clip.q_ghost[i],
                marker=marker, ghost_marker=ghost_marker, ball=clip.ball_at(time_s),
            )
            return
        self.scene.set_frame(
            tracks, i,  # type: ignore[arg-type]
            marker=marker, ghost_marker=ghost_marker, ball=clip.ball_at(time_s),
        )

    def _on_tick(self, time_s: float, playing: bool) -> None:
        if self.closed:
            return
        value = round(time_s, 2)
        if self.time_slider.value != value:
            self.time_slider.value = min(value, self.time_slider.max)
        now = time.monotonic()
        if not playing or now - self._last_plot >= self.plots.cursor_period:
            self._last_plot = now
            self.plots.set_cursor(time_s)

    def _on_play_state(self, playing: bool) -> None:
        if self.closed:
            return
        self.play_button.label = "Pause" if playing else "Play"
        self.play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def _on_time_slider(self, event: Any) -> None:
        if event.client is None:  # our own update from the player
            return
        self.player.seek(float(self.time_slider.value))

    def _set_speed(self, event: Any) -> None:
        self.player.speed = float(self.speed.value)  # ValueError: a notification (guard)

    # ------------------------------------------------------------ keyboard
    def _add_keys(self) -> dict[str, Any]:
        """Playback keys as viser command-palette hotkeys of this tab: Space
        plays/pauses, ←/→ step one sample, Shift+←/→ 0.1 s, Home/End jump.

        Arrow keys on a focused slider move the slider only, and no key
        pressed on a panel control moves the camera: the page's key guard
        (:mod:`app.ui.common.page`, installed with the tab-strip style in one HTML
        element) stops them before viser's camera sees them; ←/→ stay the
        step keys everywhere.
        """
        keys: list[tuple[str, str, Any, Callable[[], Any]]] = [
            ("Play / pause", "space", None, self.player.toggle),
            ("Step back one sample", "arrowleft", None, lambda: self.step_samples(-1)),
            ("Step forward one sample", "arrowright", None, lambda: self.step_samples(1)),
            ("Back 0.1 s", "arrowleft", "shift", lambda: self.nudge(-0.1)),
            ("Forward 0.1 s", "arrowright", "shift", lambda: self.nudge(0.1)),
            ("Go to the start", "home", None, lambda: self.player.seek(0.0)),
            ("Go to the end", "end", None, lambda: self.player.seek(self.player.duration)),
        ]
        out: dict[str, Any] = {}
        for label, key, mod, fn in keys:
            try:
                cmd = self.gui.add_command(label, hotkey=key, modifier=mod)
            except (AttributeError, TypeError, ValueError):  # a viser without the command palette
                return out
            cmd.on_trigger(lambda e, fn=fn: self.run_guarded(fn, getattr(e, "client", None)))
            out[label] = cmd
        from app.ui.common.page import page_extras_html

        self.gui.add_html(page_extras_html())
        return out

    def step_samples(self, k: int) -> None:
        """Pause and move ``k`` samples of the playing clip (negative: back)."""
        self.player.pause()
        clip = self._clip
        i = min(max(clip.index_at(self.player.time + 1e-9) + int(k), 0), clip.t.size - 1)
        self.player.seek(float(clip.t[i] - clip.t[0]))

    def nudge(self, seconds: float) -> None:
        """Pause and move the playback clock by ``seconds``."""
        self.player.pause()
        self.player.seek(self.player.time + float(seconds))
