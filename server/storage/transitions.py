"""The run status machine: the one table every status change is checked against."""

from __future__ import annotations

RUN_STATUSES: tuple[str, ...] = (
    "queued", "running", "completed", "aborted", "failed", "interrupted",
)

RUN_TRANSITIONS: dict[str, set[str]] = {
    # A queued run starts, or is cancelled (a cancelled run is recorded as aborted), or
    # fails to start (the control process refused it).
    "queued": {"running", "aborted", "failed"},
    # A running run ends one way or another; "interrupted" is set at start-up for a run
    # the server was executing when it stopped.
    "running": {"completed", "aborted", "failed", "interrupted"},
    # Terminal states go nowhere.
    "completed": set(),
    "aborted": set(),
    "failed": set(),
    "interrupted": set(),
}

TERMINAL_STATUSES: frozenset[str] = frozenset(s for s, nxt in RUN_TRANSITIONS.items() if not nxt)

assert set(RUN_TRANSITIONS) == set(RUN_STATUSES)
assert all(nxt <= set(RUN_STATUSES) for nxt in RUN_TRANSITIONS.values())


def transition_allowed(current: str, new: str) -> bool:
    """True when RUN_TRANSITIONS lets a run go from `current` to `new`."""
    return new in RUN_TRANSITIONS.get(current, ())
