"""What the console knows of the control process, in one place under one lock.

The parts of the console (`server.console`) share it: the run the control process has
(offered, active, its step), the state it last reported, the latch as the console sees it,
and `version`, bumped by every change a live client shows. The part named beside a field
is the one that sets it from what it decides or is told (`idle` ends a run for the run
records, `control_lost` an exited process for the dispatcher); the others read it, with
`lock` held where a decision depends on it (the emergency stop's `stop_now` alone reads
and latches without it).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from tribo.controller.lifecycle import EngineState
from tribo.server.control.messages import StateChanged


def now() -> str:
    """The wall-clock time a record states (UTC, ISO 8601)."""
    return datetime.now(UTC).isoformat()


@dataclass(frozen=True)
class Latched:
    """The emergency-stop latch as the console knows it."""

    reason: str
    since: str
    run_id: int | None  # the run that was active or being started when it latched


class ConsoleState:
    """The shared view; `lock` (re-entrant) guards the decisions taken on it."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.version = 0  # bumps on every change a live client shows
        self.active_run_id: int | None = None  # RunStarted to its end (`runs`)
        self.starting_run_id: int | None = None  # offered, no answer yet (`queue`, `runs`)
        self.current_step: int | None = None  # the active run's step (`runs`)
        self.control_state = EngineState.IDLE  # as the control process reports it
        self.safe = False  # the control process says the rig is in its safe state
        self.unsafe: str | None = "the control process has not reported yet"  # why not
        self.timing: dict[str, Any] = {}  # the loop's last timing report
        self.latched: Latched | None = None  # the latch's (`latch`)

    def changed(self) -> None:
        """A change a live client shows: it asks for the status again."""
        self.version += 1

    def running(self) -> int | None:
        """The run the control process has: the active one, else the one offered."""
        return self.active_run_id if self.active_run_id is not None else self.starting_run_id

    def reported(self, msg: StateChanged) -> None:
        """The control process's own state: what its engine does, whether the rig is safe."""
        self.control_state = msg.state
        self.safe = msg.safe
        self.unsafe = msg.unsafe

    def idle(self) -> None:
        """No run active or starting any more."""
        self.active_run_id = None
        self.starting_run_id = None
        self.current_step = None
        self.changed()

    def control_lost(self) -> None:
        """The control process exited: nothing it reported holds, the rig is not known
        safe until its successor says so."""
        self.control_state = EngineState.IDLE
        self.safe = False
        self.unsafe = "the control process exited: a new one is being started"
        self.timing = {}
