"""The Live panel: the live source, the robot following it, Record / Stop recording.

One :class:`LiveUI` per server drives the :class:`LivePanel` of every browser
tab from one thread: the robot of a tab follows the newest live pose at
:data:`POSE_HZ` whenever that tab plays nothing back; the state line, the
counters, the joint-speed strip and the candidates are refreshed at
:data:`STATUS_HZ`. Record and Stop act on the one recording of the server
(:class:`~app.live.hub.LiveHub`), whichever tab presses them; Stop stores
the recording in a background thread (a long one takes a moment) and selects
it in the tab that stopped it. Candidates are kept unless discarded.
"""

from __future__ import annotations

import html
import logging
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import viser

from app.live.hub import SILENT_S, LiveHub
from app.live.sources import LiveSourceError

__all__ = ["LivePanel", "LiveUI", "LiveSession", "LiveSourceError", "attach", "start_for", "POSE_HZ", "STATUS_HZ"]

log = logging.getLogger(__name__)

#: robot updates per second while following the live pose
POSE_HZ = 30.0
#: state / counters / strip refreshes per second
STATUS_HZ = 4.0
#: points drawn on the joint-speed strip
STRIP_POINTS = 800
#: poses whose latency the state line's p95 is taken over
POSE_LATENCY_N = 600
#: movements listed (and offered for discarding): the latest ones
SHOWN_CANDIDATES = 12
NO_CANDIDATE = "(none)"


def _fmt_state(st: dict[str, Any]) -> str:
    """The state line and counters as markdown."""
    state = st["state"]
    where = ", ".join(st["addresses"]) or "no source (--listen none)"
    if state == "receiving":
        head = f"**receiving** {st['rate_hz']:.0f} Hz on {where}"
        if st.get("pose_latency_p95_s") is not None:
            head += f" · pose latency p95 {1000 * st['pose_latency_p95_s']:.0f} ms"
    elif state == "silent":
        head = f"**no data for {st['silent_s']:.0f} s** on {where}"
    elif state == "refusing":
        since = st["silent_s"]
        head = (f"**refusing every packet** on {where}" + (f" (last sample taken {since:.0f} s ago)" if since is not None
                                                          else ", none taken yet"))
    elif state == "listening":
        head = f"**listening** on {where}, nothing received yet"
    elif state == "unavailable":
        head = "**live capture is off**: " + html.escape("; ".join(st.get("unavailable", [])))
    else:
        head = "**off**: start with `--listen HOST:PORT` or `--zmq tcp://…`"
    counts = (f"packets {st['packets']} · samples {st['samples']} · malformed {st['malformed']} · "
              f"out of order {st['out_of_order']} · duplicates {st['duplicate']} · dropped {st['dropped']}")
    if st.get("streams", 0) > 1 or st.get("other_sender"):
        counts += f" · streams {st['streams']}" + (f" · other sender {st['other_sender']}" if st.get("other_sender")
                                                   else "")
    out = f"{head}  \n{counts}"
    if state != "unavailable" and st.get("unavailable"):  # one source open, another not
        out += "  \nnot listening: " + html.escape("; ".join(st["unavailable"]))
    if st.get("last_restart"):
        out += f"  \nnew stream: {html.escape(st['last_restart'][:120])}"
    if st.get("last_error") and st["malformed"] + st["out_of_order"] + st["duplicate"] + st.get("other_sender", 0):
        out += f"  \nlast refused: {html.escape(st['last_error'][:120])}"
    rec = st.get("recording")
    if rec is not None:
        out += (f"  \n● recording **{html.escape(rec['name'])}**: {rec['duration_s']:.1f} s, "
                f"{rec['n_samples']} samples, {rec['candidates']} movement(s) kept")
    return out


class LivePanel:
    """The Live panel of one browser tab (built inside the tab's GUI context)."""

    def __init__(self, view: Any, live: LiveUI) -> None:
        self.view = view
        self.live = live
        gui = view.gui
        with gui.add_folder("Live", expand_by_default=True):
            self.state_md = gui.add_markdown("")
            self.record_button = gui.add_button("Record", icon=viser.Icon.PLAYER_RECORD, color="red",
                                                hint="Record the live stream into the store")
            self.stop_button = gui.add_button("Stop recording", icon=viser.Icon.PLAYER_STOP, disabled=True,
                                              hint="Store the recording with its kept movements")
            self.follow = gui.add_checkbox("Robot follows the live pose", True,
                                           hint="When nothing is played back")
            self.strip = gui.add_uplot(
                data=self._strip_data(np.zeros(0), np.zeros(0), []),
                series=({"label": "t [s]"},
                        {"label": "speed [rad/s]", "stroke": "#2878ff", "width": 1.4, "points": {"show": False}},
                        {"label": "movement", "stroke": "rgba(0,0,0,0)", "fill": "rgba(40,180,90,0.25)",
                         "points": {"show": False}, "spanGaps": False}),
                title="joint speed ‖q̇‖ of the live stream [rad/s] (t: s before the newest sample)",
                scales={"x": {"time": False}},
                legend={"show": False},
                height=140,
            )
            self.candidates_md = gui.add_markdown("")
            self.pick = gui.add_dropdown("Movement", (NO_CANDIDATE,), hint="A detected movement")
            self.discard_button = gui.add_button("Discard / keep movement", disabled=True,
                                                 hint="A discarded movement is not stored on Stop")
        guard = view.guard
        self.record_button.on_click(guard(self._on_record, title="Record"))
        self.stop_button.on_click(guard(self._on_stop, title="Stop recording"))
        self.discard_button.on_click(guard(self._on_discard, title="Discard"))
        self._pose_version = -1
        self._shown_candidates: tuple[Any, ...] = ()
        self._label_ids: dict[str, int] = {}  # dropdown label -> candidate id
        self._strip_key: tuple[Any, ...] | None = None

    # -- callbacks (quick: the heavy part of Stop runs in a thread) ----------------------
    def _on_record(self, event: Any) -> None:
        self.live.hub.start_recording()
        self.live.refresh_all()

    def _on_stop(self, event: Any) -> None:
        self.stop_button.disabled = True
        client = getattr(event, "client", None)
        threading.Thread(target=self.live.stop_recording, args=(self.view, client), name="lsdp-live-stop",
                         daemon=True).start()

    def _on_discard(self, event: Any) -> None:
        rec = self.live.hub.recorder
        if rec is None:
            raise ValueError("not recording")
        value = str(self.pick.value)
        if value not in self._label_ids:
            raise ValueError("pick a movement first")
        cid = self._label_ids[value]
        cand = {c.id: c for c in rec.candidates()}.get(cid)
        if cand is None:
            raise KeyError(f"no movement #{cid}")
        rec.discard(cid, not cand.discarded)
        self.live.refresh_all()

    # -- updates from the driver thread ---------------------------------------------------
    def show_pose(self, pose: tuple[int, float, np.ndarray] | None) -> bool:
        """Move this tab's robot to the live pose unless it plays something back (``pose`` is None when
        nothing fresh arrived: a tab opened after the source stopped keeps its own pose); True if moved."""
        if pose is None or not self.follow.value or self.view.player.playing:
            return False
        version, _, q = pose
        if version == self._pose_version:
            return False
        self._pose_version = version
        self.view.scene.set_pose(q, None)
        return True

    def show_status(self, st: dict[str, Any], strip: tuple[np.ndarray, np.ndarray], cands: list[Any]) -> None:
        """Refresh the state line, buttons, strip and candidates."""
        recording = st.get("recording") is not None
        text = _fmt_state(st)
        if self.state_md.content != text:
            self.state_md.content = text
        if self.record_button.disabled != recording:
            self.record_button.disabled = recording
        if not self.live.stopping and self.stop_button.disabled == recording:
            self.stop_button.disabled = not recording
        key_strip = (strip[0][-1] if strip[0].size else None, len(cands))
        if key_strip != self._strip_key:
            self._strip_key = key_strip
            self.strip.data = self._strip_data(*strip, self.live.bands(cands))
        movements = [c for c in cands if not c.superseded]  # numbered #1, #2, ... as listed
        first = max(0, len(movements) - SHOWN_CANDIDATES)
        latest = movements[first:]
        key = tuple((c.id, c.kept, c.discarded) for c in latest)
        if key != self._shown_candidates:
            self._shown_candidates = key
            rate = self.live.rate()
            lines = []
            options = []
            self._label_ids = {}
            n_kept = sum(1 for c in cands if c.kept)
            for number, c in enumerate(latest, start=first + 1):
                label = f"#{number} {c.start / rate:.2f}-{c.stop / rate:.2f} s" if rate else f"#{number}"
                self._label_ids[label] = c.id
                options.append(label)
                mark = "~~" if c.discarded else ""
                lines.append(f"{mark}{label}, peak {c.movement.peak_speed:.1f} rad/s{mark}"
                             + (" (discarded)" if c.discarded else ""))
            more = len(movements) - len(latest)
            head = f"movements ({n_kept} kept" + (f"; the last {len(latest)} shown" if more > 0 else "") + "): "
            self.candidates_md.content = (head + "; ".join(lines)) if lines else (
                "movements: none yet" if recording else "")
            self.pick.options = tuple(options) or (NO_CANDIDATE,)
            self.discard_button.disabled = not options

    @staticmethod
    def _strip_data(t: np.ndarray, s: np.ndarray, bands: list[tuple[float, float]]) -> tuple[np.ndarray, ...]:
        """uPlot data: x (s before the newest sample, ≤ 0), the speed, and the kept movements as a band
        (0 outside: no NaN, which uPlot would take for a number and lose the y range and the curve)."""
        if t.size == 0:
            x = np.array([-1.0, 0.0])
            return x, np.zeros(2), np.zeros(2)
        step = max(1, t.size // STRIP_POINTS)
        tt, y = t[::-1][::step][::-1], s[::-1][::step][::-1]  # the newest sample always drawn
        band = np.zeros(tt.size)
        top = max(float(np.max(y)), 1e-3)
        for a, b in bands:
            band[(tt >= a) & (tt <= b)] = top
        return tt - t[-1], y, band


class LiveUI:
    """Drives the Live panels of all tabs from one thread.

    Parameters
    ----------
    ctx : AppContext
        The dashboard's shared state (``register_panel``, ``views``, ``notify``).
    hub : LiveHub
    """

    def __init__(self, ctx: Any, hub: LiveHub) -> None:
        self.ctx = ctx
        self.hub = hub
        self.stopping = False
        self.tick_s: list[float] = []  # durations of the last refreshes (s), for the benchmarks
        self.pose_latency_s: deque[float] = deque(maxlen=POSE_LATENCY_N)  # sample arrival -> pose sent
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="lsdp-live-ui", daemon=True)
        ctx.register_panel("live", "Live", lambda view: LivePanel(view, self), icon="ANTENNA_BARS_5",
                           order=12.0)
        self._thread.start()

    def panels(self) -> list[LivePanel]:
        """The Live panels of the open tabs."""
        out = []
        for view in self.ctx.views():
            panel = getattr(view, "panels", {}).get("live")
            if isinstance(panel, LivePanel):
                out.append(panel)
        return out

    def rate(self) -> float:
        rec = self.hub.recorder
        return rec.segmenter.rate if rec is not None and rec.segmenter is not None else 0.0

    def bands(self, cands: list[Any]) -> list[tuple[float, float]]:
        """The kept candidates' windows as robot times (s), for the strip."""
        rec = self.hub.recorder
        if rec is None:
            return []
        return [(rec.window_time(c.start), rec.window_time(c.stop - 1)) for c in cands if c.kept]

    def refresh_all(self) -> None:
        """Refresh every panel's status now (after a button)."""
        self._status()

    def stop_recording(self, view: Any, client: Any) -> None:
        """Stop and store (background thread); select the new recording in ``view``."""
        self.stopping = True
        try:
            rec_id, n = self.hub.stop_recording()
        except Exception as exc:  # noqa: BLE001 - shown, never raised into a thread
            self.ctx.notify("Stop recording", str(exc), color="red", client=client)
            return
        finally:
            self.stopping = False
        if rec_id is None:
            self.ctx.notify("Recording", "nothing arrived: no recording stored", color="yellow", client=client)
        else:
            self.ctx.notify("Recorded", f"stored with {n} demonstration(s)", color="green")
            try:
                view.refresh()
                view.select(rec_id, first_demo=True)
            except Exception:  # noqa: BLE001 - the tab may have closed meanwhile
                log.exception("could not select the new recording")
        self._status()

    def pose_latency_p95(self) -> float | None:
        """95th percentile (s) of the time from a sample's arrival to its pose sent to the tabs."""
        lat = list(self.pose_latency_s)
        return float(np.percentile(lat, 95)) if len(lat) >= 20 else None

    def _status(self) -> None:
        st = self.hub.status()
        st["pose_latency_p95_s"] = self.pose_latency_p95() if st["state"] == "receiving" else None
        rec = self.hub.recorder
        strip = self.hub.strip.data()
        cands = rec.candidates() if rec is not None else []
        for panel in self.panels():
            try:
                panel.show_status(st, strip, cands)
            except Exception:  # noqa: BLE001 - a closing tab
                log.debug("live status refresh failed", exc_info=True)

    def _loop(self) -> None:
        period = 1.0 / POSE_HZ
        every = max(1, int(round(POSE_HZ / STATUS_HZ)))
        k = 0
        while not self._stop.wait(period):
            a = time.perf_counter()
            try:
                pose = self.hub.latest_pose(max_age=SILENT_S)
                age = self.hub.pose_age()
                moved = [panel.show_pose(pose) for panel in self.panels()]
                if any(moved) and age is not None:
                    self.pose_latency_s.append(age + time.perf_counter() - a)
                if k % every == 0:
                    self._status()
            except Exception:  # noqa: BLE001 - keep the panels alive
                log.exception("live panel update failed")
            k += 1
            self.tick_s.append(time.perf_counter() - a)
            del self.tick_s[:-500]

    def close(self) -> None:
        """Stop the driver thread."""
        self._stop.set()
        self._thread.join(timeout=2.0)


def attach(ctx: Any, hub: LiveHub) -> LiveUI:
    """Add the Live panel to the dashboard ``ctx`` for ``hub``."""
    return LiveUI(ctx, hub)


class LiveSession:
    """What ``lsdp serve`` started for live capture: the sources/watcher and the panels' driver."""

    def __init__(self, services: Any, ui: LiveUI) -> None:
        self.services = services
        self.ui = ui

    @property
    def hub(self) -> LiveHub:
        return self.services.hub

    def close(self) -> None:
        """Stop the panels' driver, the watcher and the sources (a recording in progress is stored)."""
        self.ui.close()
        self.services.close()


def start_for(dashboard: Any, args: Any) -> LiveSession:
    """Open ``--listen``/``--zmq``/``--watch`` for a dashboard and add its Live panel.

    Raises
    ------
    app.live.sources.LiveSourceError
        A bad or busy address or folder (the message names the option).
    """
    from app.live import serve as live_serve

    services = live_serve.start(args, dashboard.store, tuple(dashboard.robot.joint_names),
                                notify=lambda title, body, color: dashboard.notify(title, body, color=color))
    try:
        ui = LiveUI(dashboard.ctx, services.hub)
    except Exception:
        services.close()
        raise
    return LiveSession(services, ui)
