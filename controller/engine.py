"""The engine: one `step()` advances the rig and its control system by exactly one period.

read the rig -> interlocks -> sequencer (current step) -> controllers -> write the torques,
all through the rig I/O seam (`controller.rig_io`): the engine is handed a `RigIO` and
never knows what is behind it. It knows no clock but the sample counter, so the same
engine runs paced in the control process and as fast as the CPU allows in tests and
headless runs. On the simulated rig the noise is seeded: the same rig, recipe and seed
give the same samples, bit for bit.

Every period of a run the interlocks (`controller.interlocks`) judge the readings; a trip
ends the run failed with the interlock's name and values, and the safe stop goes by the
path that still works: a drive whose axis can no longer be trusted is switched off, a load
cell that failed is not used to see the specimen lifted. The trip stays in `trip` for the
control process to latch. A fault the rig I/O reports (a drive's, a lost link) trips
`rig_io` at once: both drives disabled, the torques held at zero, no safe stop (a rig that
no longer answers cannot be steered through one).
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

from tribo.controller.axes import DISK, LOAD_CELL, VERTICAL, VERTICAL_ENCODER
from tribo.controller.config import ControllerConfig
from tribo.controller.disk_control import DiskSpeedController
from tribo.controller.feedforward import DiskProfile
from tribo.controller.interlock_monitor import Monitor
from tribo.controller.interlocks import Trip, rig_io_trip
from tribo.controller.lifecycle import EngineState, EventKind, RunStatus
from tribo.controller.model import RigModel
from tribo.controller.recipe import Recipe
from tribo.controller.rig_io import Measurement, RigIO
from tribo.controller.run_summary import EventRecord, Figure, RunSummary, StepResult
from tribo.controller.steps.base import Step, StepContext, StepFailed
from tribo.controller.steps.contact import SAFE_STOP
from tribo.controller.steps.contact_run import SafeStop
from tribo.controller.steps.registry import build_step, step_label
from tribo.controller.trace import MIN_FORCE_FOR_MU_N, TRACE_COLUMNS, check_row_layout
from tribo.controller.tuning import Tuning, tune
from tribo.controller.units import MM_PER_M, RAD_S_TO_RPM, RAD_TO_DEG
from tribo.controller.vertical_control import VerticalController

__all__ = ["Engine", "Event", "StepRecord", "TRACE_COLUMNS"]

IDLE_STEP = -1
"""The step column of rows written while no run is active."""

SAFE_DISK_SPEED_RPM = 0.1
"""Below this measured disk speed the disk counts as stopped (the safe state)."""

ROW_LAYOUT = check_row_layout((
    "t_s", "step", "normal_force_n", "normal_force_ref_n", "tangential_force_n",
    "friction_coefficient", "disk_speed_rpm", "disk_speed_ref_rpm", "disk_angle_deg",
    "vertical_speed_rpm", "carrier_position_mm", "vertical_speed_ref_rpm",
    "vertical_torque_ref_nm", "disk_torque_ref_nm", "sliding_speed_m_s", "sliding_distance_m",
    "specimen_temp_c", "disk_temp_c", "load_cell_temp_c",
), "controller/engine.py, Engine.step")
"""What `Engine.step` returns, value by value: checked against the trace's COLUMNS when this
module is imported, so that a column added to, removed from or moved in COLUMNS stops the
engine from loading until its row follows (the row itself is a plain tuple: it is built
every period)."""

_IDLE = EngineState.IDLE  # an enum member's lookup costs more than the rest of a check
_RUNNING = EngineState.RUNNING


@dataclass
class Event:
    t_s: float
    kind: EventKind
    step: int
    message: str
    data: dict = field(default_factory=dict)

    def as_dict(self) -> EventRecord:
        out: EventRecord = {"t_s": self.t_s, "kind": self.kind, "step": self.step,
                            "message": self.message}
        if self.data:
            out["data"] = self.data
        return out


@dataclass
class StepRecord:
    index: int
    type: str
    start_s: float
    end_s: float | None = None
    figures: dict[str, Figure] = field(default_factory=dict)
    error: str | None = None
    plot: dict[str, Any] = field(default_factory=dict)
    """The step's plot series (identification steps: curves and fits; disk_speed and
    wear_test: mu_vs_distance), JSON-ready."""

    def as_dict(self) -> StepResult:
        d: StepResult = {"index": self.index, "type": self.type, "start_s": self.start_s,
                         "end_s": self.end_s, "figures": self.figures}
        if self.error:
            d["error"] = self.error
        if self.plot:
            d["plot"] = self.plot
        return d


class Engine:
    """Runs one recipe at a time on the rig behind `io`, as the rig model `model` describes
    it (its facts and measured parameters: what tunes the controllers, and the load cell's
    zero offsets, removed from every reading)."""

    def __init__(self, io: RigIO, model: RigModel, profile: DiskProfile | None = None,
                 analysis: Executor | None = None) -> None:
        """`analysis`: where the steps' end-of-step analyses run (None: at once, inside the
        period; a real-time loop hands a worker thread's executor)."""
        self.io = io
        self.analysis = analysis
        self.rig = model
        self.period_s = model.sampling.period_s
        self.profile = profile
        self.k = 0  # samples since the run started
        self.state = EngineState.IDLE
        self.status: RunStatus | None = None  # how the last run ended: completed, aborted, failed
        self.reason: str | None = None
        self.io_fault: str | None = None  # what tripped the engine; its drives stay off
        self.trip: Trip | None = None  # the interlock that tripped the run (or the idle rig)
        self.untrusted: frozenset[str] = frozenset()  # what the trips left untrusted
        self._vertical_off = False  # a drive an interlock switched off: no torque
        self._disk_off = False
        self.events: list[Event] = []
        self.records: list[StepRecord] = []
        self._steps: list[Step] = []
        self._index = -1
        self._spindle_ratio = model.spindle_ratio_rad_per_m
        self._track_radius_m = model.disk.track_radius_m
        self.sliding_distance_m = 0.0  # since the run started, from the disk encoder
        self._offsets = (model.load_cell.normal_offset_n, model.load_cell.tangential_offset_n)
        self.meas = self._read()  # what the rig reads before the first period
        self._disk_angle_rad = self.meas.disk_angle_rad  # the last, for the distance
        self._configure(ControllerConfig())
        self._watch(self.ctx.ctrl.contact_threshold_n)

    # --- set-up -------------------------------------------------------------------------
    def _configure(self, ctrl: ControllerConfig) -> None:
        # a run starts from the model's load-cell offsets; a tare step may replace them
        lc = self.rig.load_cell
        self._offsets = (lc.normal_offset_n, lc.tangential_offset_n)
        self.tuning: Tuning = tune(self.rig, ctrl)
        self.vertical = VerticalController(self.rig, ctrl, self.tuning)
        self.disk = DiskSpeedController(self.rig, ctrl, self.tuning)
        self.ctx = StepContext(self.rig, ctrl, self.tuning, self.vertical, self.disk,
                               self.profile, self._emit)
        self.ctx.meas = self.meas
        self.ctx.on_tare = self._set_offsets
        self.ctx.analysis = self.analysis

    def _watch(self, contact_threshold_n: float, max_normal_force_n: float | None = None
               ) -> None:
        """The interlocks of the run to come, on the loops just configured."""
        self.monitor = Monitor(self.rig, contact_threshold_n, max_normal_force_n)
        self.ctx.normal_force_limit_n = self.monitor.normal_limit_n
        self.monitor.watch(self.vertical, self.disk, self.ctx)
        self.monitor.set_offsets(*self._offsets)

    def _set_offsets(self, normal_n: float, tangential_n: float) -> None:
        """A tare step measured the load cell's zero: removed from the next reading on."""
        self._offsets = (normal_n, tangential_n)
        self.monitor.set_offsets(normal_n, tangential_n)

    def start(self, recipe: Recipe) -> None:
        """Begin a run. The recipe was validated against this rig before it got here."""
        if self.state is not EngineState.IDLE:
            raise RuntimeError(f"a run is {self.state}; the engine takes one at a time")
        previous = self.ctx
        self._configure(recipe.controller)
        self.ctx.in_contact = previous.in_contact
        self.ctx.contact_angle_rad = previous.contact_angle_rad
        self.k = 0
        self.sliding_distance_m = 0.0
        self.events = []
        self.records = []
        self.status = None
        self.reason = None
        if self.io_fault is None:  # a drive an interlock switched off: on again for this run
            if self._vertical_off or self._disk_off:
                self.io.enable()
            self._vertical_off = self._disk_off = False
            self.trip = None
            self.untrusted = frozenset()
        self._steps = [build_step(s) for s in recipe.steps] + [SafeStop()]
        self._watch(recipe.controller.contact_threshold_n, recipe.max_normal_force_n)
        self.state = EngineState.RUNNING
        self._index = -1
        self._emit(EventKind.RUN_STARTED, f"run '{recipe.name}' started")
        self._advance()

    def abort(self, reason: str = "aborted by the operator",
              status: RunStatus = RunStatus.ABORTED) -> None:
        """Jump to the safe stop; the data so far is kept. Idempotent while stopping."""
        if self.state is not EngineState.RUNNING:
            return
        failed = status is RunStatus.FAILED
        self._end_step(error=reason if failed else None)
        self.status = status
        self.reason = reason
        self._emit(EventKind.RUN_FAILED if failed else EventKind.RUN_ABORTED, reason)
        self._index = len(self._steps) - 2
        self._advance()

    # --- sequencing ---------------------------------------------------------------------
    def _emit(self, kind: EventKind, message: str, /, **data) -> None:
        self.events.append(Event(self.k * self.period_s, kind, self._index, message, data))

    @property
    def step_index(self) -> int:
        return self._index

    @property
    def current_step(self) -> Step | None:
        if self.state is EngineState.IDLE or not 0 <= self._index < len(self._steps):
            return None
        return self._steps[self._index]

    def unsafe_reason(self) -> str | None:
        """Why the rig is not in its safe state, from what was measured (None: it is safe:
        no run executing, the specimen lifted off the disk, the disk stopped)."""
        if self.state is EngineState.RUNNING:
            return "the run is still executing its steps"
        if self.state is EngineState.STOPPING:
            return (f"the run's {step_label(SAFE_STOP)} is still lifting the specimen and "
                    "stopping the disk")
        faults = self.io.faults()
        if faults:  # the readings may be stale: nothing can be said of the rig
            return "the rig I/O reports: " + "; ".join(faults)
        if LOAD_CELL in self.untrusted and not self._steps[-1].lifted_by_position:
            return ("the load cell failed and the specimen was not lifted by the carrier's "
                    "position: it may still be pressed (check it, and the load cell, by hand)")
        m = self.meas
        # both disk encoders must read it stopped: one of them may be the one that failed
        rpm = max(abs(m.disk_speed_rad_s), abs(m.disk_motor_speed_rad_s / self.rig.disk.belt_ratio)
                  ) * RAD_S_TO_RPM
        # written as "not below": a reading that is not a number is never safe
        if not rpm < SAFE_DISK_SPEED_RPM:
            return f"the disk still turns at {rpm:.2f} rpm"
        if not m.normal_force_n < self.ctx.ctrl.contact_threshold_n:
            return (f"the specimen is not lifted: the load cell reads {m.normal_force_n:.1f} N "
                    f"(at least the contact threshold {self.ctx.ctrl.contact_threshold_n:g} N)")
        return None

    def _end_step(self, error: str | None = None) -> None:
        step = self._steps[self._index]
        step.finish(self.ctx)
        rec = self.records[-1]
        rec.end_s = self.k * self.period_s
        rec.figures = step.figures
        rec.plot = step.plot
        rec.error = error
        self._emit(EventKind.STEP_ENDED, f"{self._step_name()} ended")

    def _step_name(self) -> str:
        """The current step as people count it, from 1, with its type (the events' `step`
        keeps the zero-based index)."""
        if self._index == len(self._steps) - 1:
            return f"the {step_label(SAFE_STOP)}"
        return f"step {self._index + 1} ({step_label(self._steps[self._index].kind)})"

    def _advance(self) -> None:
        """Start the next step (or the safe stop after the last one)."""
        self._index += 1
        if self._index == len(self._steps) - 1 and self.state is EngineState.RUNNING:
            self.state = EngineState.STOPPING
        step = self._steps[self._index]
        # contact lost counts once the touchdown is over (it may bounce while it settles)
        self.monitor.pressing = step.kind != "touchdown"
        self.records.append(StepRecord(self._index, step.kind, self.k * self.period_s))
        self._emit(EventKind.STEP_STARTED, f"{self._step_name()} started")
        try:
            step.start(self.ctx)
        except StepFailed as exc:
            self._fail(str(exc))

    def _fail(self, reason: str) -> None:
        if self.state is EngineState.RUNNING:
            self.abort(reason, status=RunStatus.FAILED)
        else:  # the safe stop itself failed: both drives off (what did not finish cannot be
            # trusted to), and give up; a trip's reason stays the run's
            self.records[-1].error = reason
            self.status = RunStatus.FAILED
            self.reason = reason if self.reason is None else f"{self.reason}; then {reason}"
            self.vertical.set_speed_mode(0.0)
            self.disk.set_speed_ref(0.0)
            self.io.disable()
            self._vertical_off = self._disk_off = True
            self._finish_run()

    def _finish_run(self) -> None:
        if VERTICAL_ENCODER in self.untrusted and not self._vertical_off:  # lifted by force
            self.io.disable(vertical=True, disk=self._disk_off)
            self._vertical_off = True
        if self.status is None:
            self.status = RunStatus.COMPLETED
        self.state = EngineState.IDLE
        self._emit(EventKind.RUN_ENDED, f"run {self.status}", status=self.status)

    def _rig_fault(self) -> None:
        """The rig I/O reports faults: disable the drives and end the active run failed,
        without a safe stop (the fault may be that the rig no longer answers). Once."""
        if self.io_fault is not None:
            return
        trip = rig_io_trip(self.io.faults())
        self.io_fault = trip.message
        self.io.disable()
        self._vertical_off = self._disk_off = True
        self.untrusted = self.monitor.untrusted = self.untrusted | trip.untrusted
        if self.trip is None:
            self.trip = trip
        self._emit(EventKind.RIG_FAULT, trip.message)
        self._emit(EventKind.INTERLOCK, trip.reason, **trip.as_dict())
        if self.state is EngineState.IDLE:
            return
        reason = trip.reason
        self._end_step(error=reason)
        self.status = RunStatus.FAILED
        if self.reason is not None:  # it was already stopping: say after what
            reason = f"{reason} (while stopping after: {self.reason})"
        self.reason = reason
        self._emit(EventKind.RUN_FAILED, reason)
        self.vertical.set_speed_mode(0.0)
        self.disk.set_speed_ref(0.0)
        self._finish_run()

    def _tripped(self, trip: Trip) -> None:
        """An interlock tripped: the run fails into a safe stop that does without what the
        trip leaves untrusted; a trip that adds nothing untrusted to an earlier one (its
        condition lasting) changes nothing."""
        self.monitor.taken.add((trip.name, trip.untrusted))
        self._emit(EventKind.INTERLOCK, trip.reason, **trip.as_dict())
        if self.trip is not None and not trip.untrusted - self.untrusted:
            return  # recorded; the safe stop already does without what it names
        self.untrusted |= trip.untrusted
        self.monitor.untrusted = self.untrusted
        if self.trip is None:
            self.trip = trip
        untrusted = self.untrusted
        safe_stop = self._steps[-1]
        safe_stop.distrust(untrusted)
        # a vertical encoder alone: the safe stop lifts by the load cell, then it goes off
        vertical_off = VERTICAL in untrusted or (
            {VERTICAL_ENCODER, LOAD_CELL} <= untrusted and not safe_stop.by_force)
        disk_off = DISK in untrusted
        if (vertical_off and not self._vertical_off) or (disk_off and not self._disk_off):
            self.io.disable(vertical=vertical_off, disk=disk_off)
            self._vertical_off, self._disk_off = vertical_off, disk_off
        if self.state is _RUNNING:
            self.abort(trip.reason, status=RunStatus.FAILED)
        elif self.status is not RunStatus.FAILED:  # it tripped in the safe stop
            self.status = RunStatus.FAILED
            self.reason = (trip.reason if self.reason is None
                           else f"{trip.reason} (while stopping after: {self.reason})")
            self.records[-1].error = trip.reason
            self._emit(EventKind.RUN_FAILED, self.reason)
        else:  # in the safe stop of a run already failed: the trip joins the reason
            self.reason = f"{self.reason}; then {trip.reason}"
            self.records[-1].error = trip.reason

    # --- the period ---------------------------------------------------------------------
    def step(self) -> tuple:
        """Advance one period; returns the trace row (TRACE_COLUMNS) of this period.

        The row's step is the step whose references the controllers used this period: a
        step that ends hands over to the next one within the period, before the
        controllers run, so its last row already belongs to the next step.
        """
        m = self.meas = self._read()
        if self.io.faults():
            self._rig_fault()
        ctx = self.ctx
        ctx.meas = m
        # the distance slid: the disk encoder's increments at the track radius, either way
        angle = m.disk_angle_rad
        turned = abs(angle - self._disk_angle_rad)
        if turned < math.inf:  # not after a reading that was none (nan): it counts nothing
            self.sliding_distance_m += turned * self._track_radius_m
        self._disk_angle_rad = angle
        ctx.sliding_distance_m = self.sliding_distance_m
        t = self.k * self.period_s
        ctx.t_s = t
        index = IDLE_STEP
        if self.state is not _IDLE:
            self._sequence(m)
            index = self._index
        vertical = self.vertical
        torque_v = vertical.update(m)
        torque_d = self.disk.update(m)
        if self._vertical_off:  # a drive an interlock switched off makes no torque
            torque_v = 0.0
        if self._disk_off:
            torque_d = 0.0
        self.monitor.vertical_torque_nm = torque_v
        self.io.write(torque_v, torque_d)
        self.k += 1
        fn = m.normal_force_n
        return (  # ROW_LAYOUT, value by value
            t,
            index,
            fn,
            ctx.force_ref_n,
            m.tangential_force_n,
            m.tangential_force_n / fn if fn > MIN_FORCE_FOR_MU_N else math.nan,
            m.disk_speed_rad_s * RAD_S_TO_RPM,
            self.disk.speed_ref_rad_s * RAD_S_TO_RPM,
            (m.disk_angle_rad * RAD_TO_DEG) % 360.0,
            m.vertical_speed_rad_s * RAD_S_TO_RPM,
            m.vertical_angle_rad / self._spindle_ratio * MM_PER_M,
            vertical.applied_speed_ref_rad_s * RAD_S_TO_RPM,
            torque_v,
            torque_d,
            m.disk_speed_rad_s * self._track_radius_m,
            self.sliding_distance_m,
            m.specimen_temp_c,
            m.disk_temp_c,
            m.load_cell_temp_c,
        )

    def _read(self) -> Measurement:
        """The rig's readings, the load cell's zero offsets (the model's) removed."""
        m = self.io.read()
        if self._offsets != (0.0, 0.0):
            normal, tangential = self._offsets
            m.normal_force_n -= normal
            m.tangential_force_n -= tangential
        return m

    def _sequence(self, m: Measurement) -> None:
        """The period's interlocks and step update, and the hand-over of a step that is done."""
        # the raw readings (the offsets added back): a load cell saturates at its range,
        # whatever zero offset is removed afterwards
        off_n, off_t = self._offsets
        trip = self.monitor.check(m, m.normal_force_n + off_n, m.tangential_force_n + off_t)
        if trip is not None and self.io.answering:  # stale readings: nothing to judge
            self._tripped(trip)
        step = self._steps[self._index]
        try:
            done = step.update(self.ctx)
        except StepFailed as exc:
            self._fail(str(exc))
            done = False
        step.elapsed_s += self.period_s
        if done and self.state is not _IDLE:
            self._end_step()
            if self._index == len(self._steps) - 1:
                self._finish_run()
            else:
                self._advance()

    def summary(self) -> RunSummary:
        """The run's status, steps and figures (`controller.run_summary`), once the steps'
        analyses are done."""
        self.ctx.wait_analyses()
        out: RunSummary = {
            "status": self.status if self.state is EngineState.IDLE else self.state,
            "reason": self.reason,
            "duration_s": self.k * self.period_s,
            "samples": self.k,
            "tuning": self.tuning.as_dict(),
            "model_source": self.rig.source,
            "steps": [rec.as_dict() for rec in self.records],
            "events": [e.as_dict() for e in self.events],
        }
        if self.io_fault is not None:
            out["io_fault"] = self.io_fault
        if self.trip is not None:
            out["interlock"] = self.trip.as_dict()
        if self.ctx.stribeck:
            out["stribeck_fit"] = self.ctx.stribeck[-1].fit.as_dict()
        return out
