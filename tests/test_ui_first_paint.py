"""A new tab gets what its page needs first (issue 24, item 16): its playback controls,
then the scene (table, floor, robot), then the tabs and panels; the server-wide backlog
every tab is sent before its own view holds no mesh. A Play click that lands before the
view is built is played once it is."""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Any

import pytest

from ui_helpers import make_dashboard, wait_for

MESHES = ("GlbMessage", "MeshMessage")


def _messages(raw: bytes) -> list[dict[str, Any]]:
    """The messages of one viser frame (8 + 8 bytes of sizes, zstd msgpack, binary buffers)."""
    import msgspec
    import zstandard

    n, c = struct.unpack("<QQ", raw[:16])
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + c], max_output_size=n)
    return list(msgspec.msgpack.decode(inner)["messages"])


def _label(m: dict[str, Any]) -> Any:
    props = m.get("props")
    return props.get("label") if isinstance(props, dict) else None


def test_a_new_tab_gets_its_controls_then_the_scene_then_the_rest(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    import msgspec
    import viser
    from viser import _messages as vm
    from websockets.sync.client import connect

    import app.ui.common.view as view_module

    monkeypatch.setattr(view_module, "FIRST_PAINT_S", 0.2)  # (this client never renders)
    with make_dashboard(tmp_path / "s.sqlite", per_client=True, start_player=False) as ds:
        with connect(f"ws://127.0.0.1:{ds.server.get_port()}/", subprotocols=[f"viser-v{viser.__version__}"],
                     open_timeout=10) as ws:
            backlog: list[dict[str, Any]] = []
            try:  # what every tab gets before the connect callback (the server-wide scene and GUI)
                while True:
                    backlog += _messages(ws.recv(timeout=1.0))
            except TimeoutError:
                pass
            assert backlog and not [m for m in backlog if m["type"] in MESHES]
            camera = vm.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0), position=(3.0, 3.0, 3.0), fov=1.0, near=0.01, far=100.0,
                image_height=900, image_width=1400, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0))
            ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))  # what makes viser call connect
            seen: list[dict[str, Any]] = []
            deadline = time.monotonic() + 60
            while not any(m["type"] == "GuiTabGroupMessage" for m in seen) and time.monotonic() < deadline:
                seen += _messages(ws.recv(timeout=30))
            assert ds.app.wait_views(1, timeout=30)
    types = [m["type"] for m in seen]
    play = next(i for i, m in enumerate(seen) if m["type"] == "GuiButtonMessage" and _label(m) == "Play")
    first_mesh = min(i for i, t in enumerate(types) if t in MESHES)
    tabs = types.index("GuiTabGroupMessage")
    assert play < first_mesh < tabs, (play, first_mesh, tabs)


def test_a_play_click_before_the_view_is_built_is_played_once_it_is(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", start_player=True) as ds:
        dash = ds.dash
        assert not dash.player.playing
        with dash.lock:
            dash._built = False                      # as while a new tab's view is being built
        dash._on_play_click(None)
        assert not dash.player.playing              # remembered, not played on a half-built view
        dash._finish_build()                         # the end of ClientView.__init__
        assert wait_for(lambda: dash.player.playing, 5)
        dash._on_play_click(None)                    # built: a click toggles at once
        assert wait_for(lambda: not dash.player.playing, 5)
