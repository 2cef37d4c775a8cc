"""The message pipe (control process -> server): length-prefixed pickle frames.

The child writes with non-blocking `os.write` and never blocks on a parent that does not
read: what the pipe does not take waits in its `Outbox`; droppable messages (the timing
report) are dropped while anything is waiting, every other message is kept until sent.
The parent reads with `Inbox` (non-blocking, frames reassembled).
"""

from __future__ import annotations

import os
import pickle
import select
import struct
import time
from multiprocessing.connection import Connection

from tribo.server.control.messages import Message

try:
    import fcntl
except ImportError:  # not POSIX: the pipe keeps its default buffer
    fcntl = None

PIPE_BYTES = 1 << 20  # asked for (F_SETPIPE_SZ), best effort
_F_SETPIPE_SZ = 1031
_FRAME = struct.Struct("<I")


def encode(msg: Message) -> bytes:
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    return _FRAME.pack(len(data)) + data


def grow_pipe(fd: int) -> None:
    """Ask for a 1 MiB pipe buffer (best effort: the default 64 KiB does too)."""
    if fcntl is None:
        return
    try:
        fcntl.fcntl(fd, _F_SETPIPE_SZ, PIPE_BYTES)
    except OSError:
        pass


class Outbox:
    """Child side: frames wait here until the pipe takes them."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        os.set_blocking(fd, False)
        grow_pipe(fd)
        self.pending = bytearray()
        self.dropped = 0
        self.broken = False

    def put(self, msg: Message, droppable: bool = False) -> None:
        if self.broken:
            return
        if droppable:
            self.flush()
            if self.pending:  # the pipe would block: drop rather than queue
                self.dropped += 1
                return
        self.pending += encode(msg)

    def flush(self) -> None:
        if not self.pending or self.broken:
            return
        try:
            n = os.write(self.fd, self.pending)
        except BlockingIOError:
            return
        except OSError:  # the parent closed its end or is gone
            self.broken = True
            self.pending.clear()
            return
        del self.pending[:n]

    def drain(self, timeout_s: float) -> None:
        """Keep handing the waiting frames over for up to `timeout_s` (at exit)."""
        end = time.monotonic() + timeout_s
        while self.pending and not self.broken and time.monotonic() < end:
            self.flush()
            if self.pending:
                time.sleep(0.002)


class Inbox:
    """Parent side: non-blocking reads, frames reassembled."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.fd = conn.fileno()
        os.set_blocking(self.fd, False)
        self.buf = bytearray()
        self.eof = False

    def wait(self, timeout_s: float) -> bool:
        """Block until something can be read (or the pipe closed), at most `timeout_s`."""
        if self.eof:
            time.sleep(timeout_s)
            return False
        try:
            ready, _, _ = select.select([self.fd], [], [], timeout_s)
        except (OSError, ValueError):
            return False
        return bool(ready)

    def read(self) -> list[Message]:
        while not self.eof:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            except OSError:
                self.eof = True
                break
            if not chunk:
                self.eof = True
                break
            self.buf += chunk
        out = []
        buf = self.buf
        pos = 0
        while len(buf) - pos >= _FRAME.size:
            (n,) = _FRAME.unpack_from(buf, pos)
            if len(buf) - pos - _FRAME.size < n:
                break
            start = pos + _FRAME.size
            out.append(pickle.loads(buf[start:start + n]))
            pos = start + n
        if pos:
            del buf[:pos]
        return out
