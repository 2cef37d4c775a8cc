"""The commands' work in the control loop, between two periods (`commands`: what each
asks; every one is answered or refused as it says).

The latch is the loop's: `EmergencyStop` aborts the active run and latches (and so does
an interlock trip, `run_driver`); while latched no run starts; `ResetLatch` releases it
only once the rig is in its safe state (the run's safe stop over, the specimen lifted, the
disk stopped), judged on readings measured over a period of the rig's session: a reset
with the link down first opens a new session (`rig_session`). A run, a rig change and the
simulated rig's recovery each open a session of their own; one that cannot be opened
refuses the command (invalid, with the reason).
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

from pydantic import ValidationError

from tribo.controller.engine import Engine
from tribo.controller.feedforward import DiskProfile
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import MeasuredParameters, RigModel
from tribo.controller.recipe import RecipeError, validate_recipe
from tribo.controller.sim.rig_file import RigConfig, RigConfigError, load_rig
from tribo.server.control.commands import (
    Abort,
    EmergencyStop,
    Heartbeat,
    RecoverSim,
    ResetLatch,
    SetRig,
    Shutdown,
    SimFaults,
    StartRun,
)
from tribo.server.control.framing import Outbox
from tribo.server.control.messages import (
    EMERGENCY_STOP,
    CommandRefused,
    RefusalCause,
    Reply,
    RunStarted,
    StopReceived,
    first_error,
)
from tribo.server.control.rig_session import RigSession
from tribo.server.control.ring import SampleRing
from tribo.server.control.run_driver import RunDriver
from tribo.server.values.json_ready import json_ready


class _ModelRefused(ValueError):
    """StartRun's measured parameters are not a valid model."""


def _model(rig: RigConfig, measured: dict | None) -> RigModel:
    """The rig model of `rig` with the measured parameters `measured` (None: nominal)."""
    if measured is None:
        return RigModel.build(rig)
    try:
        return RigModel.build(rig, MeasuredParameters.model_validate(measured))
    except ValidationError as exc:
        raise _ModelRefused(first_error(exc)) from None


class CommandHandler(RunDriver):
    """The run driver, commanded: `_handle(cmd)` does one command's work. `seed_base` seeds
    the idle rig a recovery restarts."""

    def __init__(self, ring: SampleRing, out: Outbox, session: RigSession,
                 factor: float | None, latch: str | None, seed_base: int) -> None:
        super().__init__(ring, out, session, factor, latch)
        self.seed_base = seed_base
        # one worker thread for the steps' analyses (a Stribeck fit takes ~20 ms, ten
        # periods): the loop hands them over and reads their results at the run's end
        self.analysis = ThreadPoolExecutor(max_workers=1, thread_name_prefix="analysis")
        self.exit_request: tuple[str, RunStatus] | None = None

    def _handle(self, cmd: object) -> None:
        if isinstance(cmd, Heartbeat):
            return
        if isinstance(cmd, StartRun):
            self._start_run(cmd)
        elif isinstance(cmd, Abort):
            self._abort(cmd)
        elif isinstance(cmd, EmergencyStop):
            received_s = time.monotonic()
            self.latch = EMERGENCY_STOP
            if self.run_id is not None:
                self.engine.abort(EMERGENCY_STOP)
                self._forward_events()
            self._send(StopReceived(cmd.sequence, received_s))
        elif isinstance(cmd, ResetLatch):
            self._reset_latch(cmd)
        elif isinstance(cmd, SetRig):
            self._set_rig(cmd)
        elif isinstance(cmd, SimFaults):
            self._sim_faults(cmd)
        elif isinstance(cmd, RecoverSim):
            self._recover_sim(cmd)
        elif isinstance(cmd, Shutdown):
            self.exit_request = ("control process shut down", RunStatus.ABORTED)
        else:
            self._refuse(cmd, RefusalCause.INVALID, f"unknown command {type(cmd).__name__}")

    def _abort(self, cmd: Abort) -> None:
        if self.run_id is None:
            self._refuse(cmd, RefusalCause.INVALID, "no active run to abort",
                         run_id=cmd.run_id)
        elif cmd.run_id is not None and cmd.run_id != self.run_id:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} is not the "
                         f"active run ({self.run_id})", run_id=cmd.run_id)
        else:
            self.engine.abort(cmd.reason or "aborted by the operator")
            self._forward_events()

    def _reset_latch(self, cmd: ResetLatch) -> None:
        """Release the latch once the rig is safe. Not latched here (the console latched
        while this process was being started): the same check, and nothing to release. A
        link that is down is first asked for a new session: the rig as it is now, its
        drives still off until a run."""
        session = self.session
        if self.run_id is None and session.link_down() and session.reconnect():
            self._idle_engine(self.engine.rig)  # the old engine's trip stays with it
            # a new session's first speeds are 0 by construction (no count difference
            # yet): the rig is judged on a reading measured over a period of the new
            # session (the first period sends its cycle, the second reads the reply)
            self._period()
            self._period()
            if session.backend.unmeasured is not None:
                self._refuse(cmd, RefusalCause.UNSAFE, "not reset: the bridge answered "
                             "the handshake but not the cycle after it: the rig's speeds "
                             "are not known")
                return
        unsafe = self.engine.unsafe_reason()
        if unsafe is not None:
            self._refuse(cmd, RefusalCause.UNSAFE, f"not reset: {unsafe}")
            return
        self.latch = None
        self._send(Reply("ResetLatch", cmd.request_id))

    def _recover_sim(self, cmd: RecoverSim) -> None:
        """Idle, on a backend that takes faults and restarts: every fault ended and the
        idle rig restarted on the same rig file (specimen lifted, disk at rest)."""
        try:
            self.session.check_recovery()
            if self.run_id is not None or self.engine.state is not EngineState.IDLE:
                raise CommandRefused(RefusalCause.BUSY, f"run {self.run_id} is "
                                     f"{self.engine.state}: abort it (or wait for its safe "
                                     "stop) before the recovery")
            cleared = self.session.recover(self.seed_base)
        except CommandRefused as exc:
            self._refuse(cmd, exc.cause, exc.message)
            return
        self._idle_engine(RigModel.build(self.session.rig))
        self._send(Reply("RecoverSim", cmd.request_id, json_ready(
            {"faults_cleared": cleared, "unsafe": self.engine.unsafe_reason()})))

    def _sim_faults(self, cmd: SimFaults) -> None:
        """The faults of the active run's rig, or (no run active) those the next run's rig
        starts with; refused on a backend that takes none."""
        try:
            data = self.session.change_faults(cmd.add, cmd.clear, self.run_id is not None)
        except CommandRefused as exc:
            self._refuse(cmd, exc.cause, exc.message)
            return
        self._send(Reply("SimFaults", cmd.request_id, json_ready(data)))

    def _set_rig(self, cmd: SetRig) -> None:
        if self.run_id is not None or self.engine.state is not EngineState.IDLE:
            self._refuse(cmd, RefusalCause.BUSY, f"the rig cannot change while run "
                         f"{self.run_id} is {self.engine.state}")
            return
        unsafe = self.engine.unsafe_reason()
        if unsafe is not None:  # a new engine would hide it: the rig must be safe first
            self._refuse(cmd, RefusalCause.UNSAFE, f"the rig cannot change: {unsafe}")
            return
        try:
            rig = load_rig(cmd.rig)
        except RigConfigError as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"rig refused: {exc}", errors=exc.errors)
            return
        error = self.session.open_idle(rig)
        if error is not None:
            self._refuse(cmd, RefusalCause.INVALID, f"rig refused: {error}")
            return
        self._idle_engine(RigModel.build(rig))
        self._send(Reply("SetRig", cmd.request_id))

    def _start_run(self, cmd: StartRun) -> None:
        if self.latch is not None:
            self._refuse(cmd, RefusalCause.LATCHED, f"run {cmd.run_id} not started: the "
                         f"{self.latch} is latched", run_id=cmd.run_id)
            return
        if self.run_id is not None or self.engine.state is not EngineState.IDLE:
            self._refuse(cmd, RefusalCause.BUSY, f"run {self.run_id} is {self.engine.state}; "
                         "one run at a time", run_id=cmd.run_id)
            return
        if isinstance(cmd.run_id, bool) or not isinstance(cmd.run_id, int) or cmd.run_id < 0:
            self._refuse(cmd, RefusalCause.INVALID, f"run_id must be an integer >= 0, got "
                         f"{cmd.run_id!r}", run_id=None)
            return
        try:
            rig = load_rig(cmd.rig)
            model = _model(rig, cmd.model)
            profile = DiskProfile.from_dict(cmd.profile) if cmd.profile else None
            recipe = validate_recipe(cmd.recipe, rig, profile_available=profile is not None,
                                     model=model)
        except _ModelRefused as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} refused: bad rig "
                         f"model: {exc}", run_id=cmd.run_id)
            return
        except (RecipeError, RigConfigError) as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} refused: {exc}",
                         run_id=cmd.run_id, errors=exc.errors)
            return
        except (KeyError, TypeError, ValueError) as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} refused: bad profile: "
                         f"{exc}", run_id=cmd.run_id)
            return
        error = self.session.open_run(rig, cmd.seed)
        if error is not None:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} not started: "
                         f"{error}", run_id=cmd.run_id)
            return
        engine = Engine(self.session.backend, model, profile=profile)
        engine.analysis = self.analysis  # a step's end-of-step analysis: off the period
        engine.start(recipe)
        self._begin_run(engine, cmd.run_id)
        self._send(RunStarted(cmd.run_id, json_ready(engine.tuning.as_dict())))
        self._forward_events()
