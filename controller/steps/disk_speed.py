"""The disk_speed step: the disk at a constant speed (after an optional ramp), with the
figures of its response, its steady part and the friction it slid with."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.base import StepContext, TimedStep
from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.figures import (
    RiseTimer,
    SlidingFigures,
    SpeedFigures,
    ramp_disk,
    steady_from_s,
)
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    StepModel,
    check_disk_rpm,
    check_ramp,
)
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["DISK_SPEED", "DiskSpeed", "DiskSpeedStep"]


class DiskSpeedStep(StepModel):
    """Run the disk at constant speed `rpm`, ramping linearly over `ramp_s`. Allowed with
    the specimen lifted (a no-load test)."""

    type: Literal["disk_speed"] = Field("disk_speed", description="step type tag")
    rpm: float = Field(
        ..., ge=0, description="disk speed reference, rpm (0 stops the disk; at most the "
        "rig's maximum disk speed)"
    )
    duration_s: float = Field(
        ..., gt=0, le=MAX_STEP_DURATION_S, description="step duration, s (at most one day)"
    )
    ramp_s: float = Field(
        0.0, ge=0, description="linear ramp from the previous speed reference, s (0: a step; "
        "at most duration_s)"
    )

    @field_validator("rpm")
    @classmethod
    def _rpm_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_disk_rpm(value, info)

    @field_validator("ramp_s")
    @classmethod
    def _ramp_in_duration(cls, value: float, info: ValidationInfo) -> float:
        return check_ramp(value, info)


class DiskSpeed(TimedStep):
    """Constant disk speed (after an optional ramp); the force loop keeps its reference."""

    kind = "disk_speed"

    def __init__(self, spec: DiskSpeedStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        # plain copies of what every period reads: a pydantic field costs four times more
        self._rpm = spec.rpm
        self._ramp_s = spec.ramp_s
        self._steady_from_s = 0.0
        self._from = 0.0
        self._rise: RiseTimer | None = None
        self._steady = SpeedFigures()
        self._sliding = SlidingFigures()

    def start(self, ctx: StepContext) -> None:
        self._from = ctx.disk_ref_rpm
        self._steady_from_s = steady_from_s(ctx, self._ramp_s)
        self._rise = RiseTimer(ctx.meas.disk_speed_rad_s / RPM, self._rpm)
        self._sliding.begin(ctx)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp_disk(ctx, self._from, self._rpm, self.elapsed_s, self._ramp_s)

    def update(self, ctx: StepContext) -> bool:
        self._rise.add(self.elapsed_s, ctx.meas.disk_speed_rad_s / RPM)
        steady = self.elapsed_s >= self._steady_from_s
        if steady:
            self._steady.add(ctx)
        self._sliding.add(ctx, steady)
        self._apply(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        rise = self._rise
        self.figures = {
            "disk_speed_ref_rpm": self.spec.rpm,
            "rise_time_90_s": rise.rise_time_s if rise else None,
            "overshoot_rpm": rise.overshoot() if rise else None,
            **self._steady.as_dict(),
            **self._sliding.as_dict(),
        }
        self.plot = self._sliding.plot()


def _plan(step: DiskSpeedStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


DISK_SPEED = StepFamily(DiskSpeedStep, DiskSpeed, "disk_speed", _plan,
                        StepTraits(holds_disk_speed=True, turns_disk=True))
