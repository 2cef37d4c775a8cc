"""The force step's state machine: the normal force reference stepped or ramped to `force_n`,
with the figures of the response. Its schema and family are `force`'s; this module is
imported only when a run builds one (`registry.behaviour`)."""

from __future__ import annotations

from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.figures import ForceStats, RiseTimer
from tribo.controller.steps.force import ForceStep

__all__ = ["ForceChange"]


class ForceChange(TimedStep):
    """A force reference step (or ramp over ramp_s), figures of the response."""

    kind = "force"

    def __init__(self, spec: ForceStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._from = 0.0
        self._rise: RiseTimer | None = None
        self._tail = ForceStats()

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("force step with the specimen lifted")
        self._from = ctx.force_ref_n
        self._rise = RiseTimer(ctx.meas.normal_force_n, self.spec.force_n)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp = self.spec.ramp_s
        if ramp > 0.0 and self.elapsed_s < ramp:
            ref = self._from + (self.spec.force_n - self._from) * self.elapsed_s / ramp
        else:
            ref = self.spec.force_n
        ctx.force_ref_n = ref
        ctx.vertical.set_force_mode(ref)

    def update(self, ctx: StepContext) -> bool:
        f = ctx.meas.normal_force_n
        self._rise.add(self.elapsed_s, f)
        if self.elapsed_s >= 0.5 * self.duration_s:
            self._tail.add(f - self.spec.force_n)
        self._apply(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        rise = self._rise
        self.figures = {
            "force_from_n": self._from,
            "force_ref_n": self.spec.force_n,
            "rise_time_90_s": rise.rise_time_s if rise else None,
            "overshoot_n": rise.overshoot() if rise else None,
            "rms_deviation_n": self._tail.rms(),
        }
