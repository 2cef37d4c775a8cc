"""The control loop's pace: real time, N times real time, or as fast as the CPU allows."""

from __future__ import annotations

import math
import time

PACE_NAMES = ("realtime", "fast")
MAX_PACE_FACTOR = 1000.0
"""A factor above this would ask for periods of 2 us: use "fast" instead."""


def parse_pace(pace: str | float) -> float | None:
    """Wall-clock speed-up of the loop: "realtime" -> 1.0, "fast" -> None (unpaced), a
    number or numeric string f in (0, 1000] -> f (the period lasts T / f of wall time).
    Raises ValueError naming the accepted forms."""
    if isinstance(pace, str):
        if pace == "realtime":
            return 1.0
        if pace == "fast":
            return None
        try:
            factor = float(pace)
        except ValueError:
            raise ValueError(f"pace must be 'realtime', 'fast' or a factor, got {pace!r}") from None
    elif isinstance(pace, (int, float)) and not isinstance(pace, bool):
        factor = float(pace)
    else:
        raise ValueError(f"pace must be 'realtime', 'fast' or a factor, got {pace!r}")
    if not (math.isfinite(factor) and 0 < factor <= MAX_PACE_FACTOR):
        raise ValueError(f"a pace factor must be a number above 0 and at most "
                         f"{MAX_PACE_FACTOR:g}, got {pace!r}")
    return factor


PACER_SPIN_S = 0.0003
"""The last part of a wait that is spun rather than slept (a sleep overshoots by ~0.1 ms)."""


class Pacer:
    """Absolute deadlines t0 + k * period: `wait()` returns at the next one (it sleeps,
    then spins the last PACER_SPIN_S); a wait that finds its deadline passed returns at once,
    and one that finds it more than a period passed counts it `late` (no catching up by
    skipping: every period is stepped). For loops
    outside the control process that drive a real-time rig (`tribo run --io udp://...`)."""

    def __init__(self, period_s: float, factor: float = 1.0) -> None:
        self._perf = time.perf_counter_ns
        self._sleep = time.sleep
        self.period_ns = round(period_s * 1e9 / factor)
        self._spin_ns = min(round(PACER_SPIN_S * 1e9), self.period_ns // 4)
        self._t0 = self._perf()
        self._k = 0
        self.late = 0

    def wait(self) -> None:
        deadline = self._t0 + self._k * self.period_ns
        self._k += 1
        remaining = deadline - self._perf()
        if remaining <= 0:
            if remaining < -self.period_ns:  # more than a period behind
                self.late += 1
            return
        if remaining > self._spin_ns:
            self._sleep((remaining - self._spin_ns) * 1e-9)
        perf = self._perf
        while perf() < deadline:
            pass
