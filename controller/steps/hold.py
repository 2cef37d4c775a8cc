"""The hold step: every reference kept as it is for a time. Its schema, estimate and family;
its state machine is `hold_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from tribo.controller.steps.family import RunPlan, StepFamily
from tribo.controller.steps.schema import MAX_STEP_DURATION_S, StepModel

__all__ = ["HOLD", "HoldStep"]


class HoldStep(StepModel):
    """Keep every reference as it is for `duration_s`."""

    type: Literal["hold"] = Field("hold", description="step type tag")
    duration_s: float = Field(
        ..., gt=0, le=MAX_STEP_DURATION_S, description="step duration, s (at most one day)"
    )


def _plan(step: HoldStep, plan: RunPlan) -> None:
    plan.add(step.duration_s)


HOLD = StepFamily(HoldStep, "hold_run:Hold", "hold", _plan)
