"""The loop's timing record: a rolling window of period lengths (the Rig tab's figures,
sent as `Timing`) and each run's own (`RunTiming`, kept in its summary as `loop_timing`)."""

from __future__ import annotations

import math

import numpy as np

STATS_WINDOW = 5000  # periods in the rolling statistics (10 s at 500 Hz)
RUN_TIMING_BIN_MS = 0.01
RUN_TIMING_MAX_MS = 1000.0
"""A run's period lengths are counted in bins of RUN_TIMING_BIN_MS up to RUN_TIMING_MAX_MS
(the p99 to 0.01 ms; a longer period counts in the last bin, the worst is kept exactly)."""


class PeriodStats:
    """Rolling window of period lengths (ms)."""

    def __init__(self, window: int = STATS_WINDOW) -> None:
        self.values = np.zeros(window)
        self.window = window
        self.n = 0

    def add(self, ms: float) -> None:
        self.values[self.n % self.window] = ms
        self.n += 1

    def figures(self) -> tuple[float, float, float]:
        v = self.values[:min(self.n, self.window)]
        if v.size == 0:
            return (math.nan, math.nan, math.nan)
        p50, p99 = np.percentile(v, (50.0, 99.0))
        return float(p50), float(p99), float(v.max())


class RunTiming:
    """The loop's timing over one run, from its first period to its end (kept in the run's
    summary as `loop_timing`, so a run on a starved machine says so): the deadlines missed
    and the periods skipped while it ran, and its period lengths' p50, p99 and worst, from
    a histogram (an hour's run is 1.8 million periods)."""

    def __init__(self, period_s: float, paced: bool, missed: int, skipped: int) -> None:
        """`period_s`: the wall-time period paced; `missed`, `skipped`: the loop's counters
        at the run's start."""
        self.period_ms = period_s * 1e3
        self.paced = paced
        self._missed0, self._skipped0 = missed, skipped
        self.counts = np.zeros(int(RUN_TIMING_MAX_MS / RUN_TIMING_BIN_MS) + 1, dtype=np.int64)
        self.n = 0
        self.worst_ms = 0.0
        self._last = len(self.counts) - 1

    def add(self, ms: float) -> None:
        i = int(ms * (1.0 / RUN_TIMING_BIN_MS))
        self.counts[i if i < self._last else self._last] += 1
        self.n += 1
        if ms > self.worst_ms:
            self.worst_ms = ms

    def _percentile(self, q: float) -> float | None:
        if not self.n:
            return None
        i = int(np.searchsorted(np.cumsum(self.counts), math.ceil(q * self.n - 1e-9)))
        return min(round((i + 1) * RUN_TIMING_BIN_MS, 6), self.worst_ms)  # its upper edge

    def as_dict(self, missed: int, skipped: int) -> dict[str, object]:
        """JSON-ready; `missed`, `skipped`: the loop's counters now."""
        return {"paced": self.paced, "period_ms": self.period_ms, "periods_timed": self.n,
                "missed_deadlines": missed - self._missed0,
                "skipped_periods": skipped - self._skipped0,
                "p50_period_ms": self._percentile(0.5), "p99_period_ms": self._percentile(0.99),
                "worst_period_ms": self.worst_ms if self.n else None}
