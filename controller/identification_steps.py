"""Commissioning steps: tare, drive identification and loading curve (paper Sec. 4.1).

Each is a state machine like the other steps (`controller.steps`): it commands the loops
through the `StepContext` once a period, records what it needs, and on its last period
hands the samples to the pure estimation math (`controller.identification`). A step that
is aborted (operator, emergency stop, a limit) stops where it is: `finish` hands both loops
back to speed control, the safe stop does the rest, and the figures say `identified: false`.
The commissioning recipe every rig is identified with is defined here, once
(`commissioning_recipe`; `examples/commissioning.json` is it written out).
"""

from __future__ import annotations

import copy
import math
from array import array

import numpy as np

from tribo.controller import recipe as r
from tribo.controller.config import ControllerConfig
from tribo.controller.identification import (
    SpeedCurve,
    fit_loading_curve,
    identify_drive,
)
from tribo.controller.model import RigModel
from tribo.controller.steps import Step, StepContext, StepFailed, TimedStep
from tribo.controller.units import MM_PER_M, MS_PER_S
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["IDENTIFICATION_STEPS", "IdentifyDrive", "LoadingCurve", "Tare",
           "commissioning_recipe"]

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


def _require_lifted(ctx: StepContext, kind: str) -> None:
    if ctx.in_contact or not ctx.meas.normal_force_n < ctx.ctrl.contact_threshold_n:
        raise StepFailed(f"{kind} needs the specimen lifted, and it is in contact")


class Tare(TimedStep):
    """Average both load-cell channels with the specimen lifted; the run removes the means
    (the raw zeros: the reading plus the offsets removed so far) from then on."""

    kind = "tare"

    def __init__(self, spec: r.TareStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._n = 0
        self._sum = [0.0, 0.0]
        self._sum_sq = 0.0
        self._complete = False

    def start(self, ctx: StepContext) -> None:
        _require_lifted(ctx, "tare")
        ctx.vertical.set_speed_mode(0.0)  # the carrier held still, off the disk

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        if not m.normal_force_n < ctx.ctrl.contact_threshold_n:
            raise StepFailed(f"the load cell read {m.normal_force_n:.1f} N during the tare: "
                             "the specimen must not touch the disk")
        normal = m.normal_force_n + ctx.load_cell_offsets_n[0]
        self._n += 1
        self._sum[0] += normal
        self._sum[1] += m.tangential_force_n + ctx.load_cell_offsets_n[1]
        self._sum_sq += normal * normal
        self._complete = self.done(ctx)
        return self._complete

    def finish(self, ctx: StepContext) -> None:
        if not (self._complete and self._n):
            self.figures = {"identified": False, "samples": self._n}
            return
        n = self._n
        normal, tangential = self._sum[0] / n, self._sum[1] / n
        noise = math.sqrt(max(self._sum_sq / n - normal * normal, 0.0))
        previous = ctx.load_cell_offsets_n
        ctx.set_load_cell_offsets(normal, tangential)
        self.figures = {"identified": True, "normal_offset_n": normal,
                        "tangential_offset_n": tangential, "normal_noise_rms_n": noise,
                        "normal_offset_change_n": normal - previous[0],
                        "tangential_offset_change_n": tangential - previous[1], "samples": n}
        ctx.emit("tare", f"load cell tared: normal {normal:+.3f} N, tangential "
                 f"{tangential:+.3f} N", normal_offset_n=normal, tangential_offset_n=tangential)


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

    def __init__(self, spec: r.IdentifyDriveStep) -> None:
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
        _require_lifted(ctx, f"identify_drive on the {self.spec.axis} axis")
        rig = ctx.rig
        if self.vertical_axis:
            per_mm = rig.vertical.spindle_ratio_rad_per_mm
            self._home_rad = ctx.meas.vertical_angle_rad
            self._limit_rad = self._home_rad - self.spec.travel_mm * per_mm  # away: angle falls
            self._margin_rad = r.TRAVEL_MARGIN_MM * per_mm
            # braking at a share of the peak torque on twice the model's inertia: the
            # inertia is what this step measures, the model's is nominal until then
            self._brake_rad_s2 = (r.BRAKE_TORQUE_SHARE * rig.vertical.peak_torque_nm
                                  / (2.0 * rig.vertical.inertia_kgm2))
        a_start, a_coast = r.drive_accelerations(ctx.rig, self.spec.axis, self.spec.torque_nm,
                                                 self.low, self.high)
        span = self.high * (1.0 + r.SPEED_OVERRUN)
        self._stall_s = {"start": max(span / a_start, STALL_MIN_S),
                         "coast": max((span - self.low * (1.0 - r.SPEED_OVERRUN)) / a_coast,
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
            if ctx.t_s - self._phase_t0 >= r.DRIVE_REST_S - 1e-9:
                self._torque(ctx, self.spec.torque_nm)  # written this period, at ctx.t_s
                self._enter(ctx, "start")
                self._record(ctx, w)
        elif phase == "start":
            self._record(ctx, w)
            self._watch_progress(ctx, w)
            if w > self.high * (1.0 + r.SPEED_OVERRUN):
                self.starts.append(self._curve(self.spec.torque_nm))
                self._torque(ctx, 0.0)
                self._enter(ctx, "coast")
                self._record(ctx, w)
        elif phase == "coast":
            self._record(ctx, w)
            self._watch_progress(ctx, w)
            if w < self.low * (1.0 - r.SPEED_OVERRUN):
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


class LoadingCurve(Step):
    """Press slowly to max_force_n in speed control and release to the force held before,
    recording the force against the carrier travel the motor encoder gives; the stiffness
    is the slope over the upper part. Ends back in force control at the force it found."""

    kind = "loading_curve"

    def __init__(self, spec: r.LoadingCurveStep) -> None:
        super().__init__()
        self.spec = spec
        self.phase = "loading"
        self._speed_rad_s = 0.0
        self._speed_mm_s = 0.0
        self._from_n = 0.0
        self._x = {"loading": array("d"), "unloading": array("d")}
        self._f = {"loading": array("d"), "unloading": array("d")}
        self._peak_n = 0.0
        self._complete = False
        self.fit = None

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("loading_curve with the specimen lifted")
        self._from_n = ctx.force_ref_n
        if self.spec.speed_mm_s is not None:
            self._speed_mm_s = self.spec.speed_mm_s
        else:  # from zero to the top force in LOADING_PRESS_S at the model's stiffness
            self._speed_mm_s = (self.spec.max_force_n / ctx.rig.effective_stiffness_n_per_m
                                / r.LOADING_PRESS_S * MM_PER_M)
        self._speed_rad_s = self._speed_mm_s * ctx.rig.vertical.spindle_ratio_rad_per_mm
        ctx.vertical.set_speed_mode(self._speed_rad_s)  # towards the disk: force feedback off

    def update(self, ctx: StepContext) -> bool:
        if self.elapsed_s > self.spec.timeout_s:
            raise StepFailed(f"the loading curve did not end within timeout_s = "
                             f"{self.spec.timeout_s:g} s ({self.phase})")
        m = ctx.meas
        f = m.normal_force_n
        if not f >= ctx.ctrl.contact_threshold_n:
            raise StepFailed(f"contact lost during the loading curve ({f:.1f} N)")
        self._peak_n = max(self._peak_n, f)
        self._x[self.phase].append(m.vertical_angle_rad / ctx.spindle_ratio_rad_per_m)
        self._f[self.phase].append(f)
        if self.phase == "loading":
            if f >= self.spec.max_force_n:
                ctx.vertical.set_speed_mode(-self._speed_rad_s)
                self.phase = "unloading"
            return False
        if f <= self._from_n:
            ctx.vertical.set_force_mode(ctx.force_ref_n)
            lo = self.spec.fit_from_fraction * self.spec.max_force_n
            try:
                self.fit = fit_loading_curve(self._x["loading"], self._f["loading"],
                                             self._x["unloading"], self._f["unloading"],
                                             (lo, 0.95 * self.spec.max_force_n))
            except ValueError as exc:
                raise StepFailed(f"loading curve: {exc}") from None
            self._complete = True
            return True
        return False

    def finish(self, ctx: StepContext) -> None:
        if not self._complete and ctx.vertical.mode == "speed":
            ctx.vertical.set_speed_mode(0.0)  # aborted: stop pressing; the safe stop lifts
        base = {"identified": self._complete, "suspension_fitted": ctx.rig.suspension_fitted,
                "speed_mm_s": self._speed_mm_s, "peak_force_n": self._peak_n}
        if not self._complete:
            self.figures = {**base, "phase": self.phase}
            return
        self.figures = {**base, **self.fit.figures()}
        self.plot = self.fit.plot
        ctx.emit("stiffness_identified", f"vertical stiffness c = "
                 f"{self.fit.stiffness_n_per_m:.4g} N/m")


IDENTIFICATION_STEPS: dict[str, type[Step]] = {
    "tare": Tare,
    "identify_drive": IdentifyDrive,
    "loading_curve": LoadingCurve,
}
"""The step classes by recipe type tag (`controller.steps.build_step` adds them)."""


_COMMISSIONING = {
    "name": "commissioning",
    "steps": [
        {"type": "tare", "duration_s": 0.5},
        {"type": "identify_drive", "axis": "disk"},
        {"type": "identify_drive", "axis": "vertical"},
        {"type": "touchdown", "force_n": 50, "lowering_speed_rpm": 100},
        {"type": "loading_curve", "max_force_n": 200},
        {"type": "lift_off"},
    ],
}


COMMISSIONING_SPEED_SHARE = 0.9
"""On a motor too slow for an experiment's default speed range, the commissioning recipe
ends the range's overrun at this share of the rated speed (chosen)."""

COMMISSIONING_TORQUE_COULOMBS = 2.5
"""... and on a drive whose model Coulomb torque the default torque step does not exceed
enough, it steps by this many Coulomb torques (the step needs at least two; chosen)."""


def _fit_drive(step: dict, model: RigModel) -> None:
    """An identify_drive step's torque and speed range put within what the rig model
    allows, where its defaults are not (the reference rig's values are left unwritten)."""
    d = r.DRIVE_DEFAULTS[step["axis"]]
    part = model.vertical if step["axis"] == "vertical" else model.disk
    peak, mc, b = part.peak_torque_nm, part.coulomb_torque_nm, part.viscous_nm_s_per_rad
    torque = min(max(d["torque_nm"], COMMISSIONING_TORQUE_COULOMBS * mc), peak)
    high = min(d["speed_high_rad_s"], COMMISSIONING_SPEED_SHARE * part.rated_speed_rpm * RPM
               / (1.0 + r.SPEED_OVERRUN))
    if b > 0.0:  # half the torque step left to accelerate at the top of the range
        high = min(high, 0.5 * (torque - mc) / b / (1.0 + r.SPEED_OVERRUN))
    if torque != d["torque_nm"]:
        step["torque_nm"] = torque
    if high != d["speed_high_rad_s"] and high > 0.0:
        step["speed_high_rad_s"] = high
        step["speed_low_rad_s"] = d["speed_low_rad_s"] * high / d["speed_high_rad_s"]


def commissioning_recipe(model: RigModel | None = None) -> dict:
    """The recipe that commissions a rig (`tribo identify`, `examples/commissioning.json`):
    tare with the specimen lifted, identify the disk drive and the vertical drive, touch
    down at 50 N, the loading curve up to 200 N, lift off. A fresh copy on every call.

    With the rig model `model` that will run it, the values the model refuses are put
    within its limits: a motor too slow for a default speed range gets the range scaled
    down, a drive with more Coulomb friction than the default torque step suits a larger
    step, a load cell with a normal range under 400 N a loading curve to half its range
    (and the touchdown force a quarter of that, at least 1.2 times the contact
    threshold), a vertical motor slower than 100 rpm its
    rated speed to lower at. On the reference rig it is the recipe above, unchanged."""
    recipe = copy.deepcopy(_COMMISSIONING)
    if model is None:
        return recipe
    steps = recipe["steps"]
    for step in steps:
        if step["type"] == "identify_drive":
            _fit_drive(step, model)
        elif step["type"] == "touchdown":
            step["lowering_speed_rpm"] = min(step["lowering_speed_rpm"],
                                             model.vertical.rated_speed_rpm)
    loading = next(s for s in steps if s["type"] == "loading_curve")
    top = 0.5 * model.load_cell.normal_range_n
    if loading["max_force_n"] > top:
        loading["max_force_n"] = top
        touchdown = next(s for s in steps if s["type"] == "touchdown")
        floor = r.LOADING_CONTACT_MARGIN * ControllerConfig().contact_threshold_n
        touchdown["force_n"] = min(touchdown["force_n"], max(top / 4.0, floor))
    return recipe
