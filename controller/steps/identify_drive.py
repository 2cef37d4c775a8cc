"""The identify_drive step: the drive starting and stopping experiment (paper Sec. 4.1) on one
drive, planned by the rig model before it runs (its defaults, its limits, its time): its
schema, estimate and family. Its state machine, which hands the samples to the estimation
math (`controller.identification`), is `identify_drive_run`'s.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator
from pydantic_core import PydanticCustomError

from tribo.controller.model import RigModel
from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    StepModel,
    context_model,
    context_rig,
    rig_limit,
)
from tribo.controller.strict import fmt
from tribo.controller.units import RPM_TO_RAD_S

__all__ = ["DRIVE_DEFAULTS", "IDENTIFY_DRIVE", "IdentifyDriveStep", "drive_accelerations",
           "drive_experiment_plan"]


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


class IdentifyDriveStep(StepModel):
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
        peak, _, _, mc, _ = _drive_facts(context_model(info), axis)
        if value > peak:
            raise rig_limit(f"{fmt(value)} N m exceeds the {axis} motor's peak torque "
                             f"{fmt(peak)} N m", limit=peak)
        if value < 2 * mc:
            raise rig_limit(f"{fmt(value)} N m is less than twice the rig model's {axis} "
                             f"Coulomb torque {fmt(mc)} N m: the drive would hardly start",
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
                "speed_range", f"{fmt(value)} rad/s must be more than 1.5 times "
                f"speed_low_rad_s {fmt(low)} rad/s (the fits need a range)",
                {"limit": 1.5 * low})
        _, rated, _, mc, b = _drive_facts(context_model(info), axis)
        top = value * (1.0 + SPEED_OVERRUN)
        if top > rated:
            raise rig_limit(f"{fmt(value)} rad/s (and the start's {SPEED_OVERRUN:.0%} past "
                             f"it) exceeds the {axis} motor's rated speed {rated:.4g} rad/s",
                             limit=rated / (1.0 + SPEED_OVERRUN))
        torque = info.data.get("torque_nm")
        if torque is not None and b > 0.0 and not torque > mc + b * top:
            limit = (torque - mc) / b / (1.0 + SPEED_OVERRUN)
            raise rig_limit(
                f"the rig model's {axis} friction at {fmt(top)} rad/s ({mc + b * top:.4g} N m) "
                f"is not below torque_nm {fmt(torque)} N m: the drive would never reach "
                f"{fmt(value)} rad/s; lower speed_high_rad_s below {limit:.4g} rad/s or raise "
                "torque_nm", limit=max(limit, 0.0))
        return value

    @field_validator("return_speed_rpm")
    @classmethod
    def _return_speed(cls, value: float, info: ValidationInfo) -> float:
        limit = context_rig(info).vertical.rated_speed_rpm
        if value > limit:
            raise rig_limit(f"{fmt(value)} rpm exceeds the vertical motor's rated speed "
                             f"{fmt(limit)} rpm", limit=limit)
        return value

    @field_validator("travel_mm")
    @classmethod
    def _fits_travel(cls, value: float, info: ValidationInfo) -> float:
        d = info.data
        names = ("axis", "torque_nm", "speed_low_rad_s", "speed_high_rad_s", "repeats")
        if d.get("axis") != "vertical" or any(d.get(n) is None for n in names):
            return value
        room_mm = -context_rig(info).interlocks.travel_min_mm
        if value > room_mm:
            raise rig_limit(f"{fmt(value)} mm goes beyond the carrier's soft travel limit "
                             f"{fmt(room_mm)} mm above its start position "
                             "(interlocks.travel_min_mm)", limit=room_mm)
        model = context_model(info)
        _, travel_rad = _drive_plan(model, *(d[n] for n in names), 1.0)
        need_mm = travel_rad / model.vertical.spindle_ratio_rad_per_mm + TRAVEL_MARGIN_MM
        if need_mm > value:
            raise PydanticCustomError(
                "travel", f"the experiment needs about {need_mm:.3g} mm of carrier travel by "
                f"the rig model, more than travel_mm = {fmt(value)} mm: lower "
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
        duration, _ = _drive_plan(context_model(info), *(d[n] for n in names))
        if duration > value:
            raise PydanticCustomError(
                "duration_limit", f"the experiment takes about {duration:.3g} s by the rig "
                f"model, more than timeout_s = {fmt(value)} s: raise timeout_s, or lower "
                "repeats or speed_high_rad_s", {"limit": duration})
        return value


def _plan(step: IdentifyDriveStep, plan: RunPlan) -> None:
    """The experiment as the rig's nominal model predicts it."""
    plan.add(drive_experiment_plan(step, plan.model)[0])


IDENTIFY_DRIVE = StepFamily(IdentifyDriveStep, "identify_drive_run:IdentifyDrive",
                            "identify_drive", _plan, StepTraits(needs_lifted=True))
