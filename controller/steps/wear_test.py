"""The wear_test step: the pin-on-disk wear test (ASTM G99), force and disk speed held for a
sliding distance or a time. Its schema, estimate and family; its state machine, which
estimates the wear from the carrier's travel, is `wear_test_run`'s."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.rig_facts import RigFacts
from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    MIN_FORCE_N,
    StepModel,
    check_disk_rpm,
    check_force,
    check_implied_duration,
    check_ramp,
    context_rig,
)
from tribo.controller.strict import fmt
from tribo.controller.units import RPM_TO_RAD_S

__all__ = ["WEAR_TEST", "WearTestStep", "wear_test_duration_s"]


def _track_speed_m_s(rpm: float, rig: RigFacts) -> float:
    """The sliding speed at the wear track of a disk turning at `rpm`, m/s."""
    return rpm * RPM_TO_RAD_S * rig.disk.track_radius_m


def wear_test_duration_s(step: WearTestStep, rig: RigFacts) -> float:
    """A wear test's planned time: duration_s, or distance_m at rpm on the rig's track
    radius plus half the speed ramp (a linear ramp from rest slides half as far as the same
    time at full speed)."""
    if step.duration_s is not None:
        return step.duration_s
    speed = _track_speed_m_s(step.rpm, rig)
    if not speed > 0.0:  # an rpm so small that the speed underflows: it never gets there
        return math.inf
    return step.distance_m / speed + 0.5 * step.ramp_s


class WearTestStep(StepModel):
    """A pin-on-disk wear test (the usual ASTM G99 one): the normal force held at `force_n`
    and the disk at `rpm` (ramped over `ramp_s`) for a sliding distance `distance_m` or a
    time `duration_s` (exactly one of them). Gives the wear depth from the carrier's
    travel, the wear volume and specific wear rate, and the friction coefficient's mean and
    spread. Needs the specimen in contact."""

    type: Literal["wear_test"] = Field("wear_test", description="step type tag")
    force_n: float = Field(
        ..., ge=MIN_FORCE_N, description="normal force held through the test, N (at least "
        "1 N, at most the load-cell normal range)"
    )
    rpm: float = Field(
        ..., gt=0, description="disk speed, rpm (more than 0; at most the rig's maximum disk "
        "speed; the sliding speed is this at the track radius)"
    )
    distance_m: float | None = Field(
        None, gt=0, description="sliding distance the test runs for, m, measured by the disk "
        "encoder at the track radius (give this or duration_s; the time it implies at most "
        "one day)"
    )
    duration_s: float | None = Field(
        None, gt=0, le=MAX_STEP_DURATION_S, description="test duration, s (give this or "
        "distance_m; at most one day)"
    )
    ramp_s: float = Field(
        0.0, ge=0, description="linear disk speed ramp from the previous speed reference, s "
        "(0: a step; at most duration_s, or what slides less than distance_m from rest)"
    )

    @field_validator("force_n")
    @classmethod
    def _force_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_force(value, info)

    @field_validator("rpm")
    @classmethod
    def _rpm_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_disk_rpm(value, info)

    @field_validator("ramp_s")
    @classmethod
    def _ramp_in_test(cls, value: float, info: ValidationInfo) -> float:
        check_ramp(value, info)
        distance, rpm = info.data.get("distance_m"), info.data.get("rpm")
        if distance is not None and rpm is not None:
            ramp_m = 0.5 * value * _track_speed_m_s(rpm, context_rig(info))
            if ramp_m > distance:
                raise PydanticCustomError(
                    "ramp_too_long",
                    f"ramp {fmt(value)} s from rest to {fmt(rpm)} rpm slides {fmt(ramp_m)} "
                    f"m, more than the step's distance_m {fmt(distance)} m",
                    {"limit": 2.0 * distance / _track_speed_m_s(rpm, context_rig(info))},
                )
        return value

    @model_validator(mode="after")
    def _one_end(self, info: ValidationInfo) -> WearTestStep:
        def refuse(field: str, kind: str, message: str, limit: float | None = None) -> None:
            error = PydanticCustomError(kind, message,
                                        {"limit": limit} if limit is not None else None)
            raise ValidationError.from_exception_data(type(self).__name__, [
                InitErrorDetails(type=error, loc=(field,), input=None)])

        if self.distance_m is not None and self.duration_s is not None:
            refuse("duration_s", "one_of", "give distance_m or duration_s, not both (the "
                   "test ends at one of them)")
        if self.distance_m is None and self.duration_s is None:
            refuse("distance_m", "one_of", "a wear_test needs distance_m or duration_s "
                   "(exactly one): where the test ends")
        if self.distance_m is not None:
            rig = context_rig(info)
            try:
                check_implied_duration(
                    wear_test_duration_s(self, rig),
                    f"{fmt(self.distance_m)} m at {fmt(self.rpm)} rpm on the "
                    f"{fmt(rig.disk.track_radius_m)} m track radius")
            except PydanticCustomError as exc:
                refuse("distance_m", exc.type, exc.message(), MAX_STEP_DURATION_S)
        return self


def _plan(step: WearTestStep, plan: RunPlan) -> None:
    plan.add(wear_test_duration_s(step, plan.rig))


WEAR_TEST = StepFamily(WearTestStep, "wear_test_run:WearTest", "wear_test", _plan,
                       StepTraits(needs_contact=True, sets_force=True, holds_disk_speed=True,
                                  turns_disk=True), peak_force_field="force_n")
