"""The record_profile step's state machine: the disk's surface profile recorded at low speed
under force control, for the disk-unevenness feedforward. Its schema and family are
`record_profile`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

from array import array

from tribo.controller.feedforward import DiskProfile
from tribo.controller.lifecycle import EventKind
from tribo.controller.steps.base import Step, StepContext, StepFailed
from tribo.controller.steps.record_profile import RecordProfileStep
from tribo.controller.units import S_PER_MIN, TWO_PI

__all__ = ["RecordProfile"]


class RecordProfile(Step):
    """Record the disk profile (vertical motor angle against disk angle) at low disk speed
    under force control, as the paper does at 1.6 rpm (Fig. 2)."""

    kind = "record_profile"

    def __init__(self, spec: RecordProfileStep) -> None:
        super().__init__()
        self.spec = spec
        self._previous_rpm = 0.0
        self._recording = False
        self._start_angle = 0.0
        self._disk = array("d")
        self._vertical = array("d")
        self._turns_rad = spec.revolutions * TWO_PI
        # half as long again as the revolutions take at the step's speed, and the spin-up
        self._timeout_s = 1.5 * spec.revolutions * S_PER_MIN / spec.rpm + 2.0
        self.profile: DiskProfile | None = None

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("profile recording with the specimen lifted")
        self._previous_rpm = ctx.disk_ref_rpm
        ctx.vertical.feedforward = None  # record the raw surface, never the compensated one
        ctx.set_disk_rpm(self.spec.rpm)

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        if not self._recording:
            if self.elapsed_s >= 0.5:  # spin-up of the disk and the force loop's transient
                self._recording = True
                self._start_angle = m.disk_angle_rad
            return False
        self._disk.append(m.disk_angle_rad)
        self._vertical.append(m.vertical_angle_rad)
        if self.elapsed_s > self._timeout_s:  # a disk that does not turn (a jam)
            raise StepFailed(f"the disk did not turn {self.spec.revolutions:g} revolutions "
                             f"within {self._timeout_s:.3g} s (1.5 times their time at "
                             f"{self.spec.rpm:g} rpm, and 2 s)")
        return m.disk_angle_rad - self._start_angle >= self._turns_rad

    def finish(self, ctx: StepContext) -> None:
        ctx.set_disk_rpm(self._previous_rpm)
        if len(self._disk) < 2:
            return
        try:
            self.profile = DiskProfile.from_samples(
                self._disk, self._vertical, ctx.spindle_ratio_rad_per_m
            )
        except ValueError as exc:
            self.figures = {"profile_error": str(exc)}
            return
        ctx.profile = self.profile
        if ctx.ctrl.feedforward:
            ctx.attach_feedforward(self.profile)
        heights = self.profile.surface_height_um
        self.figures = {
            "samples": len(self._disk),
            "revolutions": (self._disk[-1] - self._disk[0]) / TWO_PI,
            "profile_p2p_um": max(heights) - min(heights),
        }
        ctx.emit(EventKind.PROFILE_RECORDED,
                 f"disk profile recorded, {max(heights) - min(heights):.1f} um peak to peak")
