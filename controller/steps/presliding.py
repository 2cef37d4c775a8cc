"""The presliding step: the disk held in the contact's stick and moved at the track by
amplitude_um sin(2 pi f t), below breakaway, then optionally a slow tangential force ramp to
breakaway. Its schema (an amplitude that must slide on any pair refused, the force the
drive must hold for the ramp), estimate and family; its state machine and figures are
`presliding_run`'s."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator

from tribo.controller.steps.family import (
    REVERSAL_MU,
    RunPlan,
    SequenceState,
    StepFamily,
    StepTraits,
    reversal_refusal,
)
from tribo.controller.steps.schema import (
    StepModel,
    check_implied_duration,
    check_periodic_duration,
    context_rig,
    rig_limit,
)
from tribo.controller.strict import fmt
from tribo.controller.units import TWO_PI, UM_PER_M

__all__ = ["MAX_PRESLIDING_UM", "MIN_ENCODER_COUNTS", "PRESLIDING", "PreslidingStep"]

MAX_PRESLIDING_UM = 50.0
"""The largest presliding amplitude accepted, um: a contact's tangential deflection before
it slides is mu_s / sigma0, a few micrometres on metal pairs (sigma0 1e4 to 1e6 1/m, mu_s
below 1); 50 um is a bristle of mu_s 0.5 at sigma0 1e4 1/m, the softest contact the rig
file simulates usefully. Beyond it the track slides on any pair, and the test is an
oscillation step's (chosen)."""


MIN_ENCODER_COUNTS = 3.0
"""The smallest presliding amplitude: this many counts of the disk encoder at the track
(chosen: its fundamental is then measured within a few per cent; 0.38 um on the reference
rig, whose 0.13 um count would leave a smaller one a few steps of the encoder)."""

BREAKAWAY_MU_LIMIT = REVERSAL_MU
"""A breakaway ramp ends, sliding or not, when the tangential force reaches this many times
the normal force: the most the disk drive is checked to hold (the ramp's figures then say
the contact did not break away)."""


class PreslidingStep(StepModel):
    """The track moved by amplitude_um sin(2 pi f t) for `cycles` while the contact sticks,
    under the force held: the contact's tangential stiffness (N/m, and as sigma0 = stiffness
    / F_n) and the energy one loop dissipates are its figures. With `breakaway_mu_per_s`,
    the tangential force is then ramped at that rate (F_n per second) until the track
    slides: the breakaway force and displacement. The disk is left at rest. Needs the
    specimen in contact."""

    type: Literal["presliding"] = Field("presliding", description="step type tag")
    amplitude_um: float = Field(
        ..., gt=0, le=MAX_PRESLIDING_UM, description="displacement amplitude at the wear "
        f"track, um (at most {MAX_PRESLIDING_UM:g}: beyond a few micrometres the contact "
        "slides; keep it well below the pair's mu_s / sigma0)")
    frequency_hz: float = Field(
        ..., ge=0.01, le=10, description="frequency of the displacement, Hz (0.01 to 10)")
    cycles: float = Field(
        ..., ge=2, le=100000, description="number of cycles, at least 2 (the first adapts the "
        "loop to the contact's stiffness and is not analysed; the step lasts cycles / "
        "frequency_hz, at most one day)")
    breakaway_mu_per_s: float | None = Field(
        None, ge=0.01, le=10, description="after the cycles, ramp the tangential force at "
        "this rate (in units of the normal force per second, 0.01 to 10) until the track "
        "slides; null: no ramp")

    @field_validator("amplitude_um")
    @classmethod
    def _resolved(cls, value: float, info: ValidationInfo) -> float:
        disk = context_rig(info).disk
        count_um = TWO_PI * disk.track_radius_m / disk.disk_encoder_counts_per_rev * UM_PER_M
        least = MIN_ENCODER_COUNTS * count_um
        if value < least:
            raise rig_limit(
                f"{fmt(value)} um is under {MIN_ENCODER_COUNTS:g} counts of the disk encoder "
                f"at the track ({fmt(count_um)} um a count): the displacement cannot be "
                f"measured; at least {least:.3g} um", limit=least)
        return value

    @field_validator("cycles")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_periodic_duration(value, info, "cycles")

    @field_validator("breakaway_mu_per_s")
    @classmethod
    def _ramp_in_range(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None:
            check_implied_duration(BREAKAWAY_MU_LIMIT / value,
                                   f"a breakaway ramp of {fmt(value)} F_n per s")
        return value


def _check(step: PreslidingStep, i: int, seq: SequenceState) -> None:
    if step.breakaway_mu_per_s is None:
        return
    refusal = reversal_refusal(seq, 0.0, step.frequency_hz,
                               f"a breakaway ramp to mu {BREAKAWAY_MU_LIMIT:g}",
                               problem="a breakaway the disk drive cannot pull",
                               advice="lower the normal force or leave the ramp out")
    if refusal is not None:
        seq.refuse(("steps", i, "breakaway_mu_per_s"), "breakaway_torque", refusal)


REST_S = 0.1
"""... for this long before the presliding begins (chosen: 50 periods; the speed loop's
settling after an oscillation or a wear test's spin-down is some tens of ms)."""
REST_TIMEOUT_S = 5.0
"""The step fails when the disk is not still within this (chosen: a stop from the rated
speed takes under 1 s on the reference rig)."""
UNLOAD_S = 0.25
"""The tangential force the stop left is ramped to zero over this, and held there for
UNLOAD_HOLD_S (chosen: slow against the force loop, quick against any test)."""
UNLOAD_HOLD_S = 0.1
PREPARE_S = REST_S + UNLOAD_S + UNLOAD_HOLD_S
"""What the step takes before its cycles on a disk at rest."""


def _plan(step: PreslidingStep, plan: RunPlan) -> None:
    # a ramp is estimated to break away at mu 0.5
    ramp = 0.0 if step.breakaway_mu_per_s is None else 0.5 / step.breakaway_mu_per_s
    plan.add(PREPARE_S + step.cycles / step.frequency_hz + ramp)


PRESLIDING = StepFamily(PreslidingStep, "presliding_run:Presliding", "presliding", _plan,
                        StepTraits(needs_contact=True), check=_check)
