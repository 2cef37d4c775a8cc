"""What the control process reports: frozen dataclasses, one per kind of message.

They travel in length-prefixed pickle frames (`framing`) in the order they happened: a
run's rows are in the ring before the messages that follow them, `RunStarted` comes before
the run's events, `RunEnded` after its last one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from pydantic import ValidationError

from tribo.controller.lifecycle import EngineState, EventKind, RunStatus
from tribo.controller.run_summary import RunSummary

EMERGENCY_STOP = "emergency stop"
"""The latch reason of an emergency stop (and the reason of the run it aborted)."""
INTERLOCK_LATCH = "interlock trip ({name})"
"""The latch reason of an interlock trip (its values are in the run's interlock event)."""


@dataclass(frozen=True)
class StateChanged:
    """The loop's state: sent on every change and once when the loop starts.

    `latch` is the reason the emergency-stop latch holds (None: released); `safe` whether
    the rig is in its safe state (idle, specimen lifted, disk stopped); `unsafe` why not, as
    a reset would be refused (None when safe; its numbers refreshed at most every
    `UNSAFE_REFRESH_S`)."""

    state: EngineState
    run_id: int | None
    step: int | None
    latch: str | None
    safe: bool
    unsafe: str | None = None


@dataclass(frozen=True)
class RunStarted:
    """The control process started run `run_id` (its first row is in the ring)."""

    run_id: int
    tuning: dict[str, float]


@dataclass(frozen=True)
class RunEvent:
    """Something the engine reported during run `run_id` (JSON-ready)."""

    run_id: int
    t_s: float
    kind: EventKind
    step: int
    message: str
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"t_s": self.t_s, "kind": self.kind, "step": self.step,
                "message": self.message, "data": self.data or None}


@dataclass(frozen=True)
class RunEnded:
    """Run `run_id` ended (its safe stop is over); everything JSON-ready.

    `summary` is `Engine.summary()`, whose `samples` is the number of rows the run wrote
    into the ring; `profile` a recorded disk profile; `stribeck` the last Stribeck curve;
    `truth` the simulated plant's hidden state at the end (tests only)."""

    run_id: int
    status: RunStatus
    reason: str | None
    summary: RunSummary
    profile: dict[str, Any] | None
    stribeck: dict[str, Any] | None
    truth: dict[str, Any]


@dataclass(frozen=True)
class Timing:
    """The loop's timing, about once a second (dropped rather than queued when the pipe is
    full). Periods in ms over the last `window` periods; counters since the loop started."""

    p50_ms: float | None
    p99_ms: float | None
    max_ms: float | None
    work_p99_ms: float | None
    work_max_ms: float | None
    window: int
    periods: int
    missed: int
    skipped: int
    waited: int
    fifo: bool
    cpu: int | None
    pace: str
    dropped_messages: int
    io: dict[str, Any] | None = None  # the rig I/O: {"backend": "sim"}, or a bridge's link


class RefusalCause(StrEnum):
    """Why a command was refused."""

    BUSY = "busy"  # a run is active; a StartRun may be sent again later
    LATCHED = "latched"  # the emergency stop is latched
    UNSAFE = "unsafe"  # the rig is not in its safe state yet (ResetLatch)
    INVALID = "invalid"  # the command's content was refused
    FAILED = "failed"  # handling it raised


class CommandRefused(Exception):
    """Raised where a command's work finds it cannot be done: the loop answers the command
    with `Refused` of this cause and message."""

    def __init__(self, cause: RefusalCause, message: str) -> None:
        super().__init__(message)
        self.cause = cause
        self.message = message


def first_error(exc: ValidationError) -> str:
    """A refusal's first problem in a line: 'where: what' (the dotted field, if any)."""
    error = exc.errors()[0]
    where = ".".join(str(p) for p in error["loc"])
    return f"{where}: {error['msg']}" if where else error["msg"]


@dataclass(frozen=True)
class Refused:
    """A command was refused (or failed); nothing of it took effect."""

    command: str
    cause: RefusalCause
    message: str
    run_id: int | None = None
    request_id: int | None = None
    errors: list[dict[str, Any]] | None = None


@dataclass(frozen=True)
class Reply:
    """A command with a request id took effect (`data`: what it answers, if anything)."""

    command: str
    request_id: int
    data: dict[str, Any] | None = None


@dataclass(frozen=True)
class StopReceived:
    """The loop took `EmergencyStop(sequence)` at `received_s` (CLOCK_MONOTONIC, the same
    clock in every process of the machine), between two periods, and acted on it then."""

    sequence: int
    received_s: float


@dataclass(frozen=True)
class Exiting:
    """The control process's last message: why it exits."""

    reason: str


Message = (StateChanged | RunStarted | RunEvent | RunEnded | Timing | Refused | Reply
           | StopReceived | Exiting)
