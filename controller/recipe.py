"""Test recipes: the public JSON format an operator submits, validated once, up front.

A recipe is a name, the controller settings and a list of steps. Validation refuses, before
the disk turns, anything the rig cannot do: every number is checked against its fixed range
and against the rig's own limits (load-cell range, vertical motor speed, disk speed), and
the sequence is checked as a whole (force control needs the specimen in contact, the
disk-unevenness feedforward needs a recorded profile).

Rig-dependent limits use the pydantic validation context ``{"rig": RigFacts,
"profile_available": bool or a callable giving it}`` (a rig file is a `RigFacts`: its
hardware facts are all a recipe is checked against); without a context the default rig
applies. Use `validate_recipe` and `controller.sim.rig_file.load_rig`: they turn pydantic's
errors into `RecipeError` / `RigConfigError` whose locations read ``steps.2.force_n``.
"""

from __future__ import annotations

import json
import math
import types
import typing
from collections.abc import Callable
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.config import ControllerConfig
from tribo.controller.faults import FAULT_MODELS
from tribo.controller.model import RigModel
from tribo.controller.rig_facts import RigFacts
from tribo.controller.strict import StrictModel
from tribo.controller.text import RULE, check_text
from tribo.controller.units import M_PER_MM, MM_PER_M, RPM_TO_RAD_S, S_PER_MIN, unit_of

__all__ = [
    "MAX_SEED",
    "MAX_STEP_DURATION_S",
    "LIFT_OFF_SPEED_RPM",
    "STEP_TYPES",
    "DiskSpeedStep",
    "ForceStep",
    "HarmonicSpeedStep",
    "HoldStep",
    "IdentifyDriveStep",
    "LiftOffStep",
    "LoadingCurveStep",
    "Recipe",
    "RecipeError",
    "RecordProfileStep",
    "RigConfigError",
    "Step",
    "TareStep",
    "TouchdownStep",
    "WearTestStep",
    "estimate_duration_s",
    "loads_strict",
    "parse_json",
    "readable_errors",
    "recipe_context",
    "step_type",
    "validate_recipe",
    "wear_test_duration_s",
]

MAX_STEP_DURATION_S = 86400.0
"""No step may last longer than one day (a typo such as 1e6 s must not start a long run)."""

LIFT_OFF_SPEED_RPM = 330.0
"""Vertical motor speed of lift_off (paper: the touchdown lowering speed, reversed)."""

MAX_SEED = 2**31 - 1
"""The largest noise seed of a run (the simulated rig's sensor noise)."""

MIN_FORCE_N = 1.0
"""The smallest normal force a step may ask for (chosen: three times the load cell's noise)."""

TOUCHDOWN_SETTLE_S = 0.5
RECORD_PROFILE_EXTRA_S = 1.0
LIFT_OFF_EXTRA_S = 0.2
LOADING_EXTRA_S = 0.3

_DEFAULT_RIG: RigFacts | None = None
_DEFAULT_CONTROLLER = ControllerConfig()


def _fmt(value: float) -> str:
    return f"{value:g}"


def _context(info: ValidationInfo) -> dict[str, Any]:
    ctx = info.context
    return ctx if isinstance(ctx, dict) else {}


def _rig(info: ValidationInfo) -> RigFacts:
    """The rig of the validation context (a rig file, or a dict of its facts), or the
    default rig."""
    global _DEFAULT_RIG
    rig = _context(info).get("rig")
    if rig is None:
        if _DEFAULT_RIG is None:
            _DEFAULT_RIG = RigFacts()
        return _DEFAULT_RIG
    if isinstance(rig, RigFacts):
        return rig
    if isinstance(rig, dict):
        return RigFacts.model_validate(rig)
    raise TypeError(f"validation context 'rig' must be a RigFacts (a rig file is one), not "
                    f"{type(rig).__name__}")


def _rig_limit(message: str, **ctx: Any) -> PydanticCustomError:
    return PydanticCustomError("rig_limit", message, ctx or None)


def normal_force_limit_n(rig: RigFacts) -> float:
    """The normal force interlock's limit on `rig` (a share of the load cell's range)."""
    return rig.load_cell.normal_range_n * rig.interlocks.normal_force_limit_pct / 100.0


def _check_force(value: float, info: ValidationInfo) -> float:
    rig = _rig(info)
    limit = normal_force_limit_n(rig)
    if value > limit:
        raise _rig_limit(
            f"{_fmt(value)} N exceeds the normal force interlock's limit {_fmt(limit)} N "
            f"({_fmt(rig.interlocks.normal_force_limit_pct)} % of the load-cell normal range "
            f"{_fmt(rig.load_cell.normal_range_n)} N)", limit=limit)
    return value


def _check_disk_rpm(value: float, info: ValidationInfo, what: str = "") -> float:
    limit = _rig(info).max_disk_speed_rpm
    if value > limit:
        raise _rig_limit(
            f"{what}{_fmt(value)} rpm exceeds the maximum disk speed {_fmt(limit)} rpm "
            "(disk motor rated speed / belt ratio)",
            limit=limit,
        )
    return value


def _check_ramp(value: float, info: ValidationInfo) -> float:
    duration = info.data.get("duration_s")
    if duration is not None and value > duration:
        raise PydanticCustomError(
            "ramp_too_long",
            f"ramp {_fmt(value)} s is longer than the step's duration_s {_fmt(duration)} s",
            {"limit": duration},
        )
    return value


def _check_implied_duration(duration: float, what: str) -> None:
    if duration > MAX_STEP_DURATION_S:
        raise PydanticCustomError(
            "duration_limit",
            f"{what} last {_fmt(duration)} s, longer than the {_fmt(MAX_STEP_DURATION_S)} s "
            "(one day) step limit",
            {"limit": MAX_STEP_DURATION_S},
        )


# --------------------------------------------------------------------------- steps


def _type_required(schema: dict[str, Any]) -> None:
    # The tag has a default for Python callers, but a JSON step without it is refused:
    # say so in the schema (OpenAPI discriminators need the property required).
    required = schema.setdefault("required", [])
    if "type" not in required:
        required.insert(0, "type")


class _StepModel(StrictModel):
    model_config = ConfigDict(json_schema_extra=_type_required)


class TouchdownStep(_StepModel):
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
        return _check_force(value, info)

    @field_validator("lowering_speed_rpm")
    @classmethod
    def _speed_in_range(cls, value: float, info: ValidationInfo) -> float:
        limit = _rig(info).vertical.rated_speed_rpm
        if value > limit:
            raise _rig_limit(
                f"{_fmt(value)} rpm exceeds the vertical motor's rated speed {_fmt(limit)} rpm",
                limit=limit,
            )
        return value


class RecordProfileStep(_StepModel):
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
        return _check_disk_rpm(value, info)

    @field_validator("revolutions")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        rpm = info.data.get("rpm")
        if rpm is not None:
            _check_implied_duration(value * S_PER_MIN / rpm, f"{_fmt(value)} revolutions at "
                                    f"{_fmt(rpm)} rpm")
        return value


class ForceStep(_StepModel):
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
        return _check_force(value, info)

    @field_validator("ramp_s")
    @classmethod
    def _ramp_in_duration(cls, value: float, info: ValidationInfo) -> float:
        return _check_ramp(value, info)


class DiskSpeedStep(_StepModel):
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
        return _check_disk_rpm(value, info)

    @field_validator("ramp_s")
    @classmethod
    def _ramp_in_duration(cls, value: float, info: ValidationInfo) -> float:
        return _check_ramp(value, info)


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


class WearTestStep(_StepModel):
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
        return _check_force(value, info)

    @field_validator("rpm")
    @classmethod
    def _rpm_in_range(cls, value: float, info: ValidationInfo) -> float:
        return _check_disk_rpm(value, info)

    @field_validator("ramp_s")
    @classmethod
    def _ramp_in_test(cls, value: float, info: ValidationInfo) -> float:
        _check_ramp(value, info)
        distance, rpm = info.data.get("distance_m"), info.data.get("rpm")
        if distance is not None and rpm is not None:
            ramp_m = 0.5 * value * _track_speed_m_s(rpm, _rig(info))
            if ramp_m > distance:
                raise PydanticCustomError(
                    "ramp_too_long",
                    f"ramp {_fmt(value)} s from rest to {_fmt(rpm)} rpm slides {_fmt(ramp_m)} "
                    f"m, more than the step's distance_m {_fmt(distance)} m",
                    {"limit": 2.0 * distance / _track_speed_m_s(rpm, _rig(info))},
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
            rig = _rig(info)
            try:
                _check_implied_duration(
                    wear_test_duration_s(self, rig),
                    f"{_fmt(self.distance_m)} m at {_fmt(self.rpm)} rpm on the "
                    f"{_fmt(rig.disk.track_radius_m)} m track radius")
            except PydanticCustomError as exc:
                refuse("distance_m", exc.type, exc.message(), MAX_STEP_DURATION_S)
        return self


STRIBECK_MIN_AMPLITUDE_RPM = 2.0
"""The smallest amplitude_rpm a Stribeck recording is accepted with (chosen: a sweep of
4 rpm, five times the 0.76 rpm peak-to-peak speed ripple the reference disk reads at a
constant 50 rpm; a smaller one records the ripple, a curve of one speed)."""


class HarmonicSpeedStep(_StepModel):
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
        return _check_disk_rpm(value, info)

    @field_validator("amplitude_rpm")
    @classmethod
    def _amplitude_in_range(cls, value: float, info: ValidationInfo) -> float:
        mean = info.data.get("mean_rpm")
        if mean is None:
            return value
        if mean - value < 0:
            raise PydanticCustomError(
                "negative_speed",
                f"amplitude {_fmt(value)} rpm exceeds mean_rpm {_fmt(mean)} rpm: the disk "
                "speed would go negative (mean_rpm - amplitude_rpm must be >= 0)",
                {"limit": mean},
            )
        _check_disk_rpm(mean + value, info, what="mean_rpm + amplitude_rpm = ")
        return value

    @model_validator(mode="after")
    def _sweeps_a_curve(self) -> HarmonicSpeedStep:
        """A Stribeck recording needs a sweep larger than the disk's own speed ripple."""
        if self.stribeck and self.amplitude_rpm < STRIBECK_MIN_AMPLITUDE_RPM:
            error = PydanticCustomError(
                "stribeck_amplitude",
                f"amplitude_rpm {_fmt(self.amplitude_rpm)} rpm is under the "
                f"{_fmt(STRIBECK_MIN_AMPLITUDE_RPM)} rpm a Stribeck recording needs: a "
                "smaller sweep records the disk's own speed ripple, a curve of one speed",
                {"limit": STRIBECK_MIN_AMPLITUDE_RPM})
            raise ValidationError.from_exception_data(type(self).__name__, [
                InitErrorDetails(type=error, loc=("amplitude_rpm",),
                                 input=self.amplitude_rpm)])
        return self

    @field_validator("periods")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        frequency = info.data.get("frequency_hz")
        if frequency is not None:
            _check_implied_duration(value / frequency, f"{_fmt(value)} periods at "
                                    f"{_fmt(frequency)} Hz")
        return value


class HoldStep(_StepModel):
    """Keep every reference as it is for `duration_s`."""

    type: Literal["hold"] = Field("hold", description="step type tag")
    duration_s: float = Field(
        ..., gt=0, le=MAX_STEP_DURATION_S, description="step duration, s (at most one day)"
    )


class LiftOffStep(_StepModel):
    """Lift the specimen off the disk to the rig's lift height."""

    type: Literal["lift_off"] = Field("lift_off", description="step type tag")


# --------------------------------------------------------------------------- commissioning

DriveAxis = Literal["disk", "vertical"]

DRIVE_DEFAULTS: dict[str, dict[str, float]] = {
    # vertical: 0.4 of the rated 0.5 N m, four times the nominal Coulomb torque; 10-100 rad/s
    # stays within a few mm of travel and passes the range in about 60 samples on the
    # reference rig. Disk: 0.2 of the rated 9.8 N m, twenty times the nominal Coulomb
    # torque; 5-30 rad/s coasts down in about 2 s on the reference rig (chosen).
    "vertical": {"torque_nm": 0.2, "speed_low_rad_s": 10.0, "speed_high_rad_s": 100.0,
                 "direction": -1},
    "disk": {"torque_nm": 2.0, "speed_low_rad_s": 5.0, "speed_high_rad_s": 30.0,
             "direction": 1},
}
"""An identify_drive step's defaults per axis (the fields left out or null)."""

SPEED_OVERRUN = 0.05
"""The start runs this fraction past speed_high_rad_s, the coast this fraction below
speed_low_rad_s, so that both fitted curves span the whole range (chosen)."""

BRAKE_TORQUE_SHARE = 0.25
"""Braking is reckoned at this share of the peak torque on twice the model's inertia: the
speed loop brakes at up to the peak torque, the inertia is not measured yet (chosen)."""

TRAVEL_MARGIN_MM = 0.2
"""Kept clear of the end of travel_mm besides the braking distance (chosen)."""

LOADING_CONTACT_MARGIN = 1.2
"""A loading curve starts from, and releases back to, the force held before it: at least
this many times the contact threshold, or the release would read as contact lost (chosen:
the load cell's noise is some 0.02 of the default threshold)."""

MIN_LOADING_FIT_SAMPLES = 20
"""A loading curve's speed must leave at least this many samples per branch in the fit's
band at the rig model's stiffness (twice the fit's minimum of 10: the true axis may be
stiffer than the model says)."""

LOADING_PRESS_S = 1.0
"""loading_curve's default speed presses from zero to max_force_n in this time at the
model's stiffness (chosen: some 250 samples in the fit's upper half)."""

DRIVE_REST_S = 0.1
"""identify_drive holds the drive at zero torque this long before each torque step
(chosen: fifty torque lags of 2 ms)."""


def _drive_facts(model: RigModel, axis: str) -> tuple[float, float, float, float, float]:
    """(peak torque, rated speed rad/s, J, M_c, b) of an axis by the rig model."""
    part = model.vertical if axis == "vertical" else model.disk
    return (part.peak_torque_nm, part.rated_speed_rpm * RPM_TO_RAD_S, part.inertia_kgm2,
            part.coulomb_torque_nm, part.viscous_nm_s_per_rad)


def drive_experiment_plan(step: IdentifyDriveStep, model: RigModel) -> tuple[float, float]:
    """(duration s, carrier travel rad) of an identify_drive step as the rig model predicts
    it (`_drive_plan`)."""
    return _drive_plan(model, step.axis, step.torque_nm, step.speed_low_rad_s,
                       step.speed_high_rad_s, step.repeats, step.return_speed_rpm)


def drive_accelerations(model: RigModel, axis: str, torque_nm: float, low_rad_s: float,
                        high_rad_s: float) -> tuple[float, float]:
    """(start, coast) of an identify_drive experiment as the rig model predicts them: the
    least acceleration under the torque step (at the top of the range, its overrun
    included) and the least deceleration coasting (at the bottom), rad/s^2; 1e-9 / J where
    the model says the drive would not move at all."""
    _, _, j, mc, b = _drive_facts(model, axis)
    hi = high_rad_s * (1.0 + SPEED_OVERRUN)
    lo = low_rad_s * (1.0 - SPEED_OVERRUN)
    return max(torque_nm - mc - b * hi, 1e-9) / j, max(mc + b * lo, 1e-9) / j


def _drive_plan(model: RigModel, axis: str, torque_nm: float, low_rad_s: float,
                high_rad_s: float, repeats: int, return_rpm: float) -> tuple[float, float]:
    """(duration s, travel rad of one cycle): the start to the upper speed, the coast to the
    lower one under the friction there, the braking, the rest before each cycle, the
    vertical carrier's return."""
    peak, _, j, _, _ = _drive_facts(model, axis)
    hi = high_rad_s * (1.0 + SPEED_OVERRUN)
    lo = low_rad_s * (1.0 - SPEED_OVERRUN)
    a_start, a_coast = drive_accelerations(model, axis, torque_nm, low_rad_s, high_rad_s)
    a_brake = BRAKE_TORQUE_SHARE * peak / j
    travel = hi * hi / (2 * a_start) + (hi * hi - lo * lo) / (2 * a_coast) + lo * lo / (
        2 * a_brake)
    duration = DRIVE_REST_S + hi / a_start + (hi - lo) / a_coast + lo / a_brake + 0.05
    if axis == "vertical":
        duration += travel / (return_rpm * RPM_TO_RAD_S) + 0.3
    return duration * repeats, travel


class IdentifyDriveStep(_StepModel):
    """Drive starting and stopping experiment (paper Sec. 4.1): from rest, a constant
    torque until the speed passes speed_high_rad_s, then no torque until it coasts below
    speed_low_rad_s, then speed control to rest (and, for the vertical axis, back to where
    it started); gives the drive's inertia, Coulomb and viscous friction and torque lag.
    Needs the specimen lifted; the vertical axis moves away from the disk."""

    type: Literal["identify_drive"] = Field("identify_drive", description="step type tag")
    axis: DriveAxis = Field(..., description="the drive to identify: disk or vertical")
    direction: Literal[1, -1] | None = Field(
        None, description="sense of the torque step: 1 or -1 (default: 1 for the disk; -1 for "
        "the vertical axis, away from the disk, the only one allowed there)")
    torque_nm: float | None = Field(
        None, gt=0, description="the starting torque step M_m, N m (default: 2 for the disk, "
        "0.2 for the vertical axis; at most the motor's peak torque, at least twice the "
        "model's Coulomb torque)")
    speed_low_rad_s: float | None = Field(
        None, gt=0, description="lower end w_l of the fitted speed range, motor rad/s "
        "(default: 5 for the disk, 10 for the vertical axis)")
    speed_high_rad_s: float | None = Field(
        None, gt=0, description="upper end w_u of the fitted speed range, motor rad/s "
        "(default: 30 for the disk, 100 for the vertical axis; above speed_low_rad_s, at "
        "most the motor's rated speed)")
    repeats: int = Field(1, ge=1, le=10, description="start-stop cycles, their estimates "
                         "averaged (1 to 10)")
    travel_mm: float = Field(
        20.0, gt=0, le=1000, validate_default=True, description="vertical axis: carrier "
        "travel free above where the step starts, mm (chosen default 20 mm; the experiment "
        "is refused when the rig model says it needs more, and stopped before it leaves it)")
    return_speed_rpm: float = Field(
        1000.0, ge=1, description="vertical axis: motor speed of the carrier's return to "
        "where it started, rpm (chosen: 16.7 mm/s; at most the motor's rated speed)")
    timeout_s: float = Field(60.0, gt=0, le=MAX_STEP_DURATION_S, validate_default=True,
                             description="fail the run when the experiment has not ended "
                             "within this time, s (at least what the rig model says it takes)")

    @model_validator(mode="before")
    @classmethod
    def _axis_defaults(cls, data: Any) -> Any:
        # a tag of the wrong type (a list, an object) is left to the field's own error
        if isinstance(data, dict) and isinstance(data.get("axis"), str) \
                and data["axis"] in DRIVE_DEFAULTS:
            data = dict(data)
            for name, value in DRIVE_DEFAULTS[data["axis"]].items():
                if data.get(name) is None:
                    data[name] = value
        return data

    @field_validator("direction")
    @classmethod
    def _direction_away(cls, value: int | None, info: ValidationInfo) -> int | None:
        if info.data.get("axis") == "vertical" and value != -1:
            raise PydanticCustomError(
                "direction", "the vertical axis must move away from the disk: direction -1 "
                "(the motor angle grows towards the disk)")
        return value

    @field_validator("torque_nm")
    @classmethod
    def _torque_in_range(cls, value: float | None, info: ValidationInfo) -> float | None:
        axis = info.data.get("axis")
        if value is None or axis is None:
            return value
        peak, _, _, mc, _ = _drive_facts(_model(info), axis)
        if value > peak:
            raise _rig_limit(f"{_fmt(value)} N m exceeds the {axis} motor's peak torque "
                             f"{_fmt(peak)} N m", limit=peak)
        if value < 2 * mc:
            raise _rig_limit(f"{_fmt(value)} N m is less than twice the rig model's {axis} "
                             f"Coulomb torque {_fmt(mc)} N m: the drive would hardly start",
                             limit=2 * mc)
        return value

    @field_validator("speed_high_rad_s")
    @classmethod
    def _range_in_limits(cls, value: float | None, info: ValidationInfo) -> float | None:
        axis, low = info.data.get("axis"), info.data.get("speed_low_rad_s")
        if value is None or axis is None:
            return value
        if low is not None and not value > 1.5 * low:
            raise PydanticCustomError(
                "speed_range", f"{_fmt(value)} rad/s must be more than 1.5 times "
                f"speed_low_rad_s {_fmt(low)} rad/s (the fits need a range)",
                {"limit": 1.5 * low})
        _, rated, _, mc, b = _drive_facts(_model(info), axis)
        top = value * (1.0 + SPEED_OVERRUN)
        if top > rated:
            raise _rig_limit(f"{_fmt(value)} rad/s (and the start's {SPEED_OVERRUN:.0%} past "
                             f"it) exceeds the {axis} motor's rated speed {rated:.4g} rad/s",
                             limit=rated / (1.0 + SPEED_OVERRUN))
        torque = info.data.get("torque_nm")
        if torque is not None and b > 0.0 and not torque > mc + b * top:
            limit = (torque - mc) / b / (1.0 + SPEED_OVERRUN)
            raise _rig_limit(
                f"the rig model's {axis} friction at {_fmt(top)} rad/s ({mc + b * top:.4g} N m) "
                f"is not below torque_nm {_fmt(torque)} N m: the drive would never reach "
                f"{_fmt(value)} rad/s; lower speed_high_rad_s below {limit:.4g} rad/s or raise "
                "torque_nm", limit=max(limit, 0.0))
        return value

    @field_validator("return_speed_rpm")
    @classmethod
    def _return_speed(cls, value: float, info: ValidationInfo) -> float:
        limit = _rig(info).vertical.rated_speed_rpm
        if value > limit:
            raise _rig_limit(f"{_fmt(value)} rpm exceeds the vertical motor's rated speed "
                             f"{_fmt(limit)} rpm", limit=limit)
        return value

    @field_validator("travel_mm")
    @classmethod
    def _fits_travel(cls, value: float, info: ValidationInfo) -> float:
        d = info.data
        names = ("axis", "torque_nm", "speed_low_rad_s", "speed_high_rad_s", "repeats")
        if d.get("axis") != "vertical" or any(d.get(n) is None for n in names):
            return value
        room_mm = -_rig(info).interlocks.travel_min_mm
        if value > room_mm:
            raise _rig_limit(f"{_fmt(value)} mm goes beyond the carrier's soft travel limit "
                             f"{_fmt(room_mm)} mm above its start position "
                             "(interlocks.travel_min_mm)", limit=room_mm)
        model = _model(info)
        _, travel_rad = _drive_plan(model, *(d[n] for n in names), 1.0)
        need_mm = travel_rad / model.vertical.spindle_ratio_rad_per_mm + TRAVEL_MARGIN_MM
        if need_mm > value:
            raise PydanticCustomError(
                "travel", f"the experiment needs about {need_mm:.3g} mm of carrier travel by "
                f"the rig model, more than travel_mm = {_fmt(value)} mm: lower "
                "speed_high_rad_s, raise torque_nm, or give the travel the carrier has",
                {"limit": need_mm})
        return value

    @field_validator("timeout_s")
    @classmethod
    def _outlasts_the_plan(cls, value: float, info: ValidationInfo) -> float:
        # a step its own rig model says cannot end within timeout_s would only fail late
        d = info.data
        names = ("axis", "torque_nm", "speed_low_rad_s", "speed_high_rad_s", "repeats",
                 "return_speed_rpm")
        if any(d.get(n) is None for n in names):
            return value
        duration, _ = _drive_plan(_model(info), *(d[n] for n in names))
        if duration > value:
            raise PydanticCustomError(
                "duration_limit", f"the experiment takes about {duration:.3g} s by the rig "
                f"model, more than timeout_s = {_fmt(value)} s: raise timeout_s, or lower "
                "repeats or speed_high_rad_s", {"limit": duration})
        return value


class LoadingCurveStep(_StepModel):
    """Loading curve (paper Fig. 4): from contact, press slowly in speed control (force
    feedback off) up to max_force_n and release back to the force held before; the vertical
    stiffness c is the slope of force against carrier travel (the motor encoder's: with the
    suspension fitted, the spindle and the leaf springs in series) over the upper part of
    the curve. Needs the specimen in contact; ends in force control at the force it found."""

    type: Literal["loading_curve"] = Field("loading_curve", description="step type tag")
    max_force_n: float = Field(
        200.0, ge=MIN_FORCE_N, description="the curve's top force, N (default 200, the "
        "paper's test force; at most the load-cell normal range)")
    fit_from_fraction: float = Field(
        0.5, ge=0.1, le=0.9, description="the stiffness is fitted over forces from this "
        "fraction of max_force_n up to 0.95 of it (0.1 to 0.9; the force held before the "
        "step must not be above it)")
    speed_mm_s: float | None = Field(
        None, ge=1e-4, le=10, description="carrier speed while pressing and releasing, mm/s "
        "(default: the speed that would press from zero to max_force_n in 1 s at the rig "
        "model's stiffness: about 0.02 mm/s on the stiff axis, 2 mm/s with the suspension; "
        f"at most what leaves {MIN_LOADING_FIT_SAMPLES} samples per branch in the fit's "
        "band at that stiffness)")
    timeout_s: float = Field(60.0, gt=0, le=MAX_STEP_DURATION_S, validate_default=True,
                             description="fail the run when the curve has not ended within "
                             "this time, s (at least what the rig model says it takes)")

    @field_validator("max_force_n")
    @classmethod
    def _force_in_range(cls, value: float, info: ValidationInfo) -> float:
        return _check_force(value, info)

    @field_validator("speed_mm_s")
    @classmethod
    def _enough_samples(cls, value: float | None, info: ValidationInfo) -> float | None:
        d = info.data
        if value is None or d.get("max_force_n") is None or d.get("fit_from_fraction") is None:
            return value
        model = _model(info)
        band_m = ((0.95 - d["fit_from_fraction"]) * d["max_force_n"]
                  / model.effective_stiffness_n_per_m)
        limit = band_m * MM_PER_M / (MIN_LOADING_FIT_SAMPLES * model.sampling.period_s)
        if value > limit:
            raise _rig_limit(
                f"{_fmt(value)} mm/s crosses the fit's band in fewer than "
                f"{MIN_LOADING_FIT_SAMPLES} samples at the rig model's stiffness "
                f"{model.effective_stiffness_n_per_m:.4g} N/m: at most {limit:.4g} mm/s",
                limit=limit)
        return value

    @field_validator("timeout_s")
    @classmethod
    def _outlasts_the_plan(cls, value: float, info: ValidationInfo) -> float:
        d = info.data
        if d.get("max_force_n") is None or "speed_mm_s" not in d:
            return value
        duration = loading_curve_duration_s(d["max_force_n"], d["speed_mm_s"], _model(info))
        if duration > value:
            raise PydanticCustomError(
                "duration_limit", f"the loading curve takes about {duration:.3g} s at "
                f"speed_mm_s by the rig model, more than timeout_s = {_fmt(value)} s: raise "
                "timeout_s or speed_mm_s", {"limit": duration})
        return value


def loading_curve_duration_s(max_force_n: float, speed_mm_s: float | None,
                             model: RigModel) -> float:
    """A loading curve's time as the rig model predicts it: pressing to max_force_n from
    zero and back at speed_mm_s (None: the default speed) at the model's stiffness."""
    c = model.effective_stiffness_n_per_m
    speed_m_s = (speed_mm_s * M_PER_MM if speed_mm_s is not None
                 else max_force_n / c / LOADING_PRESS_S)
    return 2.0 * max_force_n / c / speed_m_s


class TareStep(_StepModel):
    """Tare the load cell: with the specimen lifted, average both channels for duration_s;
    the run then removes these zero offsets from every reading."""

    type: Literal["tare"] = Field("tare", description="step type tag")
    duration_s: float = Field(
        0.5, gt=0, le=60, description="averaging time, s (default 0.5: 250 samples, the "
        "mean's noise about 0.02 N at the load cell's 0.3 N; at most 60)")


def _model(info: ValidationInfo) -> RigModel:
    """The rig model of the validation context, or the rig's nominal model."""
    return _context(info).get("model") or RigModel.build(_rig(info))


_STEP_MODELS: tuple[type[_StepModel], ...] = (
    TouchdownStep,
    RecordProfileStep,
    ForceStep,
    DiskSpeedStep,
    HarmonicSpeedStep,
    HoldStep,
    LiftOffStep,
    TareStep,
    IdentifyDriveStep,
    LoadingCurveStep,
    WearTestStep,
)

STEP_TYPES: tuple[str, ...] = tuple(
    typing.get_args(m.model_fields["type"].annotation)[0] for m in _STEP_MODELS
)

Step = Annotated[
    TouchdownStep
    | RecordProfileStep
    | ForceStep
    | DiskSpeedStep
    | HarmonicSpeedStep
    | HoldStep
    | LiftOffStep
    | TareStep
    | IdentifyDriveStep
    | LoadingCurveStep
    | WearTestStep,
    Field(discriminator="type"),
]
"""One recipe step, told apart by its `type` field."""

_MODEL_BY_TAG: dict[str, type[_StepModel]] = dict(zip(STEP_TYPES, _STEP_MODELS, strict=True))

_TAGGED: dict[str, tuple[str, dict[str, type[BaseModel]]]] = {
    "steps": ("step", _MODEL_BY_TAG), "faults": ("fault", FAULT_MODELS)}
"""The lists of tagged unions (a recipe's steps, a rig's faults): what their items are."""

_NEEDS_CONTACT = frozenset({"force", "record_profile", "loading_curve", "wear_test"})
_NEEDS_LIFTED = frozenset({"tare", "identify_drive"})
_SETS_FORCE = frozenset({"touchdown", "force", "wear_test"})
"""The steps whose force_n is the force reference held after them."""
_TURNS_DISK = frozenset({"disk_speed", "harmonic_speed", "wear_test"})
"""The steps that turn the disk under the feedforward (which needs a profile)."""


# --------------------------------------------------------------------------- recipe


Name = Annotated[
    str, StringConstraints(strip_whitespace=True, min_length=1, max_length=100),
    AfterValidator(check_text),
]
"""A name shown to people: 1 to 100 characters, surrounding spaces removed, none that
`controller.text` refuses (it is shown in lists, logs and file names as it is)."""


class Recipe(StrictModel):
    """A test recipe: controller settings and the steps run in order."""

    name: Name = Field(..., description=f"recipe name, 1 to 100 characters, {RULE} "
                       "(surrounding spaces removed)")
    controller: ControllerConfig = Field(
        default_factory=ControllerConfig, description="control system settings for this run"
    )
    steps: list[Step] = Field(
        ..., min_length=1, max_length=1000, description="steps, run in order (1 to 1000)"
    )
    max_normal_force_n: float | None = Field(
        None, ge=1, le=1e5, description="this test's own normal force trip limit, N (null: the "
        "rig's interlock limit only; below it, the lower one trips); no step may ask for more")

    @model_validator(mode="after")
    def _check_sequence(self, info: ValidationInfo) -> Recipe:
        errors: list[InitErrorDetails] = []

        def refuse(loc: tuple[str | int, ...], kind: str, message: str) -> None:
            errors.append(
                InitErrorDetails(type=PydanticCustomError(kind, message), loc=loc, input=None)
            )

        in_contact = False
        lifted_at: int | None = None  # index of the lift_off that broke contact
        touchdown_at: int | None = None
        profile = False  # asked only when the feedforward needs it (it may query a store)
        available = _context(info).get("profile_available", False)
        feedforward_checked = False
        force_ref = 0.0  # the force reference held at this point of the sequence
        force_at = 0  # ... and the step that set it

        def lifted_note() -> str:
            if lifted_at is None:
                return "no touchdown step comes before it"
            return f"the specimen was lifted off at steps.{lifted_at}"

        for i, step in enumerate(self.steps):
            kind = step.type
            if kind == "touchdown":
                if in_contact:
                    refuse(("steps", i), "sequence",
                           f"touchdown while the specimen is already in contact (touchdown at "
                           f"steps.{touchdown_at}); add a lift_off step before it")
                else:
                    in_contact, touchdown_at = True, i
            elif kind == "lift_off":
                if in_contact:
                    in_contact, lifted_at = False, i
            elif kind in _NEEDS_CONTACT and not in_contact:
                refuse(("steps", i), "sequence",
                       f"a {kind} step needs the specimen in contact, but {lifted_note()}; "
                       "add a touchdown step before it")
            elif kind == "harmonic_speed" and step.stribeck and not in_contact:
                refuse(("steps", i, "stribeck"), "sequence",
                       f"a Stribeck measurement needs the specimen in contact, but "
                       f"{lifted_note()}; add a touchdown step before it")
            elif kind in _NEEDS_LIFTED and in_contact:
                refuse(("steps", i), "sequence",
                       f"a {kind} step needs the specimen lifted, but it is in contact since "
                       f"steps.{touchdown_at}; add a lift_off step before it")
            if kind == "loading_curve" and in_contact:
                floor = LOADING_CONTACT_MARGIN * self.controller.contact_threshold_n
                if force_ref < floor:
                    refuse(("steps", force_at, "force_n"), "sequence",
                           f"the loading curve at steps.{i} starts from (and releases back "
                           f"to) this {_fmt(force_ref)} N, less than {LOADING_CONTACT_MARGIN:g} "
                           f"x the contact threshold {_fmt(self.controller.contact_threshold_n)}"
                           f" N: it would read as contact lost; at least {_fmt(floor)} N")
                top = step.fit_from_fraction * step.max_force_n
                if force_ref > top:
                    refuse(("steps", i, "max_force_n"), "sequence",
                           f"the loading curve starts from the {_fmt(force_ref)} N held "
                           f"before it, above the fit's lower end fit_from_fraction x "
                           f"max_force_n = {_fmt(top)} N: raise max_force_n to at least "
                           f"{_fmt(force_ref / step.fit_from_fraction)} N or lower the force")
            if kind in _SETS_FORCE:
                force_ref, force_at = step.force_n, i
            top_force = step.max_force_n if kind == "loading_curve" else (
                step.force_n if kind in _SETS_FORCE else None)
            if (top_force is not None and self.max_normal_force_n is not None
                    and top_force > self.max_normal_force_n):
                field = "max_force_n" if kind == "loading_curve" else "force_n"
                refuse(("steps", i, field), "rig_limit",
                       f"{_fmt(top_force)} N exceeds the recipe's max_normal_force_n "
                       f"{_fmt(self.max_normal_force_n)} N")

            if kind == "record_profile":
                profile = True
            elif kind in _TURNS_DISK and not feedforward_checked:
                feedforward_checked = True
                if self.controller.feedforward and not profile and not (
                        available() if callable(available) else available):
                    refuse(("controller", "feedforward"), "sequence",
                           f"feedforward needs a disk profile: add a record_profile step "
                           f"before steps.{i} (the first {kind} step), or run with a stored "
                           "profile")

        if self.controller != _DEFAULT_CONTROLLER:  # the rig's own validation tuned the default
            from tribo.controller.tunability import controller_refusal

            refusal = controller_refusal(_model(info), self.controller)
            if refusal is not None:
                refuse(("controller", "tuning"), "untunable", refusal)

        if errors:
            raise ValidationError.from_exception_data(type(self).__name__, errors)
        return self


# --------------------------------------------------------------------------- errors


class _FormatError(ValueError):
    """Validation errors, each a dict with `loc` (list path), `msg` and `type`."""

    def __init__(self, errors: list[dict[str, Any]]):
        self.errors = errors
        super().__init__(self.__str__())

    def __str__(self) -> str:
        lines = []
        for error in self.errors:
            loc = ".".join(str(part) for part in error["loc"])
            lines.append(f"{loc}: {error['msg']}" if loc else error["msg"])
        return "\n".join(lines)


class RecipeError(_FormatError):
    """A recipe was refused; `errors` lists every problem found."""


class RigConfigError(_FormatError):
    """A rig file was refused; `errors` lists every problem found."""


def _resolve(annotation: Any) -> Any:
    """Drop Annotated and Optional wrappers."""
    while typing.get_origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    if typing.get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return _resolve(args[0])
    return annotation


def _model_at(root: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model class found by following pydantic's raw `loc` from `root`."""
    current: Any = root
    for part in loc:
        current = _resolve(current)
        if isinstance(current, type) and issubclass(current, BaseModel):
            field = current.model_fields.get(part) if isinstance(part, str) else None
            if field is None:
                return None
            current = field.annotation
        elif typing.get_origin(current) in (list, tuple) and isinstance(part, int):
            current = typing.get_args(current)[0]
        elif typing.get_origin(current) in (Union, types.UnionType) and isinstance(part, str):
            current = _MODEL_BY_TAG.get(part) or FAULT_MODELS.get(part)  # a step's, a fault's
            if current is None:
                return None
        else:
            return None
    current = _resolve(current)
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


_RANGE_WORDS = {"greater_than": ("more than", "gt"), "greater_than_equal": ("at least", "ge"),
                "less_than": ("less than", "lt"), "less_than_equal": ("at most", "le")}


def _range_message(kind: str, ctx: dict[str, Any], value: Any, loc: tuple[Any, ...]) -> str:
    """'must be at least 1e-07 kg m^2, got -1': the limit with the field's unit."""
    words, key = _RANGE_WORDS[kind]
    name = next((part for part in reversed(loc) if isinstance(part, str)), "")
    unit = unit_of(name)
    limit = ctx.get(key)
    def text(v: Any) -> str:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return repr(v)
        return str(v) if isinstance(v, int) else _fmt(v)

    shown, limit_text = text(value), text(limit)
    return f"must be {words} {limit_text}{' ' + unit if unit else ''}, got {shown}"


def readable_errors(errors: list[dict[str, Any]],
                    root: type[BaseModel] | None = None) -> list[dict[str, Any]]:
    """pydantic's errors as ``{loc, msg, type}`` an operator can act on: the union tags of
    steps and faults dropped from the locations (``steps.2.force_n``, ``faults.0.at_s``),
    ranges stated with the field's unit ("must be at least 1 N, got -5"), unknown fields
    with the allowed ones (when `root`, the model validated, is known). Nothing else of the
    input is echoed (it may hold NaN)."""
    out: list[dict[str, Any]] = []
    for error in errors:
        raw = tuple(error["loc"])
        kind, msg = error["type"], error["msg"]
        loc = list(raw)
        # pydantic puts the union tag in the location: (..., 'steps', 2, 'force', 'force_n').
        for i in range(len(loc) - 2, 0, -1):
            if (loc[i - 1] in _TAGGED and isinstance(loc[i], int) and i + 1 < len(loc)
                    and loc[i + 1] in _TAGGED[loc[i - 1]][1]):
                del loc[i + 1]
        lists = [part for part in loc if part in _TAGGED]
        what, models = _TAGGED[lists[-1]] if lists else ("step", _MODEL_BY_TAG)
        expected = ", ".join(models)
        in_list = len(loc) >= 2 and loc[-2] in _TAGGED and isinstance(loc[-1], int)
        if kind == "union_tag_invalid":
            loc.append("type")
            tag = (error.get("ctx") or {}).get("tag", "")
            msg = f"unknown {what} type {tag!r}; expected one of: {expected}"
        elif kind == "union_tag_not_found":
            loc.append("type")
            msg = f"missing {what} type; expected one of: {expected}"
        elif kind == "model_attributes_type" and in_list:
            msg = f"a {what} must be an object with a 'type' field (one of: {expected})"
        elif kind in _RANGE_WORDS and isinstance(error.get("ctx"), dict):
            msg = _range_message(kind, error["ctx"], error.get("input"), raw)
        elif kind == "extra_forbidden":
            model = _model_at(root, raw[:-1]) if root is not None else None
            allowed = ", ".join(model.model_fields) if model is not None else ""
            msg = f"unknown field {raw[-1]!r}" + (f"; allowed: {allowed}" if allowed else "")
        out.append({"loc": loc, "msg": msg, "type": kind})
    return out


def _convert_errors(exc: ValidationError, root: type[BaseModel]) -> list[dict[str, Any]]:
    return readable_errors(exc.errors(include_url=False), root)


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise ValueError(f"duplicate key {key!r}")
        result[key] = value
    return result


def loads_strict(text: str | bytes | bytearray) -> Any:
    """JSON text, refusing an object with a key twice (which json.loads would silently
    resolve to the last one): ValueError naming the key, JSONDecodeError for bad JSON."""
    return json.loads(text, object_pairs_hook=_no_duplicate_keys)


def parse_json(text: str | bytes | bytearray, error: type[_FormatError], what: str) -> Any:
    """JSON text of a `what` (a recipe, a rig file) by `loads_strict`, or `error` saying
    where it is not JSON."""
    try:
        return loads_strict(text)
    except json.JSONDecodeError as exc:
        message = f"invalid JSON {what}: {exc.msg} at line {exc.lineno} column {exc.colno}"
        raise error([{"loc": [], "msg": message, "type": "json_invalid"}]) from None
    except (ValueError, UnicodeDecodeError) as exc:  # duplicate key, bad encoding
        message = f"invalid JSON {what}: {exc}"
        raise error([{"loc": [], "msg": message, "type": "json_invalid"}]) from None


# --------------------------------------------------------------------------- public API


def recipe_context(rig: RigFacts | None, profile_available: bool | Callable[[], bool],
                   model: RigModel | None = None) -> dict[str, Any]:
    """The validation context of a recipe (or of a model holding one) run on `rig` and
    tuned from `model` (None: the rig's nominal model); `profile_available` may be a
    callable, asked only if a recipe's feedforward needs it."""
    return {"rig": rig if rig is not None else RigFacts(),
            "profile_available": profile_available, "model": model}


def validate_recipe(
    data: dict[str, Any] | str,
    rig: RigFacts | None = None,
    profile_available: bool = False,
    model: RigModel | None = None,
) -> Recipe:
    """Validate a recipe (dict or JSON text) against `rig` (default rig when None), its
    controller settings against the rig model `model` that will tune the run (None: the
    rig's nominal model).

    `profile_available`: a disk profile stored by an earlier run exists, so the feedforward
    may be used without a record_profile step. Raises `RecipeError`.
    """
    if rig is not None and not isinstance(rig, RigFacts):
        raise TypeError(f"rig must be a rig file (see controller.sim.rig_file.load_rig) or "
                        f"its RigFacts, not {type(rig).__name__}")
    if isinstance(data, (str, bytes, bytearray)):
        data = parse_json(data, RecipeError, "recipe")
    try:
        return Recipe.model_validate(data, context=recipe_context(rig, profile_available,
                                                                  model))
    except ValidationError as exc:
        raise RecipeError(_convert_errors(exc, Recipe)) from None


SAFE_STOP = "safe_stop"
"""The step type of the safe stop that ends every run (the index after the last step)."""


def step_type(recipe: Any, index: int | None) -> str | None:
    """The type of step `index` of a recipe (a stored snapshot, whatever its shape): the
    safe stop past the last step, None when there is no step."""
    if index is None:
        return None
    steps = recipe.get("steps") if isinstance(recipe, dict) else None
    steps = steps if isinstance(steps, list) else []
    if 0 <= index < len(steps):
        entry = steps[index]
        return entry.get("type") if isinstance(entry, dict) else None
    return SAFE_STOP


def _carrier_speed_mm_s(motor_rpm: float, rig: RigFacts) -> float:
    return motor_rpm * RPM_TO_RAD_S / rig.vertical.spindle_ratio_rad_per_mm


def estimate_duration_s(recipe: Recipe, rig: RigFacts) -> float:
    """Nominal run time: the sum of the steps' planned durations, s.

    touchdown: the gap (initial_gap_mm, or lift_height_mm after a lift_off) at the lowering
    speed, plus 0.5 s to settle; record_profile: its revolutions plus 1 s; force,
    disk_speed, hold: duration_s; harmonic_speed: periods / frequency_hz; wear_test:
    `wear_test_duration_s`; lift_off:
    lift_height_mm at 330 rpm (or the vertical motor's rated speed, if lower) plus 0.2 s;
    tare: duration_s; identify_drive: the experiment as the rig's nominal model predicts it
    (`drive_experiment_plan`); loading_curve: pressing to max_force_n and back at the
    nominal stiffness plus 0.3 s.
    """
    vertical = rig.vertical
    model = RigModel.build(rig)  # the nominal model: the estimate must not know the plant
    lift_rpm = min(LIFT_OFF_SPEED_RPM, vertical.rated_speed_rpm)
    total = 0.0
    lifted_before = False
    for step in recipe.steps:
        if isinstance(step, TouchdownStep):
            gap = vertical.lift_height_mm if lifted_before else vertical.initial_gap_mm
            total += gap / _carrier_speed_mm_s(step.lowering_speed_rpm, rig) + TOUCHDOWN_SETTLE_S
        elif isinstance(step, RecordProfileStep):
            total += step.revolutions * S_PER_MIN / step.rpm + RECORD_PROFILE_EXTRA_S
        elif isinstance(step, (ForceStep, DiskSpeedStep, HoldStep)):
            total += step.duration_s
        elif isinstance(step, HarmonicSpeedStep):
            total += step.periods / step.frequency_hz
        elif isinstance(step, WearTestStep):
            total += wear_test_duration_s(step, rig)
        elif isinstance(step, LiftOffStep):
            total += vertical.lift_height_mm / _carrier_speed_mm_s(lift_rpm, rig)
            total += LIFT_OFF_EXTRA_S
            lifted_before = True
        elif isinstance(step, TareStep):
            total += step.duration_s
        elif isinstance(step, IdentifyDriveStep):
            total += drive_experiment_plan(step, model)[0]
        elif isinstance(step, LoadingCurveStep):
            total += (loading_curve_duration_s(step.max_force_n, step.speed_mm_s, model)
                      + LOADING_EXTRA_S)
    return total
