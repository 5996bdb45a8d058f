"""The access token off loopback (issue 24, item 17): bound to 0.0.0.0, a client on
127.0.0.1 without the token gets no page, no scene, no GUI and has no effect; with it,
the usual page; bound to 127.0.0.1 (the default) no token is needed."""

from __future__ import annotations

import contextlib
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.ui.auth import TokenGate, gated_viser_server, needs_token

TOKEN = "s3cret-Token_for.tests"


@contextlib.contextmanager
def _dashboard(tmp_path: Path, host: str, gate: TokenGate | None) -> Iterator[tuple[Any, Any]]:
    from app.robots import get_robot
    from app.store import Store
    from app.ui.server import Dashboard

    server = gated_viser_server(host, 0, gate, verbose=False)
    store = Store(tmp_path / "s.sqlite")
    app = Dashboard(server, store, get_robot("wam7", load_meshes=False), None, load_builtin=False,
                    start_player=False)
    try:
        yield server, app
    finally:
        app.close()
        server.stop()
        store.close()


def _get(url: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def _ws(port: int, headers: dict[str, str] | None = None, query: str = "") -> Any:
    import viser
    from websockets.sync.client import connect

    return connect(f"ws://127.0.0.1:{port}/{query}", subprotocols=[f"viser-v{viser.__version__}"],
                   additional_headers=headers or {}, open_timeout=10)


def test_off_loopback_nothing_without_the_token(tmp_path: Path) -> None:
    from websockets.exceptions import InvalidStatus

    gate = TokenGate(TOKEN)
    with _dashboard(tmp_path, "0.0.0.0", gate) as (server, app):
        port = server.get_port()
        base = f"http://127.0.0.1:{port}/"
        for url, headers in ((base, {}), (base + "?token=wrong-token", {}), (base + "index.html", {}),
                             (base, {"Cookie": f"lsdp-token-{port}=nope"}), (base, {"Authorization": "token x"})):
            status, _, body = _get(url, headers)
            assert status == 403, url
            assert b"needs its access token" in body and b"<script" not in body   # not viser's client
        for headers in ({}, {"Cookie": f"lsdp-token-{port}=nope", "Authorization": "token nope"}):
            with pytest.raises(InvalidStatus) as refused:
                _ws(port, headers)
            assert refused.value.response.status_code == 403
        assert server.get_clients() == {} and app.views() == []     # no client, no view: no scene, no GUI
        assert gate.refused == 7

        status, headers, body = _get(base + f"?token={TOKEN}")      # the URL printed at start
        assert status == 200 and b"<script" in body
        cookie = headers["Set-Cookie"]
        assert cookie.startswith(f"lsdp-token-{port}={TOKEN};") and "HttpOnly" in cookie
        with _ws(port, {"Cookie": f"other=1; lsdp-token-{port}={TOKEN}"}) as ws:  # what the page then sends
            assert ws.recv(timeout=10)                               # the scene and GUI arrive
        with _ws(port, query=f"?token={TOKEN}") as ws:               # a script: the token in the query
            assert ws.recv(timeout=10)


def test_loopback_needs_no_token(tmp_path: Path) -> None:
    assert not needs_token("127.0.0.1") and not needs_token("localhost") and needs_token("0.0.0.0")
    with _dashboard(tmp_path, "127.0.0.1", None) as (server, _):
        status, _, body = _get(f"http://127.0.0.1:{server.get_port()}/")
        assert status == 200 and b"<script" in body
        with _ws(server.get_port()) as ws:
            assert ws.recv(timeout=10)


def test_the_token_is_checked_in_constant_time_and_must_be_long_enough(monkeypatch: pytest.MonkeyPatch) -> None:
    import hmac

    calls: list[tuple[bytes, bytes]] = []
    real = hmac.compare_digest
    monkeypatch.setattr(hmac, "compare_digest", lambda a, b: calls.append((a, b)) or real(a, b))
    gate = TokenGate(TOKEN)
    assert gate.matches(TOKEN) and not gate.matches(TOKEN[:-1]) and not gate.matches(None)
    assert len(calls) == 2
    for bad in ("short", "has space in it", "semi;colon-token"):
        with pytest.raises(ValueError, match="--token"):
            TokenGate(bad)


def test_serve_refuses_a_bad_token_before_binding(capsys: pytest.CaptureFixture[str]) -> None:
    from app.ui.server import main

    assert main(["--host", "0.0.0.0", "--port", "0", "--token", "abc"]) == 2
    assert "--token" in capsys.readouterr().err


@pytest.mark.browser
def test_a_browser_without_the_token_sees_nothing_and_with_it_the_dashboard(tmp_path: Path) -> None:
    from ui_helpers import chromium, open_page

    with _dashboard(tmp_path, "0.0.0.0", TokenGate(TOKEN)) as (server, app), chromium() as context:
        base = f"http://127.0.0.1:{server.get_port()}/"
        page = context.new_page()
        page.goto(base)
        assert "needs its access token" in page.content()
        assert page.locator("canvas").count() == 0 and app.views() == []
        page = open_page(context, base + f"?token={TOKEN}")            # the Play button and the canvas
        assert len(app.wait_views(1, timeout=30)) == 1
