"""The disk_speed step: the disk at a constant speed (after an optional ramp). Its schema,
estimate and family; its state machine (the figures of its response, its steady part and
the friction it slid with) is `disk_speed_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    StepModel,
    check_disk_rpm,
    check_ramp,
)

__all__ = ["DISK_SPEED", "DiskSpeedStep"]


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


def _plan(step: DiskSpeedStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


DISK_SPEED = StepFamily(DiskSpeedStep, "disk_speed_run:DiskSpeed", "disk_speed", _plan,
                        StepTraits(holds_disk_speed=True, turns_disk=True))
