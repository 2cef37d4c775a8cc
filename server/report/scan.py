"""One pass over a run's trace, a block at a time: per-step statistics, the temperatures'
extremes and the plot series, decimated on the server.

A one-hour run is 1.8 million rows; a report needs a few thousand points a plot and a
handful of sums a step, so nothing but those is kept: memory stays flat and the report of
an hour is ready in well under the 3 s the issue asks for (`benchmarks/bench_report.py`).
Runs stored before the sliding and temperature columns existed have fewer columns: the
missing ones read as nan here, and what depends on them comes out empty (None).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tribo.controller.trace import TEMPERATURE_COLUMNS, TRACE_COLUMNS

COLUMN_INDEX = {name: i for i, name in enumerate(TRACE_COLUMNS)}
MAX_POINTS = 2000
"""Points (bins) per plot series at most: about a plot's width in pixels on a printed
page, at 300 dpi (chosen)."""
CHUNK_ROWS = 65536
"""Rows gathered before they are processed: the store yields 500-row blocks, and numpy's
per-call cost is paid once per 65 536 rows instead (chosen: a few MB of memory)."""
SERIES: dict[str, tuple[str, str]] = {
    "mu_vs_distance": ("sliding_distance_m", "friction_coefficient"),
    "normal_force": ("t_s", "normal_force_n"),
    "normal_force_ref": ("t_s", "normal_force_ref_n"),
    **{name: ("t_s", name) for name in TEMPERATURE_COLUMNS},
}
"""The decimated series the report plots: name -> (x column, y column)."""


NEEDED = ("t_s", "step", "normal_force_n", "normal_force_ref_n", "friction_coefficient",
          "disk_speed_rpm", "sliding_speed_m_s", "sliding_distance_m", *TEMPERATURE_COLUMNS)
"""The trace columns a report reads (a source may leave the others in the database)."""
Columns = dict[str, np.ndarray]
"""Some consecutive rows of the trace as one array per column of NEEDED."""


def column(rows: np.ndarray, name: str) -> np.ndarray:
    """Column `name` of trace rows; all nan when the rows are of a run stored before it."""
    i = COLUMN_INDEX[name]
    if i < rows.shape[1]:
        return rows[:, i]
    return np.full(rows.shape[0], np.nan)


def columns_of(rows: np.ndarray) -> Columns:
    """Trace rows (n, c) as the scan's columns."""
    return {name: column(rows, name) for name in NEEDED}


def bin_means(values: np.ndarray, width: int) -> np.ndarray:
    """The mean of the finite values of each bin of `width` consecutive values (nan for a
    bin without one); the last bin may be shorter."""
    if width == 1:
        return values
    n = values.shape[0]
    full = n // width * width
    finite = np.isfinite(values)
    zeroed = np.where(finite, values, 0.0)
    sums = zeroed[:full].reshape(-1, width).sum(axis=1)
    counts = finite[:full].reshape(-1, width).sum(axis=1)
    if full < n:
        sums = np.append(sums, zeroed[full:].sum())
        counts = np.append(counts, finite[full:].sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


class BinMeans:
    """y against x thinned to the means of bins of `width` consecutive rows: the rule of
    the comparison view's series (`server.results.series`), so a run's report and its
    comparison draw the same curve. Each column's mean is over its finite rows; a bin
    without a finite x or y is left out."""

    def __init__(self, width: int) -> None:
        self.width = max(1, int(width))
        self._x: list[np.ndarray] = []
        self._y: list[np.ndarray] = []

    def add_means(self, mx: np.ndarray, my: np.ndarray) -> None:
        """The bins' means of x and y (`bin_means`), whole bins but for the last call."""
        keep = np.isfinite(mx) & np.isfinite(my)
        self._x.append(mx[keep])
        self._y.append(my[keep])

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Rows in whole bins (the last call of a scan may end with a partial one)."""
        self.add_means(bin_means(x, self.width), bin_means(y, self.width))

    def result(self, max_points: int) -> tuple[np.ndarray, np.ndarray]:
        """The bins' points; thinned once more when there are more than `max_points` (the
        row count the bins were sized for was an underestimate)."""
        x = np.concatenate(self._x) if self._x else np.empty(0)
        y = np.concatenate(self._y) if self._y else np.empty(0)
        if x.shape[0] > max_points:
            again = BinMeans(math.ceil(x.shape[0] / max_points))
            again.add(x, y)
            return again.result(max_points)
        return x, y


@dataclass
class StepStats:
    """Sums over the rows of one step (the trace's `step` column), enough for means and
    standard deviations without keeping the rows."""

    rows: int = 0
    t_first_s: float = math.nan
    t_last_s: float = math.nan
    mu_n: int = 0
    mu_shift: float = math.nan  # the step's first mu: sums of (mu - shift) lose no digits
    mu_sum: float = 0.0
    mu_sumsq: float = 0.0
    force_sum_n: float = 0.0  # over the rows with a mu (the specimen loaded)
    speed_n: int = 0
    speed_sum_m_s: float = 0.0
    rpm_n: int = 0
    rpm_sum: float = 0.0
    distance_first_m: float = math.nan
    distance_last_m: float = math.nan

    def add(self, cols: Columns) -> None:
        t = cols["t_s"]
        if not self.rows:
            self.t_first_s = float(t[0])
        self.rows += t.shape[0]
        self.t_last_s = float(t[-1])
        mu = cols["friction_coefficient"]
        has_mu = np.isfinite(mu)
        if has_mu.any():
            mus = mu[has_mu]
            if not self.mu_n:
                self.mu_shift = float(mus[0])
            d = mus - self.mu_shift
            self.mu_n += mus.shape[0]
            self.mu_sum += float(d.sum())
            self.mu_sumsq += float(d @ d)
            self.force_sum_n += float(cols["normal_force_n"][has_mu].sum())
        speed = cols["sliding_speed_m_s"]
        finite = np.isfinite(speed)
        self.speed_n += int(finite.sum())
        self.speed_sum_m_s += float(speed[finite].sum())
        rpm = cols["disk_speed_rpm"]
        finite = np.isfinite(rpm)
        self.rpm_n += int(finite.sum())
        self.rpm_sum += float(rpm[finite].sum())
        dist = cols["sliding_distance_m"]
        finite = np.flatnonzero(np.isfinite(dist))
        if finite.shape[0]:
            if math.isnan(self.distance_first_m):
                self.distance_first_m = float(dist[finite[0]])
            self.distance_last_m = float(dist[finite[-1]])

    def as_dict(self) -> dict[str, Any]:
        """Means and the population standard deviation of mu over the step's loaded rows;
        None where the step had no such rows."""
        mean = std = force = None
        if self.mu_n:
            m = self.mu_sum / self.mu_n
            mean = self.mu_shift + m
            std = math.sqrt(max(0.0, self.mu_sumsq / self.mu_n - m * m))
            force = self.force_sum_n / self.mu_n
        distance = None
        if not math.isnan(self.distance_first_m):
            distance = self.distance_last_m - self.distance_first_m
        return {
            "rows": self.rows, "t_first_s": self.t_first_s, "t_last_s": self.t_last_s,
            "mu_samples": self.mu_n, "mu_mean": mean, "mu_std": std,
            "normal_force_mean_n": force,
            "sliding_speed_mean_m_s": self.speed_sum_m_s / self.speed_n if self.speed_n
            else None,
            "disk_speed_mean_rpm": self.rpm_sum / self.rpm_n if self.rpm_n else None,
            "sliding_distance_m": distance,
        }


@dataclass
class Extremes:
    """First, highest and last finite value of one column."""

    start: float | None = None
    max: float | None = None
    end: float | None = None

    def add(self, values: np.ndarray) -> None:
        finite = values[np.isfinite(values)]
        if not finite.shape[0]:
            return
        if self.start is None:
            self.start = float(finite[0])
        top = float(finite.max())
        self.max = top if self.max is None else max(self.max, top)
        self.end = float(finite[-1])


@dataclass
class TraceScan:
    """Feed it a run's trace (`add`, blocks of columns in time order), then read
    `result()`.

    `expected_rows` sizes the decimation bins (the run's stored row count); a wrong guess
    costs only a second decimation pass."""

    expected_rows: int
    max_points: int = MAX_POINTS
    steps: dict[int, StepStats] = field(default_factory=dict)
    temperatures: dict[str, Extremes] = field(
        default_factory=lambda: {name: Extremes() for name in TEMPERATURE_COLUMNS})
    rows: int = 0
    last_t_s: float | None = None
    last_distance_m: float | None = None

    def __post_init__(self) -> None:
        self._width = math.ceil(max(1, self.expected_rows) / self.max_points)
        self._bins = {name: BinMeans(self._width) for name in SERIES}
        self._pending: list[Columns] = []
        self._pending_rows = 0

    def add(self, cols: Columns) -> None:
        """Consecutive rows as columns (`columns_of`); a column missing or None (a run
        stored before it) reads as nan."""
        n = next((len(v) for v in cols.values() if v is not None), 0)
        if not n:
            return
        nan = None
        full: Columns = {}
        for name in NEEDED:
            values = cols.get(name)
            if values is None:
                nan = np.full(n, np.nan) if nan is None else nan
                values = nan
            full[name] = values
        self._pending.append(full)
        self._pending_rows += n
        if self._pending_rows >= CHUNK_ROWS:
            self._flush(final=False)

    def add_all(self, blocks: Iterable[Columns]) -> TraceScan:
        for cols in blocks:
            self.add(cols)
        return self

    def _flush(self, final: bool) -> None:
        if not self._pending:
            return
        if len(self._pending) == 1:
            cols = self._pending[0]
        else:
            cols = {name: np.concatenate([p[name] for p in self._pending]) for name in NEEDED}
        n = cols["t_s"].shape[0]
        cut = n if final else n // self._width * self._width
        rest = {name: v[cut:] for name, v in cols.items()}
        self._pending = [rest] if cut < n else []
        self._pending_rows = n - cut
        if cut:
            self._process({name: v[:cut] for name, v in cols.items()})

    def _process(self, cols: Columns) -> None:
        t = cols["t_s"]
        self.rows += t.shape[0]
        self.last_t_s = float(t[-1])
        dist = cols["sliding_distance_m"]
        finite = np.flatnonzero(np.isfinite(dist))
        if finite.shape[0]:
            self.last_distance_m = float(dist[finite[-1]])
        means: dict[str, np.ndarray] = {}
        for name, (x, y) in SERIES.items():
            for c in (x, y):
                if c not in means:
                    means[c] = bin_means(cols[c], self._width)
            self._bins[name].add_means(means[x], means[y])
        for name, extremes in self.temperatures.items():
            extremes.add(cols[name])
        step = cols["step"]
        cuts = [0, *(np.flatnonzero(np.diff(step)) + 1).tolist(), step.shape[0]]
        for a, b in itertools.pairwise(cuts):
            self.steps.setdefault(int(step[a]), StepStats()).add(
                {name: v[a:b] for name, v in cols.items()})

    def result(self) -> dict[str, Any]:
        """Everything the scan found, JSON-ready (plain floats and lists)."""
        self._flush(final=True)
        series = {}
        for name, (x_name, y_name) in SERIES.items():
            x, y = self._bins[name].result(self.max_points)
            series[name] = {x_name: x.tolist(), y_name: y.tolist()}
        return {
            "rows": self.rows, "last_t_s": self.last_t_s,
            "last_sliding_distance_m": self.last_distance_m,
            "steps": {index: s.as_dict() for index, s in sorted(self.steps.items())},
            "temperatures": {name: {"start_c": e.start, "max_c": e.max, "end_c": e.end}
                             for name, e in self.temperatures.items()},
            "series": series,
        }
