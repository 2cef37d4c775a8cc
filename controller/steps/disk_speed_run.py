"""The disk_speed step's state machine: the disk at a constant speed (after an optional ramp),
with the figures of its response, its steady part and the friction it slid with. Its schema
and family are `disk_speed`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

from tribo.controller.steps.base import StepContext, TimedStep
from tribo.controller.steps.disk_speed import DiskSpeedStep
from tribo.controller.steps.figures import (
    RiseTimer,
    SlidingFigures,
    SpeedFigures,
    ramp_disk,
    steady_from_s,
)
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["DiskSpeed"]


class DiskSpeed(TimedStep):
    """Constant disk speed (after an optional ramp); the force loop keeps its reference."""

    kind = "disk_speed"

    def __init__(self, spec: DiskSpeedStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        # plain copies of what every period reads: a pydantic field costs four times more
        self._rpm = spec.rpm
        self._ramp_s = spec.ramp_s
        self._steady_from_s = 0.0
        self._from = 0.0
        self._rise: RiseTimer | None = None
        self._steady = SpeedFigures()
        self._sliding = SlidingFigures()

    def start(self, ctx: StepContext) -> None:
        self._from = ctx.disk_ref_rpm
        self._steady_from_s = steady_from_s(ctx, self._ramp_s)
        self._rise = RiseTimer(ctx.meas.disk_speed_rad_s / RPM, self._rpm)
        self._sliding.begin(ctx)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp_disk(ctx, self._from, self._rpm, self.elapsed_s, self._ramp_s)

    def update(self, ctx: StepContext) -> bool:
        self._rise.add(self.elapsed_s, ctx.meas.disk_speed_rad_s / RPM)
        steady = self.elapsed_s >= self._steady_from_s
        if steady:
            self._steady.add(ctx)
        self._sliding.add(ctx, steady)
        self._apply(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        rise = self._rise
        self.figures = {
            "disk_speed_ref_rpm": self.spec.rpm,
            "rise_time_90_s": rise.rise_time_s if rise else None,
            "overshoot_rpm": rise.overshoot() if rise else None,
            **self._steady.as_dict(),
            **self._sliding.as_dict(),
        }
        self.plot = self._sliding.plot()
