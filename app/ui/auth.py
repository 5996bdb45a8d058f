"""The dashboard's access token: off loopback, no page, no scene, no GUI without it.

Bound to 127.0.0.1 (the default) the dashboard is open to this machine only
and needs no token. Bound anywhere else (``--host 0.0.0.0``, the way a lab
uses it from a laptop next to the robot) every client needs the token,
loopback clients included, as Jupyter does it:

* the URL printed at start carries it (``http://host:port/?token=...``; a
  random one from :func:`secrets.token_urlsafe` unless ``--token`` gives one);
* the page request with the right ``token`` gets the page and a cookie
  (``HttpOnly``, ``SameSite=Strict``, named after the port) that the page's
  websocket then carries (viser's client drops the query from its websocket
  URL); a script may send ``?token=`` or ``Authorization: token ...`` instead;
* any request without it, the page or the websocket, is answered
  ``403 Forbidden`` before viser sees it: the browser gets a short page
  saying where the token is, never the viser client, and its websocket is
  refused at the handshake, so no scene, GUI or message reaches it and
  nothing it sends has an effect.

Tokens are compared in constant time (:func:`hmac.compare_digest`).

How the gate is fitted: viser serves its page and its websocket from one
``websockets.asyncio.server.serve`` whose ``process_request`` hook answers
the HTTP requests. :func:`gated_viser_server` wraps that hook while the
:class:`viser.ViserServer` binds (``serve`` is replaced for the duration of
the constructor, under a lock, for that host only) and checks afterwards that
the gate is in place; if a viser version started the server some other way,
it refuses to serve rather than serve without the token.
"""

from __future__ import annotations

import hmac
import http
import secrets
import threading
from collections.abc import Callable
from http.cookies import CookieError, SimpleCookie
from typing import Any
from urllib.parse import parse_qs, urlsplit

__all__ = ["LOOPBACK", "TokenGate", "needs_token", "new_token", "gated_viser_server", "url_with_token"]

#: Hosts that keep the dashboard on this machine (no token needed).
LOOPBACK = ("127.0.0.1", "localhost", "::1")

#: Shortest token ``--token`` accepts (characters).
MIN_TOKEN_LENGTH = 8

_PATCH = threading.Lock()

_REFUSED_PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>lsdp-studio: token needed</title>
</head><body style="font-family: sans-serif; margin: 3em; max-width: 40em">
<h1>lsdp-studio needs its access token</h1>
<p>This dashboard is reachable from the network, so it opens only with the token it printed when it
started: open the full URL from that message (<code>http://&lt;host&gt;:&lt;port&gt;/?token=&hellip;</code>),
or ask whoever started it. Started with <code>--token</code>: add <code>?token=</code> and that token to
the address.</p></body></html>
"""


def needs_token(host: str) -> bool:
    """True when binding ``host`` opens the dashboard to other machines."""
    return str(host).strip().lower() not in LOOPBACK


def new_token() -> str:
    """A random token (32 URL-safe characters, 192 bits)."""
    return secrets.token_urlsafe(24)


def url_with_token(url: str, token: str | None) -> str:
    """``url`` with ``?token=...`` (unchanged when ``token`` is None)."""
    return url if token is None else f"{url}?token={token}"


class TokenGate:
    """The check of every request (page and websocket) against one token.

    Parameters
    ----------
    token : str
        The secret; at least :data:`MIN_TOKEN_LENGTH` characters, URL-safe
        (letters, digits, ``-``, ``_``, ``.``, ``~``).

    Attributes
    ----------
    refused : int
        Requests answered 403 so far (page and websocket).
    installed : bool
        True once the gate wraps a server's request hook.
    """

    def __init__(self, token: str) -> None:
        token = str(token)
        if len(token) < MIN_TOKEN_LENGTH or not all(c.isalnum() or c in "-_.~" for c in token):
            raise ValueError(f"--token: expected at least {MIN_TOKEN_LENGTH} characters of letters, digits, "
                             "'-', '_', '.' or '~'")
        self._token = token.encode()
        self.refused = 0
        self.installed = False

    @property
    def token(self) -> str:
        """The token (for the URL printed at start)."""
        return self._token.decode()

    def cookie_name(self, port: int) -> str:
        """The cookie that carries the token to the websocket (one per port: cookies ignore ports)."""
        return f"lsdp-token-{int(port)}"

    def matches(self, given: str | None) -> bool:
        """Constant-time comparison of ``given`` with the token (False for None)."""
        if given is None:
            return False
        return hmac.compare_digest(given.encode("utf-8", "surrogatepass"), self._token)

    def _given(self, request: Any, port: int) -> tuple[str | None, bool]:
        """(the token the request carries, whether it came in the query)."""
        query = parse_qs(urlsplit(request.path).query)
        if query.get("token"):
            return query["token"][0], True
        auth = request.headers.get("Authorization", "")
        if auth.lower().startswith("token "):
            return auth[6:].strip(), False
        for header in request.headers.get_all("Cookie"):
            try:
                jar = SimpleCookie(header)
            except CookieError:
                continue
            morsel = jar.get(self.cookie_name(port))
            if morsel is not None:
                return morsel.value, False
        return None, False

    def wrap(self, inner: Callable[[Any, Any], Any] | None) -> Callable[[Any, Any], Any]:
        """``process_request`` that checks the token first, then hands on to ``inner``
        (viser's page server); the page answer sets the cookie."""
        self.installed = True

        def process_request(connection: Any, request: Any) -> Any:
            port = int(connection.local_address[1])
            given, in_query = self._given(request, port)
            if not self.matches(given):
                self.refused += 1
                return _forbidden()
            if request.headers.get("Upgrade", "").lower() == "websocket":
                return None  # the handshake goes on
            response = inner(connection, request) if inner is not None else None
            if response is not None and in_query:
                response.headers["Set-Cookie"] = (f"{self.cookie_name(port)}={given}; Path=/; HttpOnly; "
                                                  "SameSite=Strict")
            return response

        return process_request


def _forbidden() -> Any:
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    body = _REFUSED_PAGE.encode()
    return Response(http.HTTPStatus.FORBIDDEN, "Forbidden", Headers({
        "Content-Type": "text/html; charset=utf-8", "Content-Length": str(len(body)),
        "Cache-Control": "no-store"}), body)


def gated_viser_server(host: str, port: int, gate: TokenGate | None, **kwargs: Any) -> Any:
    """A :class:`viser.ViserServer` on ``host:port`` whose every request passes ``gate``
    (None: a plain server, as on loopback).

    Raises
    ------
    RuntimeError
        When the gate could not be fitted (the server is stopped again: never
        serve off loopback without the token).
    """
    import viser

    if gate is None:
        return viser.ViserServer(host=host, port=port, **kwargs)
    import websockets.asyncio.server as ws_server

    original = ws_server.serve

    class _GatedServe(original):  # type: ignore[misc,valid-type]
        def __init__(self, handler: Any, bind_host: Any = None, *args: Any, **kw: Any) -> None:
            if bind_host == host:
                kw["process_request"] = gate.wrap(kw.get("process_request"))
            super().__init__(handler, bind_host, *args, **kw)

    with _PATCH:
        ws_server.serve = _GatedServe  # type: ignore[misc]
        try:
            server = viser.ViserServer(host=host, port=port, **kwargs)
        finally:
            ws_server.serve = original  # type: ignore[misc]
    if not gate.installed:
        server.stop()
        raise RuntimeError("this viser version does not start its server the way lsdp-studio gates it; "
                           f"refusing to serve {host} without an access token (use --host 127.0.0.1)")
    return server
