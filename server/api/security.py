"""The HTTP rules every request meets before any route, whoever sends it:

- the Host header names this console (an IP address, or one of its configured names):
  a page whose DNS name was rebound to this machine gets 400, not the API;
- a request that changes state (or opens a WebSocket) and carries an Origin header comes
  from this console's own origin, else 403: a cross-origin form post to abort or E-STOP,
  or another site's script opening the live stream, is refused;
- a body of a state-changing request is JSON (415 otherwise): an HTML form cannot send it;
- a query parameter is given once (422 naming it): `?action=x&action=y` would otherwise be
  read as its last value, unchecked against what the first said;
- every response says nosniff, may be framed only by this console (X-Frame-Options and
  CSP frame-ancestors), and carries a Content-Security-Policy.

A refusal of a request that changes state (or opens a WebSocket) is audited with its
reason when the request carried valid credentials (`audit_trail.refused_before_routing`):
a cross-origin E-STOP with a live session is an attack to know about.

A pure ASGI middleware (no database but for those refusals): cheap on every request, the
live stream included.
"""

from __future__ import annotations

import ipaddress
import json
from collections import Counter
from collections.abc import Iterable
from urllib.parse import parse_qsl, urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from tribo.server.api.audit_trail import refused_before_routing
from tribo.server.api.errors import media_type, not_json
from tribo.server.auth.config import split_host
from tribo.server.auth.guard import SAFE_METHODS

CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
       "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'; "
       "worker-src 'self' blob:; frame-ancestors 'self'; object-src 'none'; "
       "base-uri 'self'; form-action 'self'")
"""The dashboard's policy: nothing but this console's own files (no inline script)."""
VISER_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' "
             "'wasm-unsafe-eval' blob:; style-src 'self' 'unsafe-inline'; "
             "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self' data: blob:; "
             "worker-src 'self' blob:; frame-ancestors 'self'; object-src 'none'; "
             "base-uri 'self'")
"""The 3D view's (viser's bundled client evaluates code and runs blob workers); still only
this console's own origin."""
VISER_PREFIX = "/viser"
SINGLE = frozenset({"host", "origin", "content-type", "authorization"})
"""Headers a request may carry once only."""


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def host_allowed(host: str | None, names: Iterable[str]) -> bool:
    if not host:
        return False
    name, _ = split_host(host)
    return _is_ip(name) or name in names


def same_origin(origin: str, host: str, scheme: str = "http") -> bool:
    """Whether an Origin header names the console that received the request: its scheme
    (`scheme`, https behind a TLS proxy that says so) and its Host."""
    try:
        parts = urlsplit(origin)
    except ValueError:  # e.g. "http://[": no origin of ours
        return False
    if parts.scheme != scheme or not parts.netloc:
        return False
    default = "443" if scheme == "https" else "80"
    o_name, o_port = split_host(parts.netloc)
    h_name, h_port = split_host(host)
    return o_name == h_name and (o_port or default) == (h_port or default)


def _repeated_query(scope: Scope) -> str | None:
    """The name of a query parameter given more than once, if any."""
    query = scope.get("query_string", b"").decode("latin-1")
    if "&" not in query:
        return None
    counts = Counter(k for k, _ in parse_qsl(query, keep_blank_values=True))
    return next((k for k, n in counts.items() if n > 1), None)


def _headers(scope: Scope) -> tuple[dict[str, str], str | None]:
    """The request's headers, and the name of one given twice that must be given once (a
    proxy and the app could each read another copy of it)."""
    headers: dict[str, str] = {}
    twice = None
    for k, v in scope["headers"]:
        name = k.decode("latin-1").lower()
        if name in headers and name in SINGLE:
            twice = name
        headers[name] = v.decode("latin-1")
    return headers, twice


class SecurityMiddleware:
    def __init__(self, app: ASGIApp, allowed_hosts: Iterable[str]) -> None:
        self.app = app
        self.allowed_hosts = frozenset(allowed_hosts)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers, twice = _headers(scope)
        host = headers.get("host")
        refusal = None
        if twice is not None:
            refusal = (400, f"the {twice} header is given twice")
        elif not host_allowed(host, self.allowed_hosts):
            refusal = (400, f"the Host header {host!r} is not a name of this console (an IP "
                       "address, or one given to `tribo serve --allowed-host`)")
        else:
            unsafe = kind == "websocket" or scope["method"] not in SAFE_METHODS
            origin = headers.get("origin")
            scheme = {"ws": "http", "wss": "https"}.get(scope["scheme"], scope["scheme"])
            if unsafe and origin is not None and not same_origin(origin, host, scheme):
                refusal = (403, f"cross-origin request refused: Origin {origin[:100]!r} is "
                           "not this console")
            elif kind == "http" and unsafe and "content-type" in headers and (
                    media_type(headers["content-type"]) != "application/json"):
                refusal = (415, not_json(media_type(headers["content-type"])))
        unsafe = kind == "websocket" or scope["method"] not in SAFE_METHODS
        if refusal is None and kind == "http" and (twice := _repeated_query(scope)):
            message = "given more than once: give each query parameter once"
            await self._refuse(scope, send, 422, [{"loc": ["query", twice], "msg": message,
                                                   "type": "duplicate_parameter"}])
            if unsafe:
                await refused_before_routing(scope, 422, f"query.{twice}: {message}")
            return
        if refusal is not None:
            if kind == "websocket":  # recorded first: a refused socket's task may end at once
                await refused_before_routing(scope, *refusal)
            await self._refuse(scope, send, *refusal)
            if unsafe and kind == "http":
                await refused_before_routing(scope, *refusal)
            return
        if kind == "websocket":
            await self.app(scope, receive, send)
            return
        csp = (VISER_CSP if scope["path"] == VISER_PREFIX
               or scope["path"].startswith(VISER_PREFIX + "/") else CSP).encode()

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                extra = [(b"x-content-type-options", b"nosniff"),
                         (b"x-frame-options", b"SAMEORIGIN"),
                         (b"content-security-policy", csp),
                         (b"referrer-policy", b"same-origin")]
                message["headers"] = [*message.get("headers", []), *extra]
            await send(message)

        await self.app(scope, receive, send_with_headers)

    async def _refuse(self, scope: Scope, send: Send, status: int, message: str | list) -> None:
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008, "reason": str(message)[:120]})
            return
        body = json.dumps({"detail": message}).encode()
        await send({"type": "http.response.start", "status": status, "headers": [
            (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
            (b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"SAMEORIGIN"),
            (b"content-security-policy", CSP.encode())]})
        await send({"type": "http.response.body", "body": body})
