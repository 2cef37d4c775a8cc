"""A WebSocket lives on only while its credentials do: every REVALIDATE_S the identity it
opened with is looked up again, and once the session has ended (logged out, expired), the
token was revoked, the account removed or the local mode ended, the console closes the
socket (1008). The live stream and the 3D view's relay both go through it.

A pure ASGI middleware: it watches the sockets the route's role check let in (the identity
it found is in the scope's state) without the routes knowing.
"""

from __future__ import annotations

import asyncio
import contextlib

from starlette.datastructures import Headers
from starlette.requests import cookie_parser
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from tribo.server.auth.authenticator import Authenticator, Unauthorized, Unavailable
from tribo.server.auth.config import SESSION_COOKIE

REVALIDATE_S = 2.0
"""How soon an open stream notices that its credentials ended."""
CLOSE_REASON = "credentials no longer valid: log in again"


class CredentialWatch:
    def __init__(self, app: ASGIApp, every_s: float = REVALIDATE_S) -> None:
        self.app = app
        self.every_s = every_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "websocket":
            await self.app(scope, receive, send)
            return
        closed = False
        watcher: asyncio.Task | None = None

        async def watched_send(message: Message) -> None:
            nonlocal watcher
            if closed:
                if message["type"] == "websocket.close":
                    return  # closed already, by the watch
                raise ConnectionResetError(CLOSE_REASON)
            await send(message)
            if message["type"] == "websocket.accept" and watcher is None:
                identity = (scope.get("state") or {}).get("identity")
                if identity is not None:
                    watcher = asyncio.create_task(watch(), name="credential-watch")

        async def watch() -> None:
            nonlocal closed
            auth: Authenticator = scope["app"].state.auth
            headers = Headers(scope=scope)
            cookie = cookie_parser(headers.get("cookie", "")).get(SESSION_COOKIE)
            client = scope.get("client")
            while True:
                await asyncio.sleep(self.every_s)
                try:
                    identity = await auth.identify(headers, {SESSION_COOKIE: cookie} if
                                                   cookie else {}, client[0] if client else None)
                except Unauthorized:
                    identity = None
                except Unavailable:  # the database, not the credentials: ask again later
                    continue
                if identity is None:
                    closed = True
                    await send({"type": "websocket.close", "code": 1008,
                                "reason": CLOSE_REASON})
                    return

        try:
            await self.app(scope, receive, watched_send)
        finally:
            if watcher is not None:
                watcher.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await watcher
