"""The force step: the normal force reference stepped or ramped to `force_n`. Its schema,
estimate and family; its state machine is `force_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    MIN_FORCE_N,
    StepModel,
    check_force,
    check_ramp,
)

__all__ = ["FORCE", "ForceStep"]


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


def _plan(step: ForceStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


FORCE = StepFamily(ForceStep, "force_run:ForceChange", "force", _plan,
                   StepTraits(needs_contact=True, sets_force=True), peak_force_field="force_n")
