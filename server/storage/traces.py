"""A run's trace: blocks of rows appended by the recorder, read back a page at a time
(`server.storage.trace` packs them), so memory stays flat for a run of any length."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError

from tribo.controller.trace import FIRST_TRACE_COLUMNS, TRACE_COLUMNS
from tribo.server.storage import trace
from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import Conflict, NotFound
from tribo.server.storage.models import TraceBlock

TRACE_PAGE_BLOCKS = 16
"""Blocks fetched per query while iterating a trace: ~0.5 MB at 16 columns, so memory is
flat however long the run, and no connection is held between two yields."""


def _full_width(rows: np.ndarray) -> np.ndarray:
    """Trace rows of a run stored before columns were appended to the trace (at least
    FIRST_TRACE_COLUMNS, fewer than TRACE_COLUMNS), widened to every column with nan for
    those it did not record; any other width as stored."""
    n_rows, n_cols = rows.shape
    if not FIRST_TRACE_COLUMNS <= n_cols < len(TRACE_COLUMNS):
        return rows
    out = np.full((n_rows, len(TRACE_COLUMNS)), np.nan)
    out[:, :n_cols] = rows
    return out


class TraceStore(StoreCore):
    """The store's traces."""

    def append_trace_blocks(self, run_id: int, blocks: list[tuple[int, np.ndarray]]) -> None:
        """Store blocks `(block_index, rows)` of a run's trace in one transaction (the
        recorder's batch: one commit however many blocks a fast run produced meanwhile).

        `rows` is (n_rows, n_cols) with t_s in column 0, kept exactly (float64); the other
        columns are kept as float32. Every block of a run has the same number of columns;
        a block index already stored raises Conflict, and then nothing of the batch is.
        """
        rows = []
        for block_index, columns in blocks:
            arr = trace.as_block(columns)
            n_rows, n_cols = arr.shape
            rows.append({"run_id": run_id, "block_index": int(block_index),
                         "t0_s": float(arr[0, 0]), "t1_s": float(arr[-1, 0]),
                         "n_rows": n_rows, "n_cols": n_cols, "data": trace.pack(arr)})
        if not rows:
            return
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        widths = {r["n_cols"] for r in rows}
        tb = TraceBlock.__table__
        try:
            with self.engine.begin() as conn:
                stored = conn.scalar(
                    sa.select(tb.c.n_cols).where(tb.c.run_id == run_id).limit(1))
                if stored is not None:
                    widths.add(stored)
                if len(widths) > 1:
                    raise ValueError(f"run {run_id}: trace blocks of {sorted(widths)} columns")
                conn.execute(tb.insert(), rows)
        except IntegrityError:
            if not self._has_run(run_id):
                raise NotFound(f"no run {run_id}") from None
            indexes = ", ".join(str(r["block_index"]) for r in rows)
            raise Conflict(f"run {run_id} already has one of trace blocks {indexes}") from None

    def trace_row_count(self, run_id: int) -> int:
        """How many trace rows a run has stored."""
        if not self._fits(run_id):
            return 0
        blocks = TraceBlock.__table__
        with self.engine.connect() as conn:
            return int(conn.scalar(
                sa.select(sa.func.coalesce(sa.func.sum(blocks.c.n_rows), 0))
                .where(blocks.c.run_id == run_id)))

    def iter_trace_rows(self, run_id: int, start_s: float | None = None,
                        end_s: float | None = None, every: int = 1) -> Iterator[np.ndarray]:
        """Yield a run's trace rows as float64 arrays (n, n_cols), one per stored block: a
        run stored before columns were appended to the trace gets every column, nan for
        those it did not record.

        Rows with start_s <= t_s < end_s (either bound optional; half-open so adjacent
        windows never share a row); `every` keeps every n-th of those rows, counting from
        the first one kept, across block boundaries. Blocks are read a page at a time, so
        memory stays flat for a run of any length. Raises NotFound (at the call) for an
        unknown run.
        """
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        if not self._has_run(run_id):
            raise NotFound(f"no run {run_id}")
        return self._trace_rows(run_id, start_s, end_s, int(every))

    def _trace_rows(self, run_id: int, start_s: float | None, end_s: float | None,
                    every: int) -> Iterator[np.ndarray]:
        b = TraceBlock.__table__.c
        base = sa.select(b.block_index, b.n_rows, b.n_cols, b.data).where(b.run_id == run_id)
        if start_s is not None:
            base = base.where(b.t1_s >= start_s)
        if end_s is not None:
            base = base.where(b.t0_s < end_s)
        base = base.order_by(b.block_index).limit(TRACE_PAGE_BLOCKS)
        last_index: int | None = None
        kept = 0  # rows in the window so far, for `every` across blocks
        while True:
            stmt = base if last_index is None else base.where(b.block_index > last_index)
            with self.engine.connect() as conn:
                page = conn.execute(stmt).all()
            if not page:
                return
            for block_index, n_rows, n_cols, data in page:
                last_index = block_index
                if start_s is None and end_s is None:
                    rows = np.arange(n_rows)
                else:
                    t = trace.unpack_times(data, n_rows, n_cols)
                    mask = np.ones(n_rows, dtype=bool)
                    if start_s is not None:
                        mask &= t >= start_s
                    if end_s is not None:
                        mask &= t < end_s
                    rows = np.flatnonzero(mask)
                n_in = rows.shape[0]
                if every > 1:
                    rows = rows[(-kept) % every::every]
                kept += n_in
                if rows.shape[0]:
                    yield _full_width(trace.unpack_rows(data, n_rows, n_cols, rows))
            del page
