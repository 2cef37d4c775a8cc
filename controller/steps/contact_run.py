"""The contact steps' state machines: touchdown (makes the contact), lift_off and the safe
stop that ends every run (break it), tare (zeroes the load cell with the specimen lifted).
Their schemas, rules and families are `contact`'s; this module is imported only when a run
builds one (`registry.behaviour`)."""

from __future__ import annotations

import math

from tribo.controller.axes import DISK, LOAD_CELL, VERTICAL, VERTICAL_ENCODER
from tribo.controller.lifecycle import EventKind
from tribo.controller.steps.base import Step, StepContext, StepFailed, TimedStep, require_lifted
from tribo.controller.steps.contact import (
    LIFT_OFF_SPEED_RPM,
    SAFE_STOP,
    LiftOffStep,
    TareStep,
    TouchdownStep,
)
from tribo.controller.units import M_PER_MM, MM_PER_M
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["Lift", "SafeStop", "Tare", "Touchdown"]


class Touchdown(Step):
    """Fig. 8: lower fast in speed mode with the disk held, detect contact by a force
    threshold, stop (or briefly reverse) for 2 T_ew, then hand over to force control; done
    once the force has stayed within the settle band for the settle time."""

    kind = "touchdown"

    def __init__(self, spec: TouchdownStep) -> None:
        super().__init__()
        self.spec = spec
        self.phase = "lowering"
        self._phase_s = 0.0
        self._in_band_since: float | None = None
        self.contact_s: float | None = None
        self.peak_n = 0.0

    def start(self, ctx: StepContext) -> None:
        if ctx.in_contact:
            raise StepFailed("touchdown while the specimen is already in contact")
        ctx.set_disk_rpm(0.0)
        ctx.force_ref_n = self.spec.force_n
        ctx.vertical.set_speed_mode(self.spec.lowering_speed_rpm * RPM)

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        f = m.normal_force_n
        if self.contact_s is not None and f > self.peak_n:
            self.peak_n = f
        self._phase_s += ctx.period_s
        if self.phase == "lowering":
            if f >= ctx.ctrl.contact_threshold_n:
                self.contact_s = self.elapsed_s
                self.peak_n = f
                ctx.in_contact = True
                ctx.contact_angle_rad = m.vertical_angle_rad
                ctx.emit(EventKind.TOUCHDOWN, f"contact detected at {f:.1f} N", force_n=f)
                w = self.spec.lowering_speed_rpm * RPM
                ctx.vertical.set_speed_mode(-w if self.spec.speed_reversal else 0.0)
                self.phase = "stopping"
                self._phase_s = 0.0
            elif self.elapsed_s >= self.spec.timeout_s:
                raise StepFailed(f"no contact within timeout_s = {self.spec.timeout_s} s")
            return False
        if self.phase == "stopping":
            if self._phase_s >= 2.0 * ctx.tuning.t_e_omega_s - 1e-12:
                ctx.vertical.set_force_mode(self.spec.force_n)
                self.phase = "force"
                self._phase_s = 0.0
            return False
        if abs(f - self.spec.force_n) <= ctx.ctrl.settle_band_n:
            if self._in_band_since is None:
                self._in_band_since = self.elapsed_s
            if self.elapsed_s - self._in_band_since >= ctx.ctrl.settle_time_s:
                return True
        else:
            self._in_band_since = None
        if self.elapsed_s >= self.spec.timeout_s:
            raise StepFailed(f"force did not settle within timeout_s = {self.spec.timeout_s} s")
        return False

    def finish(self, ctx: StepContext) -> None:
        settled = None
        if self._in_band_since is not None and self.contact_s is not None:
            settled = self._in_band_since - self.contact_s
        self.figures = {
            "force_ref_n": self.spec.force_n,
            "contact_time_s": self.contact_s,
            "peak_force_n": self.peak_n if self.contact_s is not None else None,
            "overshoot_n": max(0.0, self.peak_n - self.spec.force_n)
            if self.contact_s is not None else None,
            "settling_time_s": settled,
        }


FORCE_LIFT_S = 1.0
"""The longest pull of a lift by force: a motor that makes no torque cannot lift (chosen)."""

FORCE_BRAKE_S = 0.03
"""The shortest pull of a lift by force: the peak torque stops the reference rig's vertical
motor from its rated speed in 0.08 s, from a run-away of 1500 rpm (a blind speed loop's
50 ms) in 0.02 s (chosen)."""

DISK_STILL_PERIODS = 25
"""The safe stop counts the disk stopped after this many periods at rest (chosen: 50 ms)."""


class Lift(Step):
    """Raise the specimen to lift_height_mm above where it touched (or back to the start)."""

    kind = "lift_off"
    lift_speed_rpm = LIFT_OFF_SPEED_RPM
    stop_disk = False

    def __init__(self, spec: LiftOffStep | None = None) -> None:
        super().__init__()
        self._target_rad = 0.0
        self._stopped_s: float | None = None
        self._still_periods = 0
        self.lift = True  # False: the vertical axis is switched off, nothing to lift with
        self.by_position = False  # True: the load cell failed; lifted means at the target
        self.by_force = False  # True: the vertical encoder failed; lift until the cell is free
        self._pull_s = 0.0

    def start(self, ctx: StepContext) -> None:
        lift = ctx.rig.vertical.lift_height_mm * M_PER_MM * ctx.spindle_ratio_rad_per_m
        contact = ctx.contact_angle_rad
        self._target_rad = max(0.0, contact - lift) if contact is not None else 0.0
        ctx.force_ref_n = 0.0
        if self.stop_disk:
            ctx.set_disk_rpm(0.0)
        if self.by_force:  # no encoder to go by: `_lift_by_force` from the first update
            return
        if ctx.meas.vertical_angle_rad > self._target_rad:
            ctx.vertical.set_speed_mode(-self.lift_speed_rpm * RPM)
        else:
            ctx.vertical.set_speed_mode(0.0)
            self._stopped_s = 0.0

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        if self.by_force:
            self._lift_by_force(ctx)
        elif self._stopped_s is None and (m.vertical_angle_rad <= self._target_rad
                                          or not self.lift):
            ctx.vertical.set_speed_mode(0.0)
            self._stopped_s = self.elapsed_s
        if ctx.in_contact and (m.normal_force_n < ctx.ctrl.contact_threshold_n
                               or (self.by_position and self._stopped_s is not None)):
            ctx.in_contact = False
        lifted = (self._stopped_s is not None and self.elapsed_s - self._stopped_s >= 0.05
                  and (not ctx.in_contact or not self.lift))
        # the disk still for a while: a braking that swings through zero is not at rest
        if not self.stop_disk or abs(m.disk_speed_rad_s) < 0.05 * RPM:
            self._still_periods += 1
        else:
            self._still_periods = 0
        disk_still = self._still_periods >= DISK_STILL_PERIODS
        if self.elapsed_s > 60.0:
            raise StepFailed("lift did not complete within 60 s")
        return lifted and disk_still

    def _lift_by_force(self, ctx: StepContext) -> None:
        """Without the vertical encoder: pull up at the peak torque for FORCE_BRAKE_S (a
        carrier running blind towards the disk is braked) and for as long as the load cell
        reads contact, then no torque (the carrier coasts to rest on its friction); at most
        FORCE_LIFT_S, in case the motor makes no torque."""
        if self._stopped_s is not None:
            return
        if (ctx.meas.normal_force_n >= ctx.ctrl.contact_threshold_n
                or self._pull_s < FORCE_BRAKE_S) and self._pull_s < FORCE_LIFT_S:
            ctx.vertical.set_torque_mode(-ctx.rig.vertical.peak_torque_nm)
            self._pull_s += ctx.period_s
            return
        ctx.vertical.set_torque_mode(0.0)
        self._stopped_s = self.elapsed_s
        self.lift = False  # done with the vertical axis: its drive goes off at the end

    def finish(self, ctx: StepContext) -> None:
        ctx.in_contact = False
        ctx.contact_angle_rad = None
        self.figures = {"carrier_position_mm": ctx.carrier_travel_m * MM_PER_M}


class SafeStop(Lift):
    """The end of every run, completed or aborted: specimen lifted, disk stopped, by the
    paths an interlock trip left trusted (`distrust`)."""

    kind = SAFE_STOP
    stop_disk = True

    @property
    def pulling(self) -> bool:
        """A lift by force is under way."""
        return self.by_force and self._pull_s > 0.0 and self._stopped_s is None

    @property
    def lifted_by_position(self) -> bool:
        """The lift reached its target by the carrier's position (what says the specimen is
        up when the load cell cannot)."""
        return self.lift and self._stopped_s is not None

    def distrust(self, untrusted: frozenset[str]) -> None:
        """Do without what `untrusted` names (`controller.interlocks`): an axis switched
        off is neither lifted nor waited for; without the vertical encoder the specimen is
        pulled up by a torque command until the load cell reads it free; a failed load cell
        is not asked whether the specimen has lifted (the carrier's position says it)."""
        self.lift = VERTICAL not in untrusted and VERTICAL_ENCODER not in untrusted
        # a pull already under way goes on when the load cell fails (saturated by the
        # force it is taking off, as a rule): switched off, nothing would brake the carrier
        by_force = (VERTICAL_ENCODER in untrusted and VERTICAL not in untrusted
                    and (LOAD_CELL not in untrusted or self.pulling))
        if by_force and not self.by_force:  # where the encoder said it was is no longer so
            self._stopped_s = None
        self.by_force = by_force
        self.stop_disk = DISK not in untrusted
        self.by_position = LOAD_CELL in untrusted


class Tare(TimedStep):
    """Average both load-cell channels with the specimen lifted; the run removes the means
    (the raw zeros: the reading plus the offsets removed so far) from then on."""

    kind = "tare"

    def __init__(self, spec: TareStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._n = 0
        self._sum = [0.0, 0.0]
        self._sum_sq = 0.0
        self._complete = False

    def start(self, ctx: StepContext) -> None:
        require_lifted(ctx, "tare")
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
        ctx.emit(EventKind.TARE, f"load cell tared: normal {normal:+.3f} N, tangential "
                 f"{tangential:+.3f} N", normal_offset_n=normal, tangential_offset_n=tangential)
