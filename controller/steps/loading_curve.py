"""The loading_curve step (paper Fig. 4): the vertical stiffness from a slow press to a top
force and back, in speed control. Its schema, rules, estimate and family; its state
machine, which hands the samples to the fit (`controller.identification`), is
`loading_curve_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from tribo.controller.model import RigModel
from tribo.controller.steps.family import RunPlan, SequenceState, StepFamily, StepTraits
from tribo.controller.steps.schema import (
    MAX_STEP_DURATION_S,
    MIN_FORCE_N,
    StepModel,
    check_force,
    context_model,
    rig_limit,
)
from tribo.controller.strict import fmt
from tribo.controller.units import M_PER_MM, MM_PER_M

__all__ = ["LOADING_CONTACT_MARGIN", "LOADING_CURVE", "LoadingCurveStep",
           "loading_curve_duration_s"]


LOADING_CONTACT_MARGIN = 1.2
"""A loading curve starts from, and releases back to, the force held before it: at least
this many times the contact threshold, or the release would read as contact lost (chosen:
the load cell's noise is some 0.02 of the default threshold)."""

MIN_LOADING_FIT_SAMPLES = 20
"""A loading curve's speed must leave at least this many samples per branch in the fit's
band at the rig model's stiffness (twice the fit's minimum of 10: the true axis may be
stiffer than the model says)."""

LOADING_PRESS_S = 1.0
"""loading_curve's default speed presses from zero to max_force_n in this time at the
model's stiffness (chosen: some 250 samples in the fit's upper half)."""


LOADING_EXTRA_S = 0.3
"""A loading curve's estimate: the hand-overs between its phases, s."""


class LoadingCurveStep(StepModel):
    """Loading curve (paper Fig. 4): from contact, press slowly in speed control (force
    feedback off) up to max_force_n and release back to the force held before; the vertical
    stiffness c is the slope of force against carrier travel (the motor encoder's: with the
    suspension fitted, the spindle and the leaf springs in series) over the upper part of
    the curve. Needs the specimen in contact; ends in force control at the force it found."""

    type: Literal["loading_curve"] = Field("loading_curve", description="step type tag")
    max_force_n: float = Field(
        200.0, ge=MIN_FORCE_N, description="the curve's top force, N (default 200, the "
        "paper's test force; at most the load-cell normal range)")
    fit_from_fraction: float = Field(
        0.5, ge=0.1, le=0.9, description="the stiffness is fitted over forces from this "
        "fraction of max_force_n up to 0.95 of it (0.1 to 0.9; the force held before the "
        "step must not be above it)")
    speed_mm_s: float | None = Field(
        None, ge=1e-4, le=10, description="carrier speed while pressing and releasing, mm/s "
        "(default: the speed that would press from zero to max_force_n in 1 s at the rig "
        "model's stiffness: about 0.02 mm/s on the stiff axis, 2 mm/s with the suspension; "
        f"at most what leaves {MIN_LOADING_FIT_SAMPLES} samples per branch in the fit's "
        "band at that stiffness)")
    timeout_s: float = Field(60.0, gt=0, le=MAX_STEP_DURATION_S, validate_default=True,
                             description="fail the run when the curve has not ended within "
                             "this time, s (at least what the rig model says it takes)")

    @field_validator("max_force_n")
    @classmethod
    def _force_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_force(value, info)

    @field_validator("speed_mm_s")
    @classmethod
    def _enough_samples(cls, value: float | None, info: ValidationInfo) -> float | None:
        d = info.data
        if value is None or d.get("max_force_n") is None or d.get("fit_from_fraction") is None:
            return value
        model = context_model(info)
        band_m = ((0.95 - d["fit_from_fraction"]) * d["max_force_n"]
                  / model.effective_stiffness_n_per_m)
        limit = band_m * MM_PER_M / (MIN_LOADING_FIT_SAMPLES * model.sampling.period_s)
        if value > limit:
            raise rig_limit(
                f"{fmt(value)} mm/s crosses the fit's band in fewer than "
                f"{MIN_LOADING_FIT_SAMPLES} samples at the rig model's stiffness "
                f"{model.effective_stiffness_n_per_m:.4g} N/m: at most {limit:.4g} mm/s",
                limit=limit)
        return value

    @field_validator("timeout_s")
    @classmethod
    def _outlasts_the_plan(cls, value: float, info: ValidationInfo) -> float:
        d = info.data
        if d.get("max_force_n") is None or "speed_mm_s" not in d:
            return value
        duration = loading_curve_duration_s(d["max_force_n"], d["speed_mm_s"], context_model(info))
        if duration > value:
            raise PydanticCustomError(
                "duration_limit", f"the loading curve takes about {duration:.3g} s at "
                f"speed_mm_s by the rig model, more than timeout_s = {fmt(value)} s: raise "
                "timeout_s or speed_mm_s", {"limit": duration})
        return value


def loading_curve_duration_s(max_force_n: float, speed_mm_s: float | None,
                             model: RigModel) -> float:
    """A loading curve's time as the rig model predicts it: pressing to max_force_n from
    zero and back at speed_mm_s (None: the default speed) at the model's stiffness."""
    c = model.effective_stiffness_n_per_m
    speed_m_s = (speed_mm_s * M_PER_MM if speed_mm_s is not None
                 else max_force_n / c / LOADING_PRESS_S)
    return 2.0 * max_force_n / c / speed_m_s


def _check(step: LoadingCurveStep, i: int, seq: SequenceState) -> None:
    """It starts from, and releases back to, the force held before it: enough above the
    contact threshold, and not above the fit's lower end."""
    if not seq.in_contact:
        return
    controller = seq.controller
    force_ref = seq.force_ref_n
    floor = LOADING_CONTACT_MARGIN * controller.contact_threshold_n
    if force_ref < floor:
        seq.refuse(("steps", seq.force_at, "force_n"), "sequence",
                   f"the loading curve at steps.{i} starts from (and releases back "
                   f"to) this {fmt(force_ref)} N, less than {LOADING_CONTACT_MARGIN:g} "
                   f"x the contact threshold {fmt(controller.contact_threshold_n)}"
                   f" N: it would read as contact lost; at least {fmt(floor)} N")
    top = step.fit_from_fraction * step.max_force_n
    if force_ref > top:
        seq.refuse(("steps", i, "max_force_n"), "sequence",
                   f"the loading curve starts from the {fmt(force_ref)} N held "
                   f"before it, above the fit's lower end fit_from_fraction x "
                   f"max_force_n = {fmt(top)} N: raise max_force_n to at least "
                   f"{fmt(force_ref / step.fit_from_fraction)} N or lower the force")


def _plan(step: LoadingCurveStep, plan: RunPlan) -> None:
    """Pressing to max_force_n and back at the nominal stiffness, and the hand-overs."""
    plan.add(loading_curve_duration_s(step.max_force_n, step.speed_mm_s, plan.model)
             + LOADING_EXTRA_S)


LOADING_CURVE = StepFamily(LoadingCurveStep, "loading_curve_run:LoadingCurve",
                           "loading_curve", _plan, StepTraits(needs_contact=True),
                           peak_force_field="max_force_n", check=_check)
