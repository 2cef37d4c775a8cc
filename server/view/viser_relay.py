"""Relay of the viser 3D view under the console's own port (`/viser/`).

viser runs its own HTTP + WebSocket server on a loopback port (`server.rig_view`). The
operator needs one address, so this router relays both:

- HTTP: ``GET /viser/`` and ``GET /viser/{path}`` are proxied to
  ``http://127.0.0.1:{port}/{path}`` (httpx, streamed, bytes passed through untouched with
  their Content-Type and Content-Encoding: viser gzips its single-file client when asked,
  and the relay asks with ``gzip`` or ``identity`` only, whatever else the browser sent);
  HEAD gets the same status and headers without the body.
  ``GET /viser`` redirects to ``/viser/``.
- WebSocket: viser's client connects back to its page's own URL with the trailing slash
  stripped (the page ``/viser/`` connects to ``ws://host/viser``) and offers the
  subprotocol ``viser-v<version>``. The relay accepts ``/viser``, ``/viser/`` and
  ``/viser/{path}``, opens the upstream connection with the browser's ``viser-v…``
  subprotocol(s) (only those matching ``viser-v[0-9A-Za-z.+-]{1,32}``: the others are
  not passed on, and viser answers a connection without its own with 1002), echoes the
  one viser selected to the browser, then pumps frames both ways concurrently; when
  either side closes, the other is closed with the same code and reason (so a version
  mismatch, close code 1002, reaches the browser as such).
- ``GET /api/rig-view``: the viser port, the relayed connections and, when given, the
  view's own figures (connected viser clients, update rate).

The path is passed on percent-encoded again as it came (``/viser/index.html%00`` asks viser
for ``/index.html%00``, which it has not: 404), so no path makes an invalid upstream URL.
The upstream WebSocket presents the view's key (`server.view.rig_view.VIEW_KEY_HEADER`):
viser's port admits no other, so the relay, behind the console's credentials, is the one
way to the scene.
"""

from __future__ import annotations

import asyncio
import logging
import re
from collections.abc import Callable
from typing import Any
from urllib.parse import quote

import httpx
import websockets
import websockets.asyncio.client
from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import PlainTextResponse, RedirectResponse, Response, StreamingResponse
from starlette.background import BackgroundTask
from starlette.websockets import WebSocketState

from tribo.server.view.rig_view import VIEW_KEY_HEADER

log = logging.getLogger("tribo.viser_relay")

__all__ = ["viser_router"]

UPSTREAM_HOST = "127.0.0.1"
PASSED_HEADERS = ("content-type", "content-encoding", "content-length", "cache-control",
                  "last-modified", "etag")
MAX_MESSAGE_BYTES = 64 * 1024 * 1024  # viser itself allows 50 MB messages
_UNSENDABLE_CLOSE_CODES = {1005, 1006, 1015}
_SUBPROTOCOL = re.compile(r"viser-v[0-9A-Za-z.+-]{1,32}")
"""The browser's subprotocols passed on to viser: `viser-v<version>` only, at most 32
characters of version (viser quotes it back in its close reason, which must stay within
a close frame's 123 bytes), none a byte websockets cannot send in a header."""
_PATH_SAFE = "/:@!$&'()*+,;=-._~"
"""What a path segment may hold unencoded besides letters and digits (RFC 3986 pchar)."""


class _Counters:
    def __init__(self) -> None:
        self.active = 0
        self.total = 0


def _close_code(code: int | None, fallback: int = 1000) -> int:
    if code is None or code in _UNSENDABLE_CLOSE_CODES:
        return fallback
    return code


def _accept_encoding(header: str | None) -> str:
    """What the relay asks viser for: gzip when the browser accepts it, else identity.

    Only these two are passed on, never the browser's header itself (any byte in it,
    `gzip\xe9` too, would otherwise reach httpx, which sends ASCII only)."""
    for item in (header or "").split(","):
        coding, *params = (part.strip().lower() for part in item.split(";"))
        if coding != "gzip":
            continue
        q = next((p[2:] for p in params if p.startswith("q=")), "1")
        try:
            if float(q) > 0:
                return "gzip"
        except ValueError:
            pass
    return "identity"


def _upstream_path(path: str) -> str:
    """The path as the browser sent it (the server decoded it): percent-encoded again."""
    return quote(path, safe=_PATH_SAFE)


def viser_router(get_port: Callable[[], int], prefix: str = "/viser", *,
                 info: Callable[[], dict[str, Any]] | None = None,
                 info_path: str | None = "/api/rig-view",
                 get_key: Callable[[], str] | None = None,
                 unavailable: Callable[[], str | None] | None = None) -> APIRouter:
    """A router relaying the viser server on ``127.0.0.1:get_port()`` under `prefix`.

    `get_port` is called per request (the view may be started after the router is made).
    `info`, when given, adds its dict to ``GET {info_path}`` (None leaves that route out).
    `get_key` gives the key the upstream WebSocket presents (a `RigView`'s `key`, which
    its viser requires); default None presents none, for a viser that asks for none.
    `unavailable`, called per request, gives why there is no view (then every route of
    the router answers 503 with that reason, the WebSocket is closed with 1011 before
    it is accepted, and `get_port` is not called) or None while there is one; default
    None: the view is always there.
    """
    prefix = "/" + prefix.strip("/")
    router = APIRouter()
    counters = _Counters()

    # --- HTTP ---------------------------------------------------------------------------
    @router.api_route(prefix, methods=["GET", "HEAD"], include_in_schema=False)
    async def to_slash(request: Request) -> RedirectResponse:
        query = request.url.query
        return RedirectResponse(prefix + "/" + (f"?{query}" if query else ""), status_code=307)

    @router.api_route(prefix + "/{path:path}", methods=["GET", "HEAD"], include_in_schema=False)
    async def relay_http(request: Request, path: str = "") -> Response:
        reason = unavailable() if unavailable is not None else None
        if reason is not None:
            return PlainTextResponse(reason, status_code=503)
        url = f"http://{UPSTREAM_HOST}:{get_port()}/{_upstream_path(path)}"
        client = httpx.AsyncClient(timeout=httpx.Timeout(30.0, connect=5.0))
        headers = {"accept-encoding": _accept_encoding(request.headers.get("accept-encoding"))}
        try:
            upstream = await client.send(
                client.build_request("GET", url, params=request.query_params, headers=headers),
                stream=True)
        except BaseException as exc:  # the client is closed whatever went wrong
            await client.aclose()
            if isinstance(exc, httpx.InvalidURL):  # not a URL of any file of the view
                return PlainTextResponse("no such file of the 3D view", status_code=404)
            if not isinstance(exc, httpx.HTTPError):
                raise
            log.warning("3D view relay: %s unreachable: %s", url, exc)
            return PlainTextResponse("the 3D view is not available", status_code=502)

        headers = {k: upstream.headers[k] for k in PASSED_HEADERS if k in upstream.headers}
        if request.method == "HEAD":  # viser answers GET only: its headers, no body
            await upstream.aclose()
            await client.aclose()
            return Response(status_code=upstream.status_code, headers=headers)

        closed = False

        async def close() -> None:
            nonlocal closed
            if not closed:
                closed = True
                await upstream.aclose()
                await client.aclose()

        async def body():
            try:
                async for chunk in upstream.aiter_raw():  # as received: still gzipped
                    yield chunk
            finally:  # also when the browser goes away mid-transfer
                await close()

        return StreamingResponse(body(), status_code=upstream.status_code, headers=headers,
                                 background=BackgroundTask(close))

    # --- WebSocket ----------------------------------------------------------------------
    async def relay_ws(ws: WebSocket, path: str = "") -> None:
        reason = unavailable() if unavailable is not None else None
        if reason is not None:
            await ws.close(code=1011, reason=reason[:100])  # a close reason's limit: 123 B
            return
        offered = [p for p in ws.scope.get("subprotocols", []) if _SUBPROTOCOL.fullmatch(p)]
        url = f"ws://{UPSTREAM_HOST}:{get_port()}/{_upstream_path(path)}"
        key = get_key() if get_key is not None else None
        try:
            upstream = await websockets.asyncio.client.connect(
                url, subprotocols=offered or None, max_size=MAX_MESSAGE_BYTES,
                compression=None, open_timeout=10, user_agent_header=None,
                additional_headers={VIEW_KEY_HEADER: key} if key is not None else None)
        except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as exc:
            log.warning("3D view relay: %s unreachable: %s", url, exc)
            await ws.close(code=1011)  # before accept: the handshake is refused
            return
        await ws.accept(subprotocol=upstream.subprotocol)
        counters.active += 1
        counters.total += 1

        async def browser_to_viser() -> tuple[int, str]:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    return message.get("code", 1000), message.get("reason") or ""
                if message.get("bytes") is not None:
                    await upstream.send(message["bytes"])
                elif message.get("text") is not None:
                    await upstream.send(message["text"])

        async def viser_to_browser() -> tuple[int, str]:
            try:
                async for data in upstream:
                    if isinstance(data, bytes):
                        await ws.send_bytes(data)
                    else:
                        await ws.send_text(data)
            except websockets.exceptions.ConnectionClosed:
                pass
            return upstream.close_code or 1000, upstream.close_reason or ""

        tasks = {asyncio.create_task(browser_to_viser(), name="viser-relay-up"):
                 "browser", asyncio.create_task(viser_to_browser(),
                                                name="viser-relay-down"): "viser"}
        code, reason, closed_by = 1000, "", "relay"
        try:
            done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            for task in pending:
                task.cancel()
            await asyncio.gather(*pending, return_exceptions=True)
            for task in done:
                closed_by = tasks[task]
                try:
                    code, reason = task.result()
                except Exception as exc:
                    # a send to the side that just went away
                    closed_by = "viser" if closed_by == "browser" else "browser"
                    code = getattr(exc, "code", 1000) or 1000
        finally:
            for task in tasks:
                task.cancel()
            counters.active -= 1
            if closed_by != "viser":
                await upstream.close(code=_close_code(code), reason=reason)
            else:
                await upstream.close()
            if (ws.application_state != WebSocketState.DISCONNECTED
                    and ws.client_state != WebSocketState.DISCONNECTED):
                try:
                    await ws.close(code=_close_code(code, 1011 if closed_by == "viser"
                                                    else 1000), reason=reason)
                except RuntimeError:
                    pass

    router.add_api_websocket_route(prefix, relay_ws)
    router.add_api_websocket_route(prefix + "/{path:path}", relay_ws)

    # --- status -------------------------------------------------------------------------
    if info_path is not None:
        @router.get(info_path, tags=["state"], summary="The 3D rig view: viser port, clients, "
                    "update rate", responses={503: {"description": "the console runs without "
                                                    "its 3D view: `detail` says why"}})
        def rig_view_info() -> dict[str, Any]:
            reason = unavailable() if unavailable is not None else None
            if reason is not None:
                raise HTTPException(503, reason)
            out: dict[str, Any] = {"path": prefix + "/", "port": get_port()}
            if info is not None:
                out.update(info())
            out["relay_connections"] = counters.active
            out["relay_connections_total"] = counters.total
            return out

    return router
