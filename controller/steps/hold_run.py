"""The hold step's state machine: every reference kept as it is for a time. Its schema and
family are `hold`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

from tribo.controller.steps.base import StepContext, TimedStep
from tribo.controller.steps.figures import SpeedFigures
from tribo.controller.steps.hold import HoldStep

__all__ = ["Hold"]


class Hold(TimedStep):
    kind = "hold"

    def __init__(self, spec: HoldStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._steady = SpeedFigures()

    def update(self, ctx: StepContext) -> bool:
        self._steady.add(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        self.figures = self._steady.as_dict()
