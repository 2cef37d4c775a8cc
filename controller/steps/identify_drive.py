"""The identify_drive step: the drive starting and stopping experiment (paper Sec. 4.1) on
one drive, planned by the rig model before it runs (its defaults, its limits, its time)
and its samples handed to the estimation math (`controller.identification`).

An aborted experiment stops where it is: `finish` hands both loops back to speed control,
the safe stop does the rest, and the figures say `identified: false`.
"""

from __future__ import annotations

import math
from array import array
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator
from pydantic_core import PydanticCustomError

from tribo.controller.identification import SpeedCurve, identify_drive
from tribo.controller.model import RigModel
from tribo.controller.steps.base import Step, StepContext, StepFailed, require_lifted
from tribo.controller.steps.family import RunPlan, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    StepModel,
    context_model,
    context_rig,
    rig_limit,
)
from tribo.controller.strict import fmt
from tribo.controller.units import MS_PER_S, RPM_TO_RAD_S
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["DRIVE_DEFAULTS", "IDENTIFY_DRIVE", "IdentifyDrive", "IdentifyDriveStep",
           "drive_accelerations", "drive_experiment_plan"]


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


STILL_SHARE = 0.02
"""A drive counts as at rest below this share of the experiment's lower speed (chosen)."""

STILL_PERIODS = 10
"""... for this many periods in a row (chosen: 20 ms)."""

PARK_TOLERANCE_MM = 0.01
"""The vertical carrier is parked back when within this of where the step started, mm."""

STALL_PROGRESS = 0.02
"""In the start and the coast, the speed must move on towards the phase's end by this share
of the speed range within each stall window (chosen) ..."""

STALL_MIN_S = 0.2
"""... the window being as long as the whole phase by the rig model's least acceleration,
at least this, s (chosen: the truth may be fifty times slower than the model before a
drive that still moves is taken for one that levelled off)."""

PARK_LAGS = 4.0
"""The carrier's return is a position P loop of time constant PARK_LAGS T_ew over the speed
loop: critically damped, so it does not overshoot towards the disk (chosen)."""


def _release_torque_modes(ctx: StepContext) -> None:
    """Hand a loop left in torque mode back to speed control at standstill."""
    if ctx.vertical.mode == "torque":
        ctx.vertical.set_speed_mode(0.0)
    if ctx.disk.torque_ref_nm is not None:
        ctx.set_disk_rpm(0.0)


class IdentifyDrive(Step):
    """The starting and stopping experiment (17)-(18) on one drive, `repeats` times:

    stopping (speed control to rest) -> rest (zero torque) -> start (the torque step, until
    the speed passes the range's top) -> coast (zero torque, until below its bottom) ->
    braking (speed control to rest) -> for the vertical axis, return (back to where it
    started, in speed control) -> the next cycle, or the estimates. The vertical carrier is
    watched every period: the experiment fails, braking, before the carrier could leave the
    travel the step was given.
    """

    kind = "identify_drive"

    def __init__(self, spec: IdentifyDriveStep) -> None:
        super().__init__()
        self.spec = spec
        self.vertical_axis = spec.axis == "vertical"
        self.sign = float(spec.direction)
        self.low, self.high = spec.speed_low_rad_s, spec.speed_high_rad_s
        self.still_rad_s = STILL_SHARE * self.low
        self.phase = "stopping"
        self.cycle = 0
        self._still = 0
        self._phase_t0 = 0.0
        self._t = array("d")
        self._w = array("d")
        self.starts: list[SpeedCurve] = []
        self.stops: list[SpeedCurve] = []
        self._home_rad = 0.0
        self._limit_rad = -math.inf
        self._brake_rad_s2 = math.inf
        self._margin_rad = 0.0
        self._peak_rise_mm = 0.0
        self._stall_s = {"start": math.inf, "coast": math.inf}
        self._best_rad_s = 0.0  # the phase's fastest (start) or slowest (coast) speed so far
        self._best_t = 0.0
        self._complete = False
        self.result = None

    # --- the axis -----------------------------------------------------------------------
    def _speed(self, ctx: StepContext) -> float:
        """The motor speed in the experiment's direction, rad/s."""
        m = ctx.meas
        return self.sign * (m.vertical_speed_rad_s if self.vertical_axis
                            else m.disk_motor_speed_rad_s)

    def _torque(self, ctx: StepContext, torque_nm: float) -> None:
        if self.vertical_axis:
            ctx.vertical.set_torque_mode(self.sign * torque_nm)
        else:
            ctx.disk.set_torque_mode(self.sign * torque_nm)

    def _speed_control(self, ctx: StepContext, speed_rad_s: float = 0.0) -> None:
        if self.vertical_axis:
            ctx.vertical.set_speed_mode(speed_rad_s)
        else:
            ctx.set_disk_rpm(speed_rad_s / RPM)

    def _enter(self, ctx: StepContext, phase: str) -> None:
        self.phase = phase
        self._phase_t0 = ctx.t_s
        self._best_rad_s = 0.0 if phase == "start" else math.inf
        self._best_t = ctx.t_s
        self._still = 0
        self._t = array("d")
        self._w = array("d")

    def _is_still(self, w: float) -> bool:
        self._still = self._still + 1 if abs(w) < self.still_rad_s else 0
        return self._still >= STILL_PERIODS

    # --- the step -----------------------------------------------------------------------
    def start(self, ctx: StepContext) -> None:
        require_lifted(ctx, f"identify_drive on the {self.spec.axis} axis")
        rig = ctx.rig
        if self.vertical_axis:
            per_mm = rig.vertical.spindle_ratio_rad_per_mm
            self._home_rad = ctx.meas.vertical_angle_rad
            self._limit_rad = self._home_rad - self.spec.travel_mm * per_mm  # away: angle falls
            self._margin_rad = TRAVEL_MARGIN_MM * per_mm
            # braking at a share of the peak torque on twice the model's inertia: the
            # inertia is what this step measures, the model's is nominal until then
            self._brake_rad_s2 = (BRAKE_TORQUE_SHARE * rig.vertical.peak_torque_nm
                                  / (2.0 * rig.vertical.inertia_kgm2))
        a_start, a_coast = drive_accelerations(ctx.rig, self.spec.axis, self.spec.torque_nm,
                                                 self.low, self.high)
        span = self.high * (1.0 + SPEED_OVERRUN)
        self._stall_s = {"start": max(span / a_start, STALL_MIN_S),
                         "coast": max((span - self.low * (1.0 - SPEED_OVERRUN)) / a_coast,
                                      STALL_MIN_S)}
        self._speed_control(ctx)
        self._enter(ctx, "stopping")

    def _watch_progress(self, ctx: StepContext, w: float) -> None:
        """Fail, the drive back in speed control, when the start or the coast no longer
        moves towards its end: the rig's friction is not the model's (the drive levelled
        off short of the range's top, or coasts on without slowing)."""
        phase = self.phase
        step = STALL_PROGRESS * (self.high - self.low)
        if (w > self._best_rad_s + step) if phase == "start" else (w < self._best_rad_s - step):
            self._best_rad_s, self._best_t = w, ctx.t_s
            return
        if ctx.t_s - self._best_t <= self._stall_s[phase]:
            return
        if phase == "start":
            raise StepFailed(
                f"the {self.spec.axis} drive levelled off at {w:.4g} rad/s under torque_nm = "
                f"{self.spec.torque_nm:g} N m, short of speed_high_rad_s = {self.high:g} rad/s "
                "(and its overrun): its friction is more than the rig model's; lower "
                "speed_high_rad_s or raise torque_nm")
        raise StepFailed(
            f"the {self.spec.axis} drive coasts on at {w:.4g} rad/s without slowing towards "
            f"speed_low_rad_s = {self.low:g} rad/s: its friction is less than the rig "
            "model's; raise speed_low_rad_s")

    def update(self, ctx: StepContext) -> bool:
        if self.elapsed_s > self.spec.timeout_s:
            raise StepFailed(f"the {self.spec.axis} experiment did not end within timeout_s "
                             f"= {self.spec.timeout_s:g} s (phase {self.phase})")
        m = ctx.meas
        if not m.normal_force_n < ctx.ctrl.contact_threshold_n:
            raise StepFailed(f"the load cell read {m.normal_force_n:.1f} N during the "
                             f"{self.spec.axis} experiment: the specimen must stay lifted")
        w = self._speed(ctx)
        if self.vertical_axis:
            self._watch_travel(ctx, w)
        phase = self.phase
        if phase == "stopping":
            if self._is_still(w):
                self._torque(ctx, 0.0)
                self._enter(ctx, "rest")
        elif phase == "rest":
            if ctx.t_s - self._phase_t0 >= DRIVE_REST_S - 1e-9:
                self._torque(ctx, self.spec.torque_nm)  # written this period, at ctx.t_s
                self._enter(ctx, "start")
                self._record(ctx, w)
        elif phase == "start":
            self._record(ctx, w)
            self._watch_progress(ctx, w)
            if w > self.high * (1.0 + SPEED_OVERRUN):
                self.starts.append(self._curve(self.spec.torque_nm))
                self._torque(ctx, 0.0)
                self._enter(ctx, "coast")
                self._record(ctx, w)
        elif phase == "coast":
            self._record(ctx, w)
            self._watch_progress(ctx, w)
            if w < self.low * (1.0 - SPEED_OVERRUN):
                self.stops.append(self._curve(0.0))
                self._speed_control(ctx)
                self._enter(ctx, "braking")
        elif phase == "braking":
            if self._is_still(w):
                if self.vertical_axis:
                    self._enter(ctx, "return")
                else:
                    return self._cycle_done(ctx)
        elif phase == "return":
            return self._park(ctx)
        return False

    def _record(self, ctx: StepContext, w: float) -> None:
        self._t.append(ctx.t_s - self._phase_t0)
        self._w.append(w)

    def _curve(self, torque_nm: float) -> SpeedCurve:
        return SpeedCurve(np.array(self._t), np.array(self._w), torque_nm)

    def _watch_travel(self, ctx: StepContext, w: float) -> None:
        """Fail, braking, before the carrier could pass the end of its travel."""
        angle = ctx.meas.vertical_angle_rad
        rise_mm = (self._home_rad - angle) / ctx.rig.vertical.spindle_ratio_rad_per_mm
        self._peak_rise_mm = max(self._peak_rise_mm, rise_mm)
        if self.phase not in ("start", "coast"):
            return
        braking = w * w / (2.0 * self._brake_rad_s2) if w > 0.0 else 0.0
        if angle - braking - self._margin_rad <= self._limit_rad:
            raise StepFailed(
                f"the carrier would leave travel_mm = {self.spec.travel_mm:g} mm above where "
                f"the experiment started ({rise_mm:.2f} mm up at {w:.1f} rad/s): the "
                "experiment was stopped; lower speed_high_rad_s or raise torque_nm")

    def _park(self, ctx: StepContext) -> bool:
        """Back to where the step started: a critically damped position loop over the
        speed loop, at most return_speed_rpm."""
        error = self._home_rad - ctx.meas.vertical_angle_rad
        limit = self.spec.return_speed_rpm * RPM
        ref = error / (PARK_LAGS * ctx.tuning.t_e_omega_s)
        ctx.vertical.set_speed_mode(max(-limit, min(limit, ref)))
        tolerance = PARK_TOLERANCE_MM * ctx.rig.vertical.spindle_ratio_rad_per_mm
        if abs(error) < tolerance and self._is_still(self._speed(ctx)):
            ctx.vertical.set_speed_mode(0.0)
            return self._cycle_done(ctx)
        return False

    def _cycle_done(self, ctx: StepContext) -> bool:
        self.cycle += 1
        if self.cycle < self.spec.repeats:
            self._enter(ctx, "stopping")
            return False
        try:
            self.result = identify_drive(self.starts, self.stops, (self.low, self.high),
                                         ctx.period_s, self._lag_guess(ctx))
        except ValueError as exc:
            raise StepFailed(f"{self.spec.axis} identification: {exc}") from None
        self._complete = True
        return True

    def _lag_guess(self, ctx: StepContext) -> float:
        part = ctx.rig.vertical if self.vertical_axis else ctx.rig.disk
        return part.torque_lag_s

    def finish(self, ctx: StepContext) -> None:
        _release_torque_modes(ctx)
        base = {"axis": self.spec.axis, "identified": self._complete,
                "torque_step_nm": self.spec.torque_nm, "direction": int(self.sign),
                "cycles_done": self.cycle}
        if self.vertical_axis:
            base["carrier_rise_mm"] = self._peak_rise_mm
        if not self._complete:
            base["phase"] = self.phase
            self.figures = base
            return
        result = self.result
        self.figures = {**base, **result.figures()}
        self.plot = result.plot
        ctx.emit("drive_identified", f"{self.spec.axis} drive: J = {result.inertia_kgm2:.4g} "
                 f"kg m^2, M_c = {result.coulomb_torque_nm:.4g} N m, T_m = "
                 f"{result.torque_lag_s * MS_PER_S:.2f} ms", axis=self.spec.axis)


def _plan(step: IdentifyDriveStep, plan: RunPlan) -> None:
    """The experiment as the rig's nominal model predicts it."""
    plan.add(drive_experiment_plan(step, plan.model)[0])


IDENTIFY_DRIVE = StepFamily(IdentifyDriveStep, IdentifyDrive, "identify_drive", _plan,
                            StepTraits(needs_lifted=True))
