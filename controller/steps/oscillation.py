"""The oscillation step: the disk reciprocates through zero speed, its track moved as
amplitude_mm sin(2 pi f t), under the force held (a reciprocating friction test). Its schema
(the peak speed within the rig's, a reversal the disk drive can make), estimate and family;
its state machine and figures are `oscillation_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import (
    RunPlan,
    SequenceState,
    StepFamily,
    StepTraits,
    reversal_refusal,
)
from tribo.controller.steps.schema import (
    StepModel,
    check_disk_rpm,
    check_periodic_duration,
    context_rig,
)
from tribo.controller.strict import fmt
from tribo.controller.units import M_PER_MM, RAD_S_TO_RPM, TWO_PI

__all__ = ["OSCILLATION", "OscillationStep", "peak_disk_rad_s"]

def peak_disk_rad_s(amplitude_mm: float, frequency_hz: float, radius_m: float) -> float:
    """The disk's peak speed on a stroke of amplitude_mm at the track radius, rad/s."""
    return amplitude_mm * M_PER_MM * TWO_PI * frequency_hz / radius_m


class OscillationStep(StepModel):
    """The disk track moved as amplitude_mm sin(2 pi f t) for `cycles`: the disk speed
    reference is its derivative, through zero twice a cycle; the disk is left at rest. The
    friction in each direction at mid-stroke and the energy each cycle dissipates are its
    figures. Needs the specimen in contact."""

    type: Literal["oscillation"] = Field("oscillation", description="step type tag")
    amplitude_mm: float = Field(
        ..., gt=0, le=1000, description="stroke amplitude at the wear track, mm (the track "
        "moves from -amplitude_mm to +amplitude_mm)")
    frequency_hz: float = Field(
        ..., ge=0.01, le=20, description="oscillation frequency, Hz (0.01 to 20; a reversal "
        "the disk drive cannot make in time is refused)")
    cycles: float = Field(
        ..., ge=1, le=100000, description="number of cycles (the step lasts cycles / "
        "frequency_hz, at most one day)")

    @field_validator("frequency_hz")
    @classmethod
    def _peak_speed_in_range(cls, value: float, info: ValidationInfo) -> float:
        amplitude = info.data.get("amplitude_mm")
        if amplitude is not None:
            radius = context_rig(info).disk.track_radius_m
            check_disk_rpm(peak_disk_rad_s(amplitude, value, radius) * RAD_S_TO_RPM, info,
                           what="the peak disk speed ")
        return value

    @field_validator("cycles")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_periodic_duration(value, info, "cycles")


def _check(step: OscillationStep, i: int, seq: SequenceState) -> None:
    peak_rad_s = peak_disk_rad_s(step.amplitude_mm, step.frequency_hz,
                                 seq.model.disk.track_radius_m)
    refusal = reversal_refusal(seq, peak_rad_s, step.frequency_hz,
                               f"{fmt(step.amplitude_mm)} mm at {fmt(step.frequency_hz)} Hz")
    if refusal is not None:
        seq.refuse(("steps", i, "frequency_hz"), "reversal_too_fast", refusal)


def _plan(step: OscillationStep, plan: RunPlan) -> None:
    plan.add(step.cycles / step.frequency_hz)


OSCILLATION = StepFamily(OscillationStep, "oscillation_run:Oscillation", "oscillation", _plan,
                         StepTraits(needs_contact=True, turns_disk=True), check=_check)
