"""Limits on the console's HTTP connections that uvicorn lacks: a request's headers must
arrive within a deadline and within a size, else the connection is closed. uvicorn times
out a connection only once it has answered a request (`timeout_keep_alive`): a client that
connects and sends nothing, or sends its headers a byte at a time, would hold a socket and
its memory for ever (a few thousand such connections and nobody else gets in).

`limited_protocol(base, ...)` subclasses uvicorn's HTTP protocol (httptools' or h11's,
whichever uvicorn would pick) with a per-connection timer: armed when the connection opens
and when a new request's first byte arrives, disarmed when its headers are complete.
"""

from __future__ import annotations

import asyncio
from typing import Any

HEADER_TIMEOUT_S = 10.0
"""Seconds a client has to send a request's headers, from its connection or the request's
first byte: a browser or script sends them in milliseconds, even over a slow lab network;
a connection that has not done it within 10 s is holding a socket, not asking."""
MAX_HEADER_BYTES = 16 * 1024
"""A request's headers at most, the request line included (h11's own default limit): the
console's largest are a session cookie or a token and an Origin, well under 1 KiB."""
KEEP_ALIVE_S = 5.0
"""Seconds an idle connection stays open after an answer (uvicorn's default): a browser
reuses it for the next poll, a client that went silent frees it soon."""



def _answer(status: str, text: str) -> bytes:
    """A bare HTTP/1.1 response that closes the connection (no app involved)."""
    body = text.encode()
    return (f"HTTP/1.1 {status}\r\ncontent-type: text/plain; charset=utf-8\r\n"
            f"content-length: {len(body)}\r\nconnection: close\r\n\r\n").encode() + body


_TOO_LARGE = _answer("431 Request Header Fields Too Large", "the request's headers are too large")
_TOO_LATE = _answer("408 Request Timeout", "the request's headers came too late")


class _HeaderLimits:
    """The mixin: the header deadline and size of a uvicorn HTTP protocol."""

    header_timeout_s: float = HEADER_TIMEOUT_S
    max_header_bytes: int = MAX_HEADER_BYTES
    loop: asyncio.AbstractEventLoop
    transport: asyncio.Transport

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer: asyncio.TimerHandle | None = None
        self._header_bytes = 0
        super().connection_made(transport)  # type: ignore[misc]
        self._await_headers()

    def connection_lost(self, exc: Exception | None) -> None:
        self._headers_done()
        super().connection_lost(exc)  # type: ignore[misc]

    def _await_headers(self) -> None:
        if self._header_timer is None:
            self._header_bytes = 0
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._too_late)

    def _headers_done(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _too_late(self) -> None:
        self._header_timer = None
        self._close(_TOO_LATE if self._header_bytes else b"")

    def _close(self, answer: bytes) -> None:
        if not self.transport.is_closing():
            if answer:
                self.transport.write(answer)
            self.transport.close()

    def _count(self, data: bytes) -> None:
        """Count bytes received while headers are awaited; past the limit, close the
        connection with 431."""
        if self._header_timer is None:
            return
        self._header_bytes += len(data)
        if self._header_bytes > self.max_header_bytes:
            self._headers_done()
            self._close(_TOO_LARGE)


def _httptools(base: type) -> type:
    class Limited(_HeaderLimits, base):  # type: ignore[misc, valid-type]
        def data_received(self, data: bytes) -> None:
            super().data_received(data)  # a new request's first byte arms the timer
            if self._header_timer is not None and not self.transport.is_closing():
                self._count(data)

        def on_message_begin(self) -> None:
            super().on_message_begin()
            self._await_headers()

        def on_headers_complete(self) -> None:
            self._headers_done()
            super().on_headers_complete()

    return Limited


def _h11(base: type) -> type:
    # lazy: uvicorn's HTTP stack only for tribo serve (the CLI reads this module's defaults)
    import h11

    class Limited(_HeaderLimits, base):  # type: ignore[misc, valid-type]
        def data_received(self, data: bytes) -> None:
            if self.conn.their_state is h11.IDLE:  # a new request's first byte
                self._await_headers()
                self._header_bytes += len(data)  # h11 limits the headers' size itself
            super().data_received(data)
            if self.conn.their_state is not h11.IDLE:
                self._headers_done()

    return Limited


def limited_protocol(base: type | None = None, header_timeout_s: float = HEADER_TIMEOUT_S,
                     max_header_bytes: int = MAX_HEADER_BYTES) -> type:
    """uvicorn's HTTP protocol class `base` (default: the one uvicorn picks, httptools when
    installed) with the header deadline and size limit: a class for `uvicorn.run(http=...)`.
    h11 limits the size itself (pass `h11_max_incomplete_event_size` to uvicorn); for
    httptools, which has no limit, the bytes received before the headers are complete are
    counted (the chunk that completes them excepted, so the bound is approximate)."""
    # lazy: uvicorn's HTTP stack only for tribo serve (the CLI reads this module's defaults)
    from uvicorn.protocols.http.auto import AutoHTTPProtocol
    from uvicorn.protocols.http.h11_impl import H11Protocol

    base = AutoHTTPProtocol if base is None else base

    limited = _h11(base) if issubclass(base, H11Protocol) else _httptools(base)
    attrs: dict[str, Any] = {"header_timeout_s": header_timeout_s,
                             "max_header_bytes": max_header_bytes}
    return type(f"Limited{base.__name__}", (limited,), attrs)
