"""The record_profile step: the disk's surface profile recorded at low speed under force
control, for the disk-unevenness feedforward. Its schema, estimate and family; its state
machine is `record_profile_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import StepModel, check_disk_rpm, check_implied_duration
from tribo.controller.strict import fmt
from tribo.controller.units import S_PER_MIN

__all__ = ["RECORD_PROFILE", "RecordProfileStep"]


RECORD_PROFILE_EXTRA_S = 1.0
"""A profile recording's estimate: the disk's spin-up and the force loop's transient
before it records, s."""


class RecordProfileStep(StepModel):
    """Turn the disk slowly under force control and record its surface profile (used by
    the disk-unevenness feedforward). Needs the specimen in contact."""

    type: Literal["record_profile"] = Field("record_profile", description="step type tag")
    rpm: float = Field(1.6, ge=0.01, description="disk speed while recording, rpm (paper: "
                       "1.6; at least 0.01)")
    revolutions: float = Field(
        1.0, ge=1, le=100, description="disk revolutions to record, 1 to 100 (the profile is "
        "their mean over one turn)"
    )

    @field_validator("rpm")
    @classmethod
    def _rpm_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_disk_rpm(value, info)

    @field_validator("revolutions")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        rpm = info.data.get("rpm")
        if rpm is not None:
            check_implied_duration(value * S_PER_MIN / rpm, f"{fmt(value)} revolutions at "
                                    f"{fmt(rpm)} rpm")
        return value


def _plan(step: RecordProfileStep, plan: RunPlan) -> None:
    plan.add(step.revolutions * S_PER_MIN / step.rpm + RECORD_PROFILE_EXTRA_S)


RECORD_PROFILE = StepFamily(RecordProfileStep, "record_profile_run:RecordProfile",
                            "record_profile", _plan,
                            StepTraits(needs_contact=True, records_profile=True))
