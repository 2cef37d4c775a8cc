"""What the server asks of the control process: small frozen dataclasses, pickled over a
`multiprocessing.Pipe`, handled in the order sent, between two periods.

A command with a `request_id` is answered by exactly one `Reply` or `Refused` carrying the
same id, so a caller can wait for the control process's own verdict.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StartRun:
    """Run `recipe` (a recipe dict) on `rig` (a rig dict) with noise `seed`; `profile` is a
    stored disk profile (`DiskProfile.as_dict()`) or None; `model` the measured parameters
    (model.json) that tune it, None for the rig's nominal model. Answered by `RunStarted`
    or by `Refused` (busy: another run is active; latched: the emergency stop is latched;
    invalid: the recipe, rig, profile or model was refused)."""

    run_id: int
    recipe: dict
    rig: dict
    seed: int
    profile: dict | None = None
    model: dict | None = None


@dataclass(frozen=True)
class Abort:
    """Abort the active run (run_id None: whichever is active) into the safe stop."""

    run_id: int | None
    reason: str = "aborted by the operator"


@dataclass(frozen=True)
class EmergencyStop:
    """Abort the active run at once (status aborted, reason "emergency stop") and latch:
    no run starts until `ResetLatch` succeeds. Answered by `StopReceived(sequence)`: when
    the loop took it (`sequence` numbers the console's stops; 0: not numbered)."""

    sequence: int = 0


@dataclass(frozen=True)
class ResetLatch:
    """Release the emergency-stop latch; refused until the run's safe stop is over, the
    specimen is lifted and the disk stopped. Answered by `Reply` or `Refused`."""

    request_id: int


@dataclass(frozen=True)
class SetRig:
    """Replace the idle rig (refused while a run is active). Answered by `Reply` or
    `Refused`."""

    rig: dict
    request_id: int


@dataclass(frozen=True)
class SimFaults:
    """Simulation only: clear the simulated rig's faults if `clear`, then add `add` (fault
    dicts, `controller.faults.Fault`): the active run's rig's (`at_s` its run time, a time
    already past begins at the next period), or with no run active the next run's (`at_s`
    from its start). Answered by `Reply` whose `data` is `{"t_s": the run time (0 while
    idle), "faults": [each fault with its "state"]}`, or `Refused` (invalid: the rig I/O is
    not an in-process simulation, or a fault is refused; busy: more than MAX_FAULTS)."""

    request_id: int
    add: tuple[dict, ...] = ()
    clear: bool = False


@dataclass(frozen=True)
class RecoverSim:
    """Simulation only, while no run is active: end every fault of the simulated rig (the
    idle rig's and the next run's) and replace the idle rig by a new simulated rig of the
    same rig file (specimen lifted, disk at rest), so that a latch the old one held
    unresettable can be reset. The latch itself is left to `ResetLatch`. Answered by
    `Reply` whose `data` is `{"faults_cleared": the faults that were pending or active,
    "unsafe": why the new rig is not safe (None: it is)}`, or `Refused` (invalid: the rig
    I/O is a bridge; busy: a run is active)."""

    request_id: int


@dataclass(frozen=True)
class Heartbeat:
    """The server is alive (any command counts as one)."""


@dataclass(frozen=True)
class Shutdown:
    """Bring the rig to its safe state and exit."""


Command = (StartRun | Abort | EmergencyStop | ResetLatch | SetRig | SimFaults | RecoverSim
           | Heartbeat | Shutdown)
COMMANDS = (StartRun, Abort, EmergencyStop, ResetLatch, SetRig, SimFaults, RecoverSim, Heartbeat,
            Shutdown)
