"""What every step is: the interface the engine calls, and the context it acts through.

Each step is a small state machine, advanced once per period by the engine: it sets the
references of the two loops through the `StepContext`, says when it is done, and keeps the
figures of its own part of the run (design notes, lesson 2). Figures come from measured
signals only, like the paper's plots.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, Future
from typing import Any

from tribo.controller.config import ControllerConfig
from tribo.controller.disk_control import DiskSpeedController
from tribo.controller.feedforward import DiskFeedforward, DiskProfile
from tribo.controller.model import RigModel
from tribo.controller.rig_io import Measurement
from tribo.controller.run_summary import Figure
from tribo.controller.steps.schema import normal_force_limit_n
from tribo.controller.stribeck import StribeckCurve
from tribo.controller.tuning import Tuning
from tribo.controller.units import RPM_TO_RAD_S as RPM
from tribo.controller.vertical_control import VerticalController

__all__ = ["Step", "StepContext", "StepFailed", "TimedStep", "require_lifted"]


class StepFailed(RuntimeError):
    """A step could not do what it was asked (no contact within its timeout, ...)."""


class StepContext:
    """What a step may read and command: the measurements, the two loops, the run's state."""

    def __init__(
        self,
        rig: RigModel,
        ctrl: ControllerConfig,
        tuning: Tuning,
        vertical: VerticalController,
        disk: DiskSpeedController,
        profile: DiskProfile | None,
        emit,
    ) -> None:
        self.rig = rig
        self.ctrl = ctrl
        self.tuning = tuning
        self.period_s = rig.sampling.period_s
        self.vertical = vertical
        self.disk = disk
        self.profile = profile
        self.emit = emit  # emit(kind: EventKind, message, **data)
        self.meas = Measurement()
        self.t_s = 0.0
        self.sliding_distance_m = 0.0  # since the run started (the engine's, each period)
        self.in_contact = False
        self.force_ref_n = 0.0
        # the run's normal force interlock limit (the rig's, or the recipe's lower one: the
        # interlock monitor's), which no reference a step makes up may pass
        self.normal_force_limit_n = normal_force_limit_n(rig)
        self.contact_angle_rad: float | None = None
        self.spindle_ratio_rad_per_m = rig.spindle_ratio_rad_per_m
        self.stribeck: list[StribeckCurve] = []
        # the load cell's zero offsets the engine removes, and how a tare changes them
        self.load_cell_offsets_n = (rig.load_cell.normal_offset_n,
                                    rig.load_cell.tangential_offset_n)
        self.on_tare: Callable[[float, float], None] | None = None
        # where a step's end-of-step analysis runs: None, at once (headless runs, tests); an
        # executor (the real-time loop's worker thread), so that no control period waits
        # for it; `wait_analyses` collects what is pending before a run's results are read
        self.analysis: Executor | None = None
        self._pending: list[Future[None]] = []
        if ctrl.feedforward and profile is not None:
            self.attach_feedforward(profile)

    def run_later(self, job: Callable[[], None]) -> None:
        """Run an analysis that only writes figures and curves, on `analysis` if set."""
        if self.analysis is None:
            job()
        else:
            self._pending.append(self.analysis.submit(job))

    def wait_analyses(self) -> None:
        """Until every analysis handed to `run_later` is done (its error raised here)."""
        pending, self._pending = self._pending, []
        for job in pending:
            job.result()

    def set_load_cell_offsets(self, normal_n: float, tangential_n: float) -> None:
        """A tare's result: the engine removes these offsets from the next reading on."""
        self.load_cell_offsets_n = (normal_n, tangential_n)
        if self.on_tare is not None:
            self.on_tare(normal_n, tangential_n)

    def attach_feedforward(self, profile: DiskProfile) -> None:
        self.vertical.feedforward = DiskFeedforward(profile, self.tuning.t_e_omega_s)

    def set_disk_rpm(self, rpm: float) -> None:
        self.disk.set_speed_ref(rpm * RPM)

    @property
    def disk_ref_rpm(self) -> float:
        return self.disk.speed_ref_rad_s / RPM

    @property
    def carrier_travel_m(self) -> float:
        return self.meas.vertical_angle_rad / self.spindle_ratio_rad_per_m


class Step:
    """Base: timing, and the interface the engine calls."""

    kind = "step"

    def __init__(self) -> None:
        self.elapsed_s = 0.0
        self.figures: dict[str, Figure] = {}
        self.plot: dict[str, Any] = {}  # plot series (JSON-ready), for the record

    def start(self, ctx: StepContext) -> None:
        """Called once, in the period the step begins."""

    def update(self, ctx: StepContext) -> bool:
        """Called every period after the measurement; True when the step is done."""
        raise NotImplementedError

    def finish(self, ctx: StepContext) -> None:
        """Called once when the step ends (done or aborted): complete the figures."""


class TimedStep(Step):
    """A step that lasts a fixed time."""

    duration_s = 0.0

    def done(self, ctx: StepContext) -> bool:
        return self.elapsed_s >= self.duration_s - 0.5 * ctx.period_s


def require_lifted(ctx: StepContext, kind: str) -> None:
    """A step that needs the specimen lifted fails at its start when it is not."""
    if ctx.in_contact or not ctx.meas.normal_force_n < ctx.ctrl.contact_threshold_n:
        raise StepFailed(f"{kind} needs the specimen lifted, and it is in contact")
