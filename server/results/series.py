"""A stored run's trace, decimated on the server to a size a browser (or a report) draws
at once: the mean of each column over bins of consecutive rows.

An hour's run is 1.8 million rows at 2 ms: sending it, or even unpacking every column of
it in Python, takes seconds. `binned_means` reads only the columns it is asked for, each
one a byte range of the packed block (`server.storage.trace`'s layout) cut out by the
database (`substr`, on SQLite and PostgreSQL alike), a page of blocks at a time, and
keeps one running sum and count per bin: memory stays flat for a run of any length.

Bins are runs of consecutive rows (the same number of rows each, the last one shorter),
so a bin is an interval of time; its point is the mean of every column over the rows of
the bin where that column is a number (nan, such as the friction coefficient without
contact, is left out; a bin with no number in a column gives null there). A mean per
bin, not a min/max envelope: the series are compared between runs (temperatures that
change slowly, the friction coefficient's level), where an envelope's band of sensor
noise would hide the difference between two runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sqlalchemy as sa

from tribo.controller.trace import COLUMNS, TEMPERATURE_COLUMNS, TRACE_COLUMNS
from tribo.server.storage import Store, trace
from tribo.server.storage.models import TraceBlock

PAGE_BLOCKS = 64
"""Blocks fetched per query: a few columns of 64 blocks of 500 rows are about 0.5 MB, and
no connection is held between pages."""
MAX_BINS = 100_000
"""The most bins a caller may ask for (a safety bound: the sums are kept in memory)."""

_DECIMALS = {c.name: c.decimals for c in COLUMNS}


def column_span(column: int, n_rows: int) -> tuple[int, int]:
    """Where column `column` of a packed block of `n_rows` rows lies: (byte offset, byte
    length), by `server.storage.trace`'s layout (t_s as float64 first, then each other
    column as float32)."""
    t_size = trace.T_DTYPE.itemsize
    v_size = trace.VALUE_DTYPE.itemsize
    if column == 0:
        return 0, t_size * n_rows
    return t_size * n_rows + v_size * n_rows * (column - 1), v_size * n_rows


def _span_sql(column: int, n_rows: sa.ColumnElement) -> tuple[sa.ColumnElement, ...]:
    """column_span as SQL over a block's own n_rows, 1-based for substr."""
    t_size = trace.T_DTYPE.itemsize
    v_size = trace.VALUE_DTYPE.itemsize
    if column == 0:
        return sa.literal(1, sa.Integer), sa.cast(t_size * n_rows, sa.Integer)
    start = 1 + t_size * n_rows + v_size * (column - 1) * n_rows
    return sa.cast(start, sa.Integer), sa.cast(v_size * n_rows, sa.Integer)


@dataclass
class Binned:
    """A run's trace thinned to `bins` points per column (see the module docstring)."""

    rows: int
    """Rows the bins cover (the run's stored rows when the read began)."""
    rows_per_bin: int
    columns: dict[str, list[float | None] | None]
    """Per column asked for: the bins' means (null: no number in that bin), or None when
    no block of the run has that column (a run stored before it was added) or no rows."""
    last: dict[str, float | None] = field(default_factory=dict)
    """Per column: its last number in the trace (null: none)."""
    maximum: dict[str, float | None] = field(default_factory=dict)
    """Per column: its largest number in the trace (null: none)."""


def _rounded(values: np.ndarray, name: str) -> list[float | None]:
    """Means rounded to the column's printed decimals (finer than the sensors), nan as
    null."""
    out = np.round(values, _DECIMALS.get(name, 6) + 1).tolist()
    return [None if math.isnan(v) else v for v in out]


def binned_means(store: Store, run_id: int, names: Sequence[str],
                 max_points: int) -> Binned:
    """The means of trace columns `names` over at most `max_points` bins of consecutive
    rows of run `run_id`'s stored trace (see the module docstring).

    Rows stored after the read began (a running run) are left out. Raises ValueError for
    an unknown column name or a bin count out of 1..MAX_BINS; an unknown run has no rows.
    """
    unknown = [n for n in names if n not in TRACE_COLUMNS]
    if unknown:
        raise ValueError(f"no trace column {', '.join(unknown)}")
    if isinstance(max_points, bool) or not 1 <= int(max_points) <= MAX_BINS:
        raise ValueError(f"max_points must be 1 to {MAX_BINS}, got {max_points!r}")
    names = list(dict.fromkeys(names))
    total = store.trace_row_count(run_id)
    if total == 0:
        return Binned(0, 0, {n: None for n in names}, {n: None for n in names},
                      {n: None for n in names})
    per = math.ceil(total / int(max_points))
    n_bins = math.ceil(total / per)
    sums = {n: np.zeros(n_bins) for n in names}
    counts = {n: np.zeros(n_bins) for n in names}
    present = set()
    last: dict[str, float | None] = {n: None for n in names}
    maximum = {n: -math.inf for n in names}
    first_row = 0
    for n_rows, values in column_pages(store, run_id, [TRACE_COLUMNS.index(n) for n in names]):
        take = min(n_rows, total - first_row)
        if take <= 0:
            break
        # the page's rows cut where a bin ends: one reduceat per column sums each piece
        b0, b1 = first_row // per, (first_row + take - 1) // per
        cuts = np.arange(b0 + 1, b1 + 1) * per - first_row
        starts = np.concatenate(([0], cuts))
        for name, column in zip(names, values, strict=True):
            if column is None:
                continue
            present.add(name)
            y = column[:take]
            ok = ~np.isnan(y)
            if not ok.any():
                continue
            sums[name][b0:b1 + 1] += np.add.reduceat(np.where(ok, y, 0.0), starts)
            counts[name][b0:b1 + 1] += np.add.reduceat(ok, starts, dtype=np.int64)
            y_ok = y[ok]
            last[name] = float(y_ok[-1])
            maximum[name] = max(maximum[name], float(y_ok.max()))
        first_row += take
    columns: dict[str, list[float | None] | None] = {}
    for name in names:
        if name not in present:
            columns[name] = None
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(counts[name] > 0, sums[name] / counts[name], np.nan)
        columns[name] = _rounded(means, name)
    return Binned(min(first_row, total), per, columns, last,
                  {n: (None if maximum[n] == -math.inf else maximum[n]) for n in names})


def column_pages(store: Store, run_id: int, indexes: list[int]
           ) -> Iterable[tuple[int, list[np.ndarray | None]]]:
    """(rows, [the column's values, or None when the run's blocks lack it]) per page of
    stored blocks, in row order; only the columns `indexes` leave the database (every
    block of a run has the same columns: the store refuses a batch of another width)."""
    b = TraceBlock.__table__.c
    parts = [sa.func.substr(b.data, *_span_sql(i, b.n_rows)) for i in indexes]
    base = (sa.select(b.block_index, b.n_rows, b.n_cols, *parts)
            .where(b.run_id == run_id).order_by(b.block_index).limit(PAGE_BLOCKS))
    last_index: int | None = None
    while True:
        stmt = base if last_index is None else base.where(b.block_index > last_index)
        with store.engine.connect() as conn:
            page = conn.execute(stmt).all()
        if not page:
            return
        last_index = page[-1][0]
        n_rows = sum(row[1] for row in page)
        n_cols = min(row[2] for row in page)
        columns: list[np.ndarray | None] = []
        for j, i in enumerate(indexes):
            if i >= n_cols:
                columns.append(None)  # a run stored before the column was added
                continue
            raw = b"".join(bytes(row[3 + j]) for row in page)
            dtype = trace.T_DTYPE if i == 0 else trace.VALUE_DTYPE
            if len(raw) != dtype.itemsize * n_rows:
                raise ValueError(f"run {run_id}: corrupt trace blocks after block "
                                 f"{page[0][0]} (column {i}: {len(raw)} bytes for "
                                 f"{n_rows} rows)")
            columns.append(np.frombuffer(raw, dtype=dtype).astype(np.float64))
        yield n_rows, columns


COMPARISON_POINTS = 1000
"""Points per series and run in a comparison: a chart is about 1000 pixels wide, so more
would not show."""
TEMPERATURES = TEMPERATURE_COLUMNS
COMPARISON_COLUMNS = ("t_s", "friction_coefficient", "sliding_distance_m", *TEMPERATURES)


def comparison_series(store: Store, run_id: int) -> dict[str, Any]:
    """What the comparison view draws of a run: mu against the sliding distance and the
    temperatures against time, COMPARISON_POINTS bin means each, with the total sliding
    distance and each thermocouple's highest reading (None where the run's trace lacks
    the column)."""
    b = binned_means(store, run_id, COMPARISON_COLUMNS, COMPARISON_POINTS)
    cols = b.columns
    mu = None
    if cols["sliding_distance_m"] is not None and cols["friction_coefficient"] is not None:
        mu = {"sliding_distance_m": cols["sliding_distance_m"],
              "friction_coefficient": cols["friction_coefficient"]}
    temps = None
    if cols["t_s"] is not None and any(cols[t] is not None for t in TEMPERATURES):
        temps = {"t_s": cols["t_s"], **{t: cols[t] for t in TEMPERATURES}}
    return {"rows": b.rows, "rows_per_bin": b.rows_per_bin, "mu_vs_distance": mu,
            "temperatures": temps, "sliding_distance_m": b.last.get("sliding_distance_m"),
            "max_temp_c": {t: b.maximum.get(t) for t in TEMPERATURES}}


def kept_series(store: Store, run_id: int, ended: bool) -> dict[str, Any]:
    """The run's comparison series: the kept one while the stored rows are those it was
    made of, else made now (and kept once the run has `ended`: its trace no longer
    grows)."""
    kept = store.get_series(run_id)
    if kept is not None and kept.get("rows") == store.trace_row_count(run_id):
        return kept
    series = comparison_series(store, run_id)
    if ended:
        store.set_series(run_id, series)
    return series
