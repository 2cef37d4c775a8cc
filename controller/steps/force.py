"""The force step: the normal force reference stepped or ramped to `force_n`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.figures import ForceStats, RiseTimer
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    MIN_FORCE_N,
    StepModel,
    check_force,
    check_ramp,
)

__all__ = ["FORCE", "ForceChange", "ForceStep"]


class ForceStep(StepModel):
    """Regulate the normal force to `force_n`, ramping linearly over `ramp_s` from the
    previous reference. Needs the specimen in contact."""

    type: Literal["force"] = Field("force", description="step type tag")
    force_n: float = Field(
        ..., ge=MIN_FORCE_N, description="normal force reference, N (at least 1 N, at most the "
        "load-cell normal range)"
    )
    duration_s: float = Field(
        ..., gt=0, le=MAX_STEP_DURATION_S, description="step duration, s (at most one day)"
    )
    ramp_s: float = Field(
        0.0, ge=0, description="linear ramp from the previous force reference, s (0: a step; "
        "at most duration_s)"
    )

    @field_validator("force_n")
    @classmethod
    def _force_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_force(value, info)

    @field_validator("ramp_s")
    @classmethod
    def _ramp_in_duration(cls, value: float, info: ValidationInfo) -> float:
        return check_ramp(value, info)


class ForceChange(TimedStep):
    """A force reference step (or ramp over ramp_s), figures of the response."""

    kind = "force"

    def __init__(self, spec: ForceStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._from = 0.0
        self._rise: RiseTimer | None = None
        self._tail = ForceStats()

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("force step with the specimen lifted")
        self._from = ctx.force_ref_n
        self._rise = RiseTimer(ctx.meas.normal_force_n, self.spec.force_n)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp = self.spec.ramp_s
        if ramp > 0.0 and self.elapsed_s < ramp:
            ref = self._from + (self.spec.force_n - self._from) * self.elapsed_s / ramp
        else:
            ref = self.spec.force_n
        ctx.force_ref_n = ref
        ctx.vertical.set_force_mode(ref)

    def update(self, ctx: StepContext) -> bool:
        f = ctx.meas.normal_force_n
        self._rise.add(self.elapsed_s, f)
        if self.elapsed_s >= 0.5 * self.duration_s:
            self._tail.add(f - self.spec.force_n)
        self._apply(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        rise = self._rise
        self.figures = {
            "force_from_n": self._from,
            "force_ref_n": self.spec.force_n,
            "rise_time_90_s": rise.rise_time_s if rise else None,
            "overshoot_n": rise.overshoot() if rise else None,
            "rms_deviation_n": self._tail.rms(),
        }


def _plan(step: ForceStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


FORCE = StepFamily(ForceStep, ForceChange, "force", _plan,
                   StepTraits(needs_contact=True, sets_force=True), peak_force_field="force_n")
