"""The control loop's pace: real time, N times real time, or as fast as the CPU allows."""

from __future__ import annotations

import math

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
