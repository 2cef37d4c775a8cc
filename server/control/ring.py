"""Shared-memory sample ring: one writer (the control process), many readers (the server).

The ring lives in a `multiprocessing.shared_memory.SharedMemory` block created by the
server process and attached by name in the control process. Each row is float64
``[seq, run_id, *TRACE_COLUMNS]`` (run_id -1 while the rig is idle). The header holds the
write count (uint64): row ``seq`` lives in slot ``seq % capacity`` and is published when the
count passes it.

`write` never blocks and never waits for a reader: a reader that falls behind is skipped
ahead and told how many rows it missed. One reader, the recorder, may publish how far it
has read (`hold`): a writer that may wait (the `fast` pace, where nothing real moves) asks
`room()` before writing and waits while the recorder is a ring behind; a real-time writer
never asks. The writer's next row may be half written
at any moment, so a reader trusts only the newest ``capacity - 1`` published rows and
re-checks the count after copying (rows overwritten meanwhile are dropped and counted).
Stores are ordered on x86-64 (the row is written before the count), which is what the
re-check relies on.

Layout: a 64-byte header of uint64 ``[magic, version, capacity, width, count, wall, hold,
0]`` (wall: the float64 bits of the Unix time of the newest write, to date live samples;
hold: the recorder's read position), then ``capacity`` rows of ``width`` float64. Attaching
reads the layout from the header.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from multiprocessing import resource_tracker
from multiprocessing.shared_memory import SharedMemory

import numpy as np

from tribo.controller.trace import TRACE_COLUMNS

__all__ = ["DEFAULT_CAPACITY", "IDLE_RUN_ID", "RING_COLUMNS", "RUN_ID_COLUMN", "RingError",
           "SEQ_COLUMN", "SampleRing", "TRACE_SLICE"]

IDLE_RUN_ID = -1
"""run_id of the rows written while no run is active."""

RING_COLUMNS: tuple[str, ...] = ("seq", "run_id", *TRACE_COLUMNS)
"""A ring row: its sequence number, the run it belongs to, the trace row."""

SEQ_COLUMN = RING_COLUMNS.index("seq")
RUN_ID_COLUMN = RING_COLUMNS.index("run_id")
TRACE_SLICE = slice(RING_COLUMNS.index(TRACE_COLUMNS[0]), None)
"""Where a ring row's sequence number, run id and trace row are (what `write` is given, the
run id and the trace row, follows the seq)."""

DEFAULT_CAPACITY = 65536
"""Rows kept: 131 s at 500 Hz (8 MiB)."""

HEADER_BYTES = 64
_MAGIC = 0x474E_4952_4F42_4952  # b"RIBORING" read as a little-endian uint64
_VERSION = 2
_H_MAGIC, _H_VERSION, _H_CAPACITY, _H_WIDTH, _H_COUNT, _H_WALL, _H_HOLD = range(7)


class RingError(RuntimeError):
    """The shared-memory block is not a sample ring of this layout."""


def _attach_untracked(name: str) -> SharedMemory:
    """Attach without registering with the resource tracker: only the creator owns the
    block (before Python 3.13 attaching registers it too, and the attaching process's
    tracker would then unlink the creator's block at exit)."""
    if sys.version_info >= (3, 13):
        return SharedMemory(name=name, create=False, track=False)
    original = resource_tracker.register

    def register(rname: str, rtype: str) -> None:
        if rtype != "shared_memory":
            original(rname, rtype)

    resource_tracker.register = register
    try:
        return SharedMemory(name=name, create=False)
    finally:
        resource_tracker.register = original


class SampleRing:
    """A single-writer, many-reader ring of float64 rows ``[seq, run_id, *TRACE_COLUMNS]``.

    ``SampleRing(capacity=...)`` creates a new block (the server); ``SampleRing.attach(name)``
    opens an existing one (the control process, other readers). Only the creator should
    call `unlink`; every process calls `close`.
    """

    def __init__(self, name: str | None = None, *, capacity: int = DEFAULT_CAPACITY,
                 create: bool = True) -> None:
        if create:
            width = len(RING_COLUMNS)
            if capacity < 2:
                raise ValueError(f"capacity must be at least 2 rows, got {capacity}")
            size = HEADER_BYTES + capacity * width * 8
            self._shm = SharedMemory(name=name, create=True, size=size)
            header = np.ndarray((HEADER_BYTES // 8,), np.uint64, self._shm.buf, 0)
            header[:] = 0
            header[_H_CAPACITY] = capacity
            header[_H_WIDTH] = width
            header[_H_VERSION] = _VERSION
            header[_H_MAGIC] = _MAGIC  # last: the block is a ring from here on
        else:
            if name is None:
                raise ValueError("attaching needs the ring's name")
            self._shm = _attach_untracked(name)
            if self._shm.size < HEADER_BYTES:
                self._shm.close()
                raise RingError(f"shared memory {name!r} is too small to be a sample ring")
            header = np.ndarray((HEADER_BYTES // 8,), np.uint64, self._shm.buf, 0)
            magic, version = int(header[_H_MAGIC]), int(header[_H_VERSION])
            capacity, width = int(header[_H_CAPACITY]), int(header[_H_WIDTH])
            if (magic != _MAGIC or version != _VERSION or capacity < 2 or width < 2
                    or self._shm.size < HEADER_BYTES + capacity * width * 8):
                del header
                self._shm.close()
                raise RingError(f"shared memory {name!r} is not a sample ring "
                                f"(version {_VERSION})")
        self._owner = create
        self._closed = False
        self._unlinked = False
        self.capacity = capacity
        self.width = width
        self._header = header
        self._count_view = header[_H_COUNT:_H_COUNT + 1]
        self._wall_view = header[_H_WALL:_H_WALL + 1].view(np.float64)
        self._hold_view = header[_H_HOLD:_H_HOLD + 1]
        self._data = np.ndarray((capacity, width), np.float64, self._shm.buf, HEADER_BYTES)
        self._next = int(header[_H_COUNT])  # the writer's own count (one writer only)

    @classmethod
    def attach(cls, name: str) -> SampleRing:
        """Open a ring created by another process."""
        return cls(name, create=False)

    @property
    def columns(self) -> tuple[str, ...]:
        """``("seq", "run_id", *TRACE_COLUMNS)``."""
        return RING_COLUMNS

    @property
    def name(self) -> str:
        """The block's name, to attach from another process."""
        return self._shm.name

    @property
    def count(self) -> int:
        """Rows written so far (the seq the next row will get)."""
        return int(self._count_view[0])

    # --- writer ----------------------------------------------------------------------
    def write(self, row: Sequence[float]) -> int:
        """Append ``row = (run_id, *trace values)``; the ring adds the seq. Never blocks.

        Returns the row's seq. Only one process may write."""
        seq = self._next
        dest = self._data[seq % self.capacity]
        dest[RUN_ID_COLUMN:] = row
        dest[SEQ_COLUMN] = seq
        self._next = seq + 1
        self._count_view[0] = seq + 1  # publish after the row is complete
        self._wall_view[0] = time.time()
        return seq

    def room(self) -> int:
        """Rows the writer may write before it overwrites one the recorder has not read
        (capacity - 1 while no reader holds the ring)."""
        held = int(self._hold_view[0])  # seq + 1 of the holder's position; 0: no holder
        if held == 0:
            return self.capacity - 1
        return self.capacity - 1 - (self._next - (held - 1))

    # --- readers ---------------------------------------------------------------------
    def hold(self, seq: int) -> None:
        """The recorder has read every row before `seq` (see `room`). One reader only."""
        self._hold_view[0] = seq + 1

    def read_since(self, seq: int) -> tuple[np.ndarray, int, int]:
        """Rows with seq >= `seq` written so far: ``(rows, next_seq, dropped)``.

        `rows` is a copy (n x width). A reader that fell behind is skipped ahead to the
        oldest row still safe to read; `dropped` counts the rows it missed. Pass `next_seq`
        to the next call."""
        if seq < 0:
            raise ValueError(f"seq must be >= 0, got {seq}")
        cap = self.capacity
        keep = cap - 1  # the slot after the newest may be being rewritten right now
        count = int(self._count_view[0])
        if seq > count:  # a seq from a ring that was recreated: start over from now
            seq = count
        start = max(seq, count - keep)
        dropped = start - seq
        n = count - start
        rows = np.empty((n, self.width), np.float64)
        if n:
            i0 = start % cap
            first = min(n, cap - i0)
            rows[:first] = self._data[i0:i0 + first]
            if first < n:
                rows[first:] = self._data[:n - first]
            oldest_valid = int(self._count_view[0]) - keep
            if oldest_valid > start:  # the writer lapped part of what was copied
                lost = min(oldest_valid - start, n)
                rows = rows[lost:].copy()
                dropped += lost
        return rows, count, dropped

    def newest_wall_time_s(self) -> float:
        """Unix time at which the newest row was written (0 before the first)."""
        return float(self._wall_view[0])

    def latest(self) -> np.ndarray | None:
        """A copy of the newest row, or None before the first write."""
        while True:
            count = int(self._count_view[0])
            if count == 0:
                return None
            row = self._data[(count - 1) % self.capacity].copy()
            if int(self._count_view[0]) - (self.capacity - 1) <= count - 1:
                return row

    # --- lifetime --------------------------------------------------------------------
    def close(self) -> None:
        """Release this process's mapping (the block stays until unlinked). Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._data = None  # the views must go before the buffer can be released
        self._header = None
        self._count_view = None
        self._wall_view = None
        self._hold_view = None
        self._shm.close()

    def unlink(self) -> None:
        """Remove the block by name (creator only; mappings still open stay valid)."""
        if not self._unlinked:
            self._unlinked = True
            self._shm.unlink()

    def __enter__(self) -> SampleRing:
        return self

    def __exit__(self, *exc) -> None:
        owner = self._owner
        self.close()
        if owner:
            self.unlink()
