"""The harmonic_force step: the normal force swept harmonically about `force_n`, at a
constant disk speed. Its schema (the force stays pressed and within the interlock's limit),
estimate and family; its state machine and figures are `harmonic_force_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MIN_FORCE_N,
    StepModel,
    check_disk_rpm,
    check_force,
    check_periodic_duration,
)
from tribo.controller.strict import fmt

__all__ = ["HARMONIC_FORCE", "HarmonicForceStep"]


class HarmonicForceStep(StepModel):
    """Normal force force_n + amplitude_n sin(2 pi f t) for a number of periods, the disk at
    `rpm` (kept as it is when null); the force_n reference is held after it. Figures: the
    measured force's amplitude and phase against the reference, mu and the friction's lag
    behind the normal force. Needs the specimen in contact."""

    type: Literal["harmonic_force"] = Field("harmonic_force", description="step type tag")
    force_n: float = Field(
        ..., ge=MIN_FORCE_N, description="mean normal force, N (held after the step)")
    amplitude_n: float = Field(
        ..., ge=0, description="force amplitude, N (force_n - amplitude_n at least 1 N: the "
        "specimen stays pressed; force_n + amplitude_n at most the normal force interlock's "
        "limit)")
    frequency_hz: float = Field(
        ..., ge=0.01, le=50, description="force oscillation frequency, Hz (0.01 to 50)")
    periods: float = Field(
        ..., gt=0, le=100000, description="number of oscillation periods (the step lasts "
        "periods / frequency_hz, at most one day)")
    rpm: float | None = Field(
        None, ge=0, description="disk speed during the step, rpm (null: as the steps before "
        "left it)")

    @field_validator("force_n")
    @classmethod
    def _force_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_force(value, info)

    @field_validator("amplitude_n")
    @classmethod
    def _stays_pressed(cls, value: float, info: ValidationInfo) -> float:
        mean = info.data.get("force_n")
        if mean is None:
            return value
        if mean - value < MIN_FORCE_N:
            raise PydanticCustomError(
                "force_amplitude",
                f"amplitude {fmt(value)} N takes the force to {fmt(mean - value)} N, under the "
                f"{fmt(MIN_FORCE_N)} N a step may press with: the specimen would lift "
                f"(force_n - amplitude_n must be at least {fmt(MIN_FORCE_N)} N)",
                {"limit": mean - MIN_FORCE_N})
        check_force(mean + value, info, what="force_n + amplitude_n = ")
        return value

    @field_validator("periods")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_periodic_duration(value, info)

    @field_validator("rpm")
    @classmethod
    def _rpm_in_range(cls, value: float | None, info: ValidationInfo) -> float | None:
        return value if value is None else check_disk_rpm(value, info)

    @property
    def peak_force_n(self) -> float:
        """The most normal force the step asks."""
        return self.force_n + self.amplitude_n


def _plan(step: HarmonicForceStep, plan: RunPlan) -> None:
    plan.add(step.periods / step.frequency_hz)


HARMONIC_FORCE = StepFamily(
    HarmonicForceStep, "harmonic_force_run:HarmonicForce", "harmonic_force", _plan,
    StepTraits(needs_contact=True, sets_force=True, turns_disk=True),
    peak_force_field="amplitude_n",
    peak_force=lambda step: step.peak_force_n)
