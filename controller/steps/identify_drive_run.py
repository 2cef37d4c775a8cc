"""The identify_drive step's state machine: the drive starting and stopping experiment (paper
Sec. 4.1) on one drive, its samples handed to the estimation math
(`controller.identification`). Its schema, its plan by the rig model and its family are
`identify_drive`'s; this module is imported only when a run builds one
(`registry.behaviour`).

An aborted experiment stops where it is: `finish` hands both loops back to speed control,
the safe stop does the rest, and the figures say `identified: false`.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from tribo.controller.identification import SpeedCurve, identify_drive
from tribo.controller.lifecycle import EventKind
from tribo.controller.steps.base import Step, StepContext, StepFailed, require_lifted
from tribo.controller.steps.identify_drive import (
    BRAKE_TORQUE_SHARE,
    DRIVE_REST_S,
    SPEED_OVERRUN,
    TRAVEL_MARGIN_MM,
    IdentifyDriveStep,
    drive_accelerations,
)
from tribo.controller.units import MS_PER_S
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["IdentifyDrive"]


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
        ctx.emit(EventKind.DRIVE_IDENTIFIED,
                 f"{self.spec.axis} drive: J = {result.inertia_kgm2:.4g} kg m^2, "
                 f"M_c = {result.coulomb_torque_nm:.4g} N m, "
                 f"T_m = {result.torque_lag_s * MS_PER_S:.2f} ms", axis=self.spec.axis)
