"""The states of the engine and of a run, the one table of a run's status changes, and the
kinds of events a run and the console record.

The engine, the control process, the console, the store and the API all use these enums,
so a state has one spelling and one meaning everywhere. Each member carries its own
docstring (`RunStatus.QUEUED.__doc__`), which the API documentation shows.

Who decides what: the control process decides a run's life once it has it (started,
ended and how); the console decides only what happens before that (queued, cancelled,
cleared) and records what the control process reports. `RUN_TRANSITIONS` is the table
every recorded status change is checked against.
"""

from __future__ import annotations

from enum import StrEnum


class _DocumentedEnum(StrEnum):
    """A string enum whose members are written ``NAME = "value", "docstring"``."""

    def __new__(cls, value: str, doc: str = ""):
        member = str.__new__(cls, value)
        member._value_ = value
        member.__doc__ = doc
        return member

    @classmethod
    def described(cls) -> str:
        """'value: docstring' for every member, one per line (for API descriptions)."""
        return "\n".join(f"- `{m.value}`: {m.__doc__}" for m in cls)

    @classmethod
    def described_as_kind(cls) -> str:
        """The description of a stored record's `kind`: a string, which a record of another
        version of the console may set to a kind not listed (it must not break a list)."""
        return ("what happened (a record stored by another version of the console may name a "
                "kind not listed):\n" + cls.described())


class EngineState(_DocumentedEnum):
    """What the engine (and so the control loop) is doing right now."""

    IDLE = "idle", "no run: the rig holds its safe state (specimen lifted, disk stopped)"
    RUNNING = "running", "a run's recipe steps are executing"
    STOPPING = "stopping", ("the run's steps are over (done, aborted or failed) and the safe "
                            "stop lifts the specimen and stops the disk")


class RunStatus(_DocumentedEnum):
    """A run's status as recorded in the store."""

    QUEUED = "queued", "waiting in the queue; nothing of it has run"
    RUNNING = "running", ("the control process has started it (its steps or its safe stop "
                          "are executing)")
    COMPLETED = "completed", ("every step ran to its end and the safe stop finished; "
                              "samples_lost says whether every sample was stored")
    ABORTED = "aborted", ("stopped by an operator (abort, emergency stop) or cancelled or "
                          "cleared before it started (then it has no started_at and no data)")
    FAILED = "failed", ("ended by a fault: a step could not do its task, a limit tripped, "
                        "the control process refused or lost it; the data so far is kept")
    INTERRUPTED = "interrupted", ("the server stopped while it ran; the data up to then is "
                                  "kept (marked at the next start)")


class EventKind(_DocumentedEnum):
    """What a run's event says happened (the engine's events, and the console's one of its
    own), kept with the run in the order they came."""

    RUN_STARTED = "run_started", "the control process started the run: its first step follows"
    STEP_STARTED = "step_started", "a step began (`step_index` names it)"
    STEP_ENDED = "step_ended", "a step ended; its figures are in the run's results"
    RUN_ABORTED = "run_aborted", ("an operator stopped the run (abort or emergency stop): the "
                                  "safe stop follows")
    RUN_FAILED = "run_failed", ("a fault ended the run (the message says which): the safe stop "
                                "follows")
    RIG_FAULT = "rig_fault", "the rig I/O reported a fault (a lost link, a backend's error)"
    INTERLOCK = "interlock", ("an interlock tripped: `data` has its name, the value and the "
                              "limit")
    TOUCHDOWN = "touchdown", "the touchdown found contact: `data.force_n` at that moment"
    TARE = "tare", "the load cell was tared: the offsets taken"
    PROFILE_RECORDED = "profile_recorded", "the disk's unevenness profile was recorded"
    DRIVE_IDENTIFIED = "drive_identified", ("a drive's inertia and friction were identified: "
                                            "the figures in `data`")
    STIFFNESS_IDENTIFIED = "stiffness_identified", ("the vertical stiffness was identified from "
                                                    "the loading curve")
    RUN_ENDED = "run_ended", "the safe stop is over: `data.status` is how the run ended"
    SAMPLES_LOST = "samples_lost", ("the console could not store some of the run's samples: "
                                    "`data.samples_lost` says how many")


class ConsoleEventKind(_DocumentedEnum):
    """What an event of the console (not of one run) says happened."""

    ESTOP = "estop", "an emergency stop: who pressed it, the run it stopped, the runs cleared"
    INTERLOCK = "interlock", ("a trip latched: `data` has its name and, when a run reported "
                              "it, the trip")
    ESTOP_RESET = "estop_reset", "the latch released, whichever it was"
    CONTROL_EXIT = "control_exit", "the control process exited: why, and the runs cleared"
    CONTROL_RESTART = "control_restart", "a new control process started (latched)"
    MODEL_CREATED = "model_created", "a commissioning run identified a new rig-model version"
    MODEL_REFUSED = "model_refused", "a commissioning run measured nothing usable"
    MODEL_ACTIVATED = "model_activated", "an operator activated a rig-model version"
    SIM_RECOVER = "sim_recover", ("POST /api/sim/recover: `data` has who, the faults cleared, "
                                  "the latch and whether it was released")


RUN_TRANSITIONS: dict[RunStatus, frozenset[RunStatus]] = {
    # A queued run starts, is cancelled or cleared (recorded as aborted), or is refused by
    # the control process (failed).
    RunStatus.QUEUED: frozenset({RunStatus.RUNNING, RunStatus.ABORTED, RunStatus.FAILED}),
    # A running run ends one way or another; interrupted is set at start-up for a run the
    # server was executing when it stopped.
    RunStatus.RUNNING: frozenset({RunStatus.COMPLETED, RunStatus.ABORTED, RunStatus.FAILED,
                                  RunStatus.INTERRUPTED}),
    # Terminal states go nowhere.
    RunStatus.COMPLETED: frozenset(),
    RunStatus.ABORTED: frozenset(),
    RunStatus.FAILED: frozenset(),
    RunStatus.INTERRUPTED: frozenset(),
}

TERMINAL_STATUSES: frozenset[RunStatus] = frozenset(
    s for s, after in RUN_TRANSITIONS.items() if not after)

assert set(RUN_TRANSITIONS) == set(RunStatus)


def transition_allowed(current: RunStatus | str, new: RunStatus | str) -> bool:
    """True when RUN_TRANSITIONS lets a run go from `current` to `new`."""
    try:
        return RunStatus(new) in RUN_TRANSITIONS[RunStatus(current)]
    except ValueError:
        return False
