"""The hold step: every reference kept as it is for a time."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from tribo.controller.steps.base import StepContext, TimedStep
from tribo.controller.steps.family import RunPlan, StepFamily
from tribo.controller.steps.figures import SpeedFigures
from tribo.controller.steps.schema import MAX_STEP_DURATION_S, StepModel

__all__ = ["HOLD", "Hold", "HoldStep"]


class HoldStep(StepModel):
    """Keep every reference as it is for `duration_s`."""

    type: Literal["hold"] = Field("hold", description="step type tag")
    duration_s: float = Field(
        ..., gt=0, le=MAX_STEP_DURATION_S, description="step duration, s (at most one day)"
    )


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


def _plan(step: HoldStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


HOLD = StepFamily(HoldStep, Hold, "hold", _plan)
