"""The interlock trips the latch holds for: the first since the last reset, and every
interlock that tripped since then (what the run's safe stop met after it).

A trip is known from the run's interlock event; an idle rig's trip (its rig I/O failed with
no run) only from the latch's reason (`INTERLOCK_LATCH`), which names the interlock.
"""

from __future__ import annotations

from typing import Any

from tribo.server.control.messages import INTERLOCK_LATCH, RunEvent

_LATCH_PREFIX, _LATCH_SUFFIX = INTERLOCK_LATCH.split("{name}")


def latch_interlock(reason: str | None) -> str | None:
    """The interlock a latch reason names (`INTERLOCK_LATCH`), None for another latch."""
    if reason and reason.startswith(_LATCH_PREFIX) and reason.endswith(_LATCH_SUFFIX):
        return reason[len(_LATCH_PREFIX):len(reason) - len(_LATCH_SUFFIX)] or None
    return None


class Trips:
    """The trips since the last reset; the console's lock guards them."""

    def __init__(self) -> None:
        self.trip: dict[str, Any] | None = None  # the first trip's event data, run_id, t_s
        self.interlock: str | None = None  # the header's short text: the trip's reason
        self._tripped: list[str] = []  # every interlock that tripped, in order

    def tripped_by(self, msg: RunEvent) -> None:
        """An interlock's run event: the first since the last reset is the trip (the one
        the latch names); later ones (what the safe stop met) are counted as tripped."""
        name = (msg.data or {}).get("name")
        if self.trip is None:
            self.trip = {**(msg.data or {}), "run_id": msg.run_id, "t_s": msg.t_s}
            self.interlock = msg.message
        if isinstance(name, str) and name not in self._tripped:
            self._tripped.append(name)

    def latched_idle(self, reason: str) -> None:
        """The latch names an interlock that no run event described: the idle rig's."""
        if self.interlock is None:
            self.interlock = reason

    def tripped(self, latch_reason: str | None) -> list[str]:
        """Every interlock that tripped, the one the latch names first."""
        tripped = list(self._tripped)
        named = latch_interlock(latch_reason)
        if named is not None and named not in tripped:
            tripped.insert(0, named)
        return tripped

    def clear(self) -> None:
        self.trip = None
        self._tripped = []
        self.interlock = None
