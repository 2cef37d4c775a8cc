"""The oscillation step: the disk reciprocates through zero speed, its track moved as
amplitude_mm sin(2 pi f t), under the force held (a reciprocating friction test). Its schema
(the peak speed within the rig's, a reversal the disk drive can make), estimate and family;
its state machine and figures are `oscillation_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import RunPlan, SequenceState, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    StepModel,
    check_disk_rpm,
    check_implied_duration,
    context_rig,
)
from tribo.controller.strict import fmt
from tribo.controller.units import M_PER_MM, RAD_S_TO_RPM, TWO_PI

__all__ = ["OSCILLATION", "OscillationStep", "REVERSAL_TORQUE_SHARE", "REVERSAL_MU"]

REVERSAL_TORQUE_SHARE = 0.5
"""The share of the disk motor's peak torque a reversal may need (chosen: half, so the speed
loop keeps as much again to follow its reference)."""
REVERSAL_MU = 1.0
"""The friction coefficient a reversal is judged against (chosen: 1, more than a dry pair
shows; the pair's own is what the test measures, so it cannot be assumed smaller)."""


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
            peak_rpm = amplitude * M_PER_MM * TWO_PI * value / radius * RAD_S_TO_RPM
            check_disk_rpm(peak_rpm, info, what="the peak disk speed ")
        return value

    @field_validator("cycles")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        frequency = info.data.get("frequency_hz")
        if frequency is not None:
            check_implied_duration(value / frequency, f"{fmt(value)} cycles at "
                                    f"{fmt(frequency)} Hz")
        return value


def reversal_torque_nm(step: OscillationStep, seq: SequenceState) -> float:
    """The disk motor torque the stroke's peak acceleration needs, with the drive's own
    friction and the pad's at REVERSAL_MU and the force held (the rig model's figures)."""
    disk = seq.model.disk
    radius, belt = disk.track_radius_m, disk.belt_ratio
    omega = TWO_PI * step.frequency_hz
    accel_motor = step.amplitude_mm * M_PER_MM * omega**2 / radius * belt  # rad/s^2
    pad_nm = REVERSAL_MU * seq.force_ref_n * radius / belt
    return disk.inertia_kgm2 * accel_motor + disk.coulomb_torque_nm + pad_nm


def _check(step: OscillationStep, i: int, seq: SequenceState) -> None:
    need = reversal_torque_nm(step, seq)
    allowed = REVERSAL_TORQUE_SHARE * seq.model.disk.peak_torque_nm
    if need > allowed:
        seq.refuse(("steps", i, "frequency_hz"), "reversal_too_fast",
                   f"a reversal the disk cannot make in time: {fmt(step.amplitude_mm)} mm at "
                   f"{fmt(step.frequency_hz)} Hz needs {need:.3g} N m of the disk motor (its "
                   f"inertia, its friction and the pad's at mu {fmt(REVERSAL_MU)} under "
                   f"{fmt(seq.force_ref_n)} N), more than {fmt(REVERSAL_TORQUE_SHARE * 100)} % "
                   f"of its peak torque, {allowed:.3g} N m; lower frequency_hz or amplitude_mm")


def _plan(step: OscillationStep, plan: RunPlan) -> None:
    plan.add(step.cycles / step.frequency_hz)


OSCILLATION = StepFamily(OscillationStep, "oscillation_run:Oscillation", "oscillation", _plan,
                         StepTraits(needs_contact=True, turns_disk=True), check=_check)
