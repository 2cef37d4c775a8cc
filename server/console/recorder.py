"""The recorder: every ring row of the run being executed, into trace blocks of 500 rows
(1 s at 2 ms).

It reads the ring with its own cursor and publishes how far it has read (`ring.hold`), so
that a `fast` loop, which may wait, waits for it instead of overwriting rows it has not
stored; a real-time loop never waits, and if the recorder ever falls a whole ring behind
the rows it missed are counted. At the run's end the rows stored are compared with the
rows the run wrote (the engine's sample count): the difference is the run's
`samples_lost`, never silently zero.

Only the supervisor thread calls it.
"""

from __future__ import annotations

import logging

import numpy as np

from tribo.server.control.ring import RUN_ID_COLUMN, TRACE_SLICE, SampleRing
from tribo.server.storage import Store

log = logging.getLogger("tribo.recorder")

BLOCK_ROWS = 500
"""Rows per stored trace block (1 s at 2 ms)."""


class Recorder:
    """Keeps the rows of one run at a time (`begin` ... `end`)."""

    def __init__(self, ring: SampleRing, store: Store) -> None:
        self.ring = ring
        self.store = store
        self.seq = ring.count
        ring.hold(self.seq)
        self.run_id: int | None = None
        self._pending: list[np.ndarray] = []
        self._pending_rows = 0
        self._blocks = 0
        self.rows_stored = 0
        self.rows_missed = 0  # dropped while a run was recorded (may include idle rows)

    def begin(self, run_id: int) -> None:
        """Keep the rows of `run_id` from now on (they may already be in the ring)."""
        if self.run_id == run_id:
            return
        self.run_id = run_id
        self._pending = []
        self._pending_rows = 0
        self._blocks = 0
        self.rows_stored = 0
        self.rows_missed = 0

    @property
    def rows_seen(self) -> int:
        """Rows of the run read from the ring so far (stored or pending)."""
        return self.rows_stored + self._pending_rows

    def drain(self) -> int:
        """Read the ring up to now and store the complete blocks; the rows lost since the
        last call (the ring had overwritten them)."""
        rows, self.seq, dropped = self.ring.read_since(self.seq)
        self.ring.hold(self.seq)
        if dropped:
            log.error("recorder fell behind: %d samples lost", dropped)
        if self.run_id is None:
            return dropped
        self.rows_missed += dropped
        if len(rows):
            mine = rows[rows[:, RUN_ID_COLUMN] == self.run_id][:, TRACE_SLICE]
            if len(mine):
                self._pending.append(mine)
                self._pending_rows += len(mine)
        self._store(final=False)
        return dropped

    def end(self, run_id: int, samples: int | None) -> int:
        """The run has ended: read the ring to now and store what is pending; how many of
        its `samples` rows (the engine's count; None: unknown) the store does not hold (a
        store that fails now loses what was pending, and says so in that number)."""
        if run_id != self.run_id:
            return samples or 0
        try:
            self.drain()
            self._store(final=True)
        except Exception:
            log.exception("run %d: its last trace rows could not be stored", run_id)
        stored = self.rows_stored
        self.run_id = None
        self._pending = []
        self._pending_rows = 0
        if samples is None:
            return self.rows_missed
        return max(0, int(samples) - stored)

    def _store(self, final: bool) -> None:
        if self._pending_rows < BLOCK_ROWS and not (final and self._pending_rows):
            return
        data = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        n_full = len(data) // BLOCK_ROWS
        cut = len(data) if final else n_full * BLOCK_ROWS
        blocks = [(self._blocks + i, data[i * BLOCK_ROWS:min(cut, (i + 1) * BLOCK_ROWS)])
                  for i in range(-(-cut // BLOCK_ROWS))]
        rest = data[cut:]
        self.store.append_trace_blocks(self.run_id, blocks)
        self._blocks += len(blocks)
        self.rows_stored += cut
        self._pending = [rest] if len(rest) else []
        self._pending_rows = len(rest)

