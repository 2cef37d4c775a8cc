"""The contact steps: touchdown (makes the contact), lift_off and the safe stop that ends
every run (break it), tare (zeroes the load cell with the specimen lifted): their schemas,
rules, estimates and families, and the safe stop's type and label. Their state machines are
`contact_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import RunPlan, SequenceState, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    MIN_FORCE_N,
    StepModel,
    check_force,
    context_rig,
    rig_limit,
)
from tribo.controller.strict import fmt

__all__ = ["LIFT_OFF", "LIFT_OFF_SPEED_RPM", "SAFE_STOP", "SAFE_STOP_LABEL", "TARE",
           "TOUCHDOWN", "LiftOffStep", "TareStep", "TouchdownStep"]


LIFT_OFF_SPEED_RPM = 330.0
"""Vertical motor speed of lift_off (paper: the touchdown lowering speed, reversed)."""

TOUCHDOWN_SETTLE_S = 0.5
"""A touchdown's estimate: the time its force takes to settle after contact, s."""

LIFT_OFF_EXTRA_S = 0.2
"""A lift_off's estimate: the time it waits at the top, s."""

SAFE_STOP = "safe_stop"
"""The step type of the safe stop that ends every run (the index after the last step)."""

SAFE_STOP_LABEL = "safe stop"
"""The safe stop as people read it (the one label of it: engine, report, dashboard)."""


class TouchdownStep(StepModel):
    """Lower the specimen onto the disk at constant speed, detect contact, then regulate
    the normal force to `force_n`."""

    type: Literal["touchdown"] = Field("touchdown", description="step type tag")
    force_n: float = Field(
        ..., ge=MIN_FORCE_N, description="normal force to regulate after contact, N (at "
        "least 1 N, at most the load-cell normal range)"
    )
    lowering_speed_rpm: float = Field(
        330.0, ge=1, description="vertical motor speed while lowering, rpm (paper: 330; at "
        "least 1, at most the vertical motor's rated speed)"
    )
    speed_reversal: bool = Field(
        True, description="briefly reverse the vertical speed after contact (2 T_e_omega) to "
        "cut the force overshoot (paper, Fig. 12)"
    )
    timeout_s: float = Field(
        30.0, gt=0, le=MAX_STEP_DURATION_S, description="fail the run when no contact is "
        "detected within this time, s"
    )

    @field_validator("force_n")
    @classmethod
    def _force_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_force(value, info)

    @field_validator("lowering_speed_rpm")
    @classmethod
    def _speed_in_range(cls, value: float, info: ValidationInfo) -> float:
        limit = context_rig(info).vertical.rated_speed_rpm
        if value > limit:
            raise rig_limit(
                f"{fmt(value)} rpm exceeds the vertical motor's rated speed {fmt(limit)} rpm",
                limit=limit,
            )
        return value


def _touchdown_check(step: TouchdownStep, i: int, seq: SequenceState) -> None:
    if seq.in_contact:
        seq.refuse(("steps", i), "sequence",
                   f"touchdown while the specimen is already in contact (touchdown at "
                   f"steps.{seq.contact_at}); add a lift_off step before it")
    else:
        seq.in_contact, seq.contact_at = True, i


def _touchdown_plan(step: TouchdownStep, plan: RunPlan) -> None:
    """The gap (initial_gap_mm, or lift_height_mm after a lift_off) at the lowering speed,
    and the settling."""
    vertical = plan.rig.vertical
    gap = vertical.lift_height_mm if plan.lifted_off else vertical.initial_gap_mm
    plan.add(gap / plan.carrier_speed_mm_s(step.lowering_speed_rpm) + TOUCHDOWN_SETTLE_S)


class LiftOffStep(StepModel):
    """Lift the specimen off the disk to the rig's lift height."""

    type: Literal["lift_off"] = Field("lift_off", description="step type tag")


def _lift_off_check(step: LiftOffStep, i: int, seq: SequenceState) -> None:
    if seq.in_contact:
        seq.in_contact, seq.lifted_at = False, i


def _lift_off_plan(step: LiftOffStep, plan: RunPlan) -> None:
    """lift_height_mm at LIFT_OFF_SPEED_RPM (or the vertical motor's rated speed, if
    lower), and the wait at the top."""
    vertical = plan.rig.vertical
    lift_rpm = min(LIFT_OFF_SPEED_RPM, vertical.rated_speed_rpm)
    plan.add(vertical.lift_height_mm / plan.carrier_speed_mm_s(lift_rpm))
    plan.add(LIFT_OFF_EXTRA_S)
    plan.lifted_off = True


class TareStep(StepModel):
    """Tare the load cell: with the specimen lifted, average both channels for duration_s;
    the run then removes these zero offsets from every reading."""

    type: Literal["tare"] = Field("tare", description="step type tag")
    duration_s: float = Field(
        0.5, gt=0, le=60, description="averaging time, s (default 0.5: 250 samples, the "
        "mean's noise about 0.02 N at the load cell's 0.3 N; at most 60)")


def _tare_plan(step: TareStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


TOUCHDOWN = StepFamily(TouchdownStep, "contact_run:Touchdown", "touchdown",
                       _touchdown_plan, StepTraits(sets_force=True),
                       peak_force_field="force_n", check=_touchdown_check)
LIFT_OFF = StepFamily(LiftOffStep, "contact_run:Lift", "lift_off", _lift_off_plan,
                      check=_lift_off_check)
TARE = StepFamily(TareStep, "contact_run:Tare", "tare", _tare_plan,
                  StepTraits(needs_lifted=True))
