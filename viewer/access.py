"""Who may open the dashboard: same-origin pages on an allowed host; off loopback, a token.

viser serves its web client and its websocket on one port, through the websockets
library's ``serve(..., process_request=...)`` hook (viser.infra.WebsockServer). viser has no
option to check a request, so `guarded_server` wraps that hook while the server starts:
every HTTP request and websocket handshake goes through `Access.refusal` first.

- Host: the Host header must name a loopback address (``127.0.0.1``, ``localhost``,
  ``[::1]``) unless a token is in use. A page of another site that rebinds its DNS name to
  127.0.0.1 sends its own name as Host, so it is refused (DNS rebinding).
- Origin: a websocket handshake whose Origin header is not ``http://<Host>`` (the page the
  dashboard itself served) is refused: another site open in the browser cannot read the
  results or drive the dashboard (browsers always send Origin on websockets).
- A request that passes and reports a browser tab's window (`trfc.viewer.layout`) goes to
  `Access.on_window` and is answered 204, with nothing served.
- Token: when the dashboard is bound to anything but loopback, every request needs the
  per-run token, given once in the URL (``?token=...``, as Jupyter does) and then carried by
  a same-site cookie, which the websocket handshake sends too (viser's client connects to
  the page's URL without its query).
"""

from __future__ import annotations

import hmac
import http
import ipaddress
import secrets
import threading
from collections.abc import Callable
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from typing import Any
from urllib.parse import parse_qs, urlsplit

import viser
import websockets.asyncio.server
from trfc.viewer.layout import parse_fit
from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

COOKIE = "trfc_token"
"""Name of the cookie that carries the token after the first request."""
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
_START_LOCK = threading.Lock()

ProcessRequest = Callable[[ServerConnection, Request], Any]


def is_loopback(host: str) -> bool:
    """True when binding to `host` serves this machine only."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh per-run token (URL-safe, 192 bits)."""
    return secrets.token_urlsafe(24)


def _host_name(host_header: str) -> str:
    """The name in a Host header, without port or IPv6 brackets, lower case."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1 : host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


@dataclass(frozen=True)
class Access:
    """The rules a request must meet."""

    token: str | None = None
    """Required on every request when set (then any Host name is allowed)."""
    on_window: Callable[[str, float | None], None] | None = None
    """Called with the nonce and window width [CSS px] of a window report (`parse_fit`)."""

    def refusal(self, request: Request) -> str | None:
        """Why `request` is refused, or None to let it through."""
        hosts, origins = request.headers.get_all("Host"), request.headers.get_all("Origin")
        if len(hosts) != 1 or len(origins) > 1:
            return "a request needs exactly one Host and at most one Origin header"
        host = hosts[0]
        if self.token is None and _host_name(host) not in LOOPBACK_NAMES:
            return f"Host {host!r} is not this machine's loopback address"
        if request.headers.get("Upgrade", "").lower() == "websocket":
            origin = origins[0] if origins else None
            if origin is not None and origin.rstrip("/") not in (
                f"http://{host}",
                f"https://{host}",
            ):
                return f"websocket from another origin ({origin!r}) is not allowed"
        if self.token is not None and not (self._cookie_ok(request) or self._query_ok(request)):
            return (
                "this dashboard needs its token: open the URL trfc view printed (with ?token=...)"
            )
        return None

    def _query_ok(self, request: Request) -> bool:
        given = parse_qs(urlsplit(request.path).query).get("token", [""])[0]
        return self.token is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def _cookie_ok(self, request: Request) -> bool:
        cookie = SimpleCookie()
        try:
            cookie.load(request.headers.get("Cookie", ""))
        except CookieError:
            return False
        given = cookie[COOKIE].value if COOKIE in cookie else ""
        return self.token is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def wrap(self, inner: ProcessRequest | None) -> ProcessRequest:
        """`inner` (viser's own request hook) behind these rules."""

        def process_request(connection: ServerConnection, request: Request) -> Any:  # noqa: ANN401 - websockets' hook type
            reason = self.refusal(request)
            if reason is not None:
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"trfc view: {reason}\n")
            report = parse_fit(request.path) if self.on_window is not None else None
            if report is not None and self.on_window is not None:
                self.on_window(*report)
                return connection.respond(http.HTTPStatus.NO_CONTENT, "")
            response = inner(connection, request) if inner is not None else None
            if (
                isinstance(response, Response)
                and self.token is not None
                and self._query_ok(request)
            ):
                response.headers["Set-Cookie"] = (
                    f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                )
            return response

        return process_request


def guarded_server(access: Access, *, host: str, port: int) -> viser.ViserServer:
    """A `viser.ViserServer` whose every request passes `access` first.

    viser calls ``websockets.asyncio.server.serve`` once per port it tries, on its own
    thread, before the constructor returns; the hook is swapped in for that time only.
    """
    real_serve = websockets.asyncio.server.serve

    def serve(*args: Any, process_request: ProcessRequest | None = None, **kwargs: Any) -> Any:  # noqa: ANN401 - passes websockets' own arguments through
        return real_serve(*args, process_request=access.wrap(process_request), **kwargs)

    with _START_LOCK:
        websockets.asyncio.server.serve = serve  # type: ignore[misc,assignment]
        try:
            return viser.ViserServer(host=host, port=port, label="trfc", verbose=False)
        finally:
            websockets.asyncio.server.serve = real_serve  # type: ignore[misc]
