"""The harmonic_speed step: the disk speed swept harmonically; with `stribeck`, the friction
coefficient recorded against the sliding speed. Its schema (a Stribeck recording needs an
amplitude of STRIBECK_MIN_AMPLITUDE_RPM), rules, estimate and family; its state machine and
the Stribeck processing at its end are `harmonic_speed_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.steps.family import RunPlan, SequenceState, StepFamily, StepTraits
from tribo.controller.steps.schema import StepModel, check_disk_rpm, check_periodic_duration
from tribo.controller.strict import fmt

__all__ = ["HARMONIC_SPEED", "HarmonicSpeedStep"]


STRIBECK_MIN_AMPLITUDE_RPM = 2.0
"""The smallest amplitude_rpm a Stribeck recording is accepted with (chosen: a sweep of
4 rpm, five times the 0.76 rpm peak-to-peak speed ripple the reference disk reads at a
constant 50 rpm; a smaller one records the ripple, a curve of one speed)."""


class HarmonicSpeedStep(StepModel):
    """Disk speed mean_rpm + amplitude_rpm sin(2 pi f t) for a number of periods; with
    `stribeck` the friction coefficient is recorded against sliding speed (needs the
    specimen in contact)."""

    type: Literal["harmonic_speed"] = Field("harmonic_speed", description="step type tag")
    mean_rpm: float = Field(
        ..., gt=0, description="mean disk speed, rpm (mean + amplitude at most the rig's "
        "maximum disk speed)"
    )
    amplitude_rpm: float = Field(
        ..., ge=0, description="speed amplitude, rpm (at most mean_rpm: the disk never turns "
        "backwards)"
    )
    frequency_hz: float = Field(
        ..., ge=0.001, le=50, description="speed oscillation frequency, Hz (0.001 to 50)")
    periods: float = Field(
        ..., gt=0, le=10000, description="number of oscillation periods (the step lasts "
        "periods / frequency_hz, at most one day)"
    )
    stribeck: bool = Field(
        False, description="record a Stribeck curve (friction coefficient against sliding "
        "speed); needs the specimen in contact and amplitude_rpm at least "
        f"{STRIBECK_MIN_AMPLITUDE_RPM:g} rpm"
    )

    @field_validator("mean_rpm")
    @classmethod
    def _mean_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_disk_rpm(value, info)

    @field_validator("amplitude_rpm")
    @classmethod
    def _amplitude_in_range(cls, value: float, info: ValidationInfo) -> float:
        mean = info.data.get("mean_rpm")
        if mean is None:
            return value
        if mean - value < 0:
            raise PydanticCustomError(
                "negative_speed",
                f"amplitude {fmt(value)} rpm exceeds mean_rpm {fmt(mean)} rpm: the disk "
                "speed would go negative (mean_rpm - amplitude_rpm must be >= 0)",
                {"limit": mean},
            )
        check_disk_rpm(mean + value, info, what="mean_rpm + amplitude_rpm = ")
        return value

    @model_validator(mode="after")
    def _sweeps_a_curve(self) -> HarmonicSpeedStep:
        """A Stribeck recording needs a sweep larger than the disk's own speed ripple."""
        if self.stribeck and self.amplitude_rpm < STRIBECK_MIN_AMPLITUDE_RPM:
            error = PydanticCustomError(
                "stribeck_amplitude",
                f"amplitude_rpm {fmt(self.amplitude_rpm)} rpm is under the "
                f"{fmt(STRIBECK_MIN_AMPLITUDE_RPM)} rpm a Stribeck recording needs: a "
                "smaller sweep records the disk's own speed ripple, a curve of one speed",
                {"limit": STRIBECK_MIN_AMPLITUDE_RPM})
            raise ValidationError.from_exception_data(type(self).__name__, [
                InitErrorDetails(type=error, loc=("amplitude_rpm",),
                                 input=self.amplitude_rpm)])
        return self

    @field_validator("periods")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_periodic_duration(value, info)


def _check(step: HarmonicSpeedStep, i: int, seq: SequenceState) -> None:
    if step.stribeck and not seq.in_contact:
        seq.refuse(("steps", i, "stribeck"), "sequence",
                   f"a Stribeck measurement needs the specimen in contact, but "
                   f"{seq.lifted_note()}; add a touchdown step before it")


def _plan(step: HarmonicSpeedStep, plan: RunPlan) -> None:
    plan.add(step.periods / step.frequency_hz)


HARMONIC_SPEED = StepFamily(HarmonicSpeedStep, "harmonic_speed_run:HarmonicSpeed",
                            "harmonic_speed", _plan, StepTraits(turns_disk=True),
                            check=_check)
