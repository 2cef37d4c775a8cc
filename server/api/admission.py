"""Admission: at most `limit` HTTP requests are inside the application at once, from their
arrival until their answer starts; the emergency stop never waits for a place.

All requests share one event loop, and the loop runs the callbacks that are ready in the
order they became ready: with a storm of requests inside, a stop waits behind a turn of
each of them. Here the others wait for a place first, which costs the loop nothing, so the
ready queue the stop joins holds at most `limit` requests' work. A place is given back as
soon as the answer starts: a long download (a bundle streamed from its file) keeps none,
nor does a route that waits for a report's build (`give_back`).
A pure ASGI middleware, just inside the Host/Origin checks (which every request passes,
the stop's included).
"""

from __future__ import annotations

import asyncio

from starlette.types import ASGIApp, Message, Receive, Scope, Send

API_CONCURRENCY = 4
"""Requests inside the application at once (`tribo serve --api-concurrency`); also the
threads of the synchronous routes. Every Python thread shares one interpreter lock with the
event loop, so more would add waiting, not work (measured: with 8 the stop's p99 under the
hostile load was about 1.5 times that with 4); 4 keep a database that answers slowly busy."""
EXEMPT = frozenset({("POST", "/api/estop")})
"""Requests that never wait for a place (exactly this method and path; a variant of the
path waits like any request, and reaches no stop)."""


RELEASE = "admission_release"
"""The request state's key of its place's release: a route that waits long for something
else (a report being built) gives its place back first (`give_back`)."""


def give_back(state: object) -> None:
    """Give the request's place back now (`request.state`; nothing if it holds none)."""
    release = getattr(state, RELEASE, None)
    if release is not None:
        release()


class Admission:
    def __init__(self, app: ASGIApp, limit: int = API_CONCURRENCY,
                 exempt: frozenset[tuple[str, str]] = EXEMPT) -> None:
        if limit < 1:
            raise ValueError("the admission limit must be at least 1")
        self.app = app
        self.limit = limit
        self.exempt = exempt
        self._places: asyncio.Semaphore | None = None  # made on the server's event loop

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or (scope["method"], scope["path"]) in self.exempt:
            await self.app(scope, receive, send)
            return
        if self._places is None:
            self._places = asyncio.Semaphore(self.limit)
        places = self._places
        await places.acquire()
        held = True

        def release() -> None:
            nonlocal held
            if held:
                held = False
                places.release()

        scope.setdefault("state", {})[RELEASE] = release  # for a route about to wait long

        async def answer(message: Message) -> None:
            if message["type"] == "http.response.start":
                release()
            await send(message)

        try:
            await self.app(scope, receive, answer)
        finally:
            release()
