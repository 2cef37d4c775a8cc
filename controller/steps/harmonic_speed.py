"""The harmonic_speed step: the disk speed swept harmonically; with `stribeck`, the
friction coefficient recorded against the sliding speed and handed to the Stribeck
processing (`controller.stribeck`) at the step's end."""

from __future__ import annotations

import math
from array import array
from typing import Literal

import numpy as np
from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.family import RunPlan, SequenceState, StepFamily, StepTraits
from tribo.controller.steps.figures import ForceStats
from tribo.controller.steps.schema import StepModel, check_disk_rpm, check_implied_duration
from tribo.controller.stribeck import StribeckCurve, process_stribeck, swept_span_m_s
from tribo.controller.strict import fmt
from tribo.controller.units import RPM_TO_RAD_S as RPM
from tribo.controller.units import TWO_PI

__all__ = ["HARMONIC_SPEED", "HarmonicSpeed", "HarmonicSpeedStep"]


STRIBECK_MIN_AMPLITUDE_RPM = 2.0
"""The smallest amplitude_rpm a Stribeck recording is accepted with (chosen: a sweep of
4 rpm, five times the 0.76 rpm peak-to-peak speed ripple the reference disk reads at a
constant 50 rpm; a smaller one records the ripple, a curve of one speed)."""


class HarmonicSpeedStep(StepModel):
    """Disk speed mean_rpm + amplitude_rpm sin(2 pi f t) for a number of periods; with
    `stribeck` the friction coefficient is recorded against sliding speed (needs the
    specimen in contact)."""

    type: Literal["harmonic_speed"] = Field("harmonic_speed", description="step type tag")
    mean_rpm: float = Field(
        ..., gt=0, description="mean disk speed, rpm (mean + amplitude at most the rig's "
        "maximum disk speed)"
    )
    amplitude_rpm: float = Field(
        ..., ge=0, description="speed amplitude, rpm (at most mean_rpm: the disk never turns "
        "backwards)"
    )
    frequency_hz: float = Field(
        ..., ge=0.001, le=50, description="speed oscillation frequency, Hz (0.001 to 50)")
    periods: float = Field(
        ..., gt=0, le=10000, description="number of oscillation periods (the step lasts "
        "periods / frequency_hz, at most one day)"
    )
    stribeck: bool = Field(
        False, description="record a Stribeck curve (friction coefficient against sliding "
        "speed); needs the specimen in contact and amplitude_rpm at least "
        f"{STRIBECK_MIN_AMPLITUDE_RPM:g} rpm"
    )

    @field_validator("mean_rpm")
    @classmethod
    def _mean_in_range(cls, value: float, info: ValidationInfo) -> float:
        return check_disk_rpm(value, info)

    @field_validator("amplitude_rpm")
    @classmethod
    def _amplitude_in_range(cls, value: float, info: ValidationInfo) -> float:
        mean = info.data.get("mean_rpm")
        if mean is None:
            return value
        if mean - value < 0:
            raise PydanticCustomError(
                "negative_speed",
                f"amplitude {fmt(value)} rpm exceeds mean_rpm {fmt(mean)} rpm: the disk "
                "speed would go negative (mean_rpm - amplitude_rpm must be >= 0)",
                {"limit": mean},
            )
        check_disk_rpm(mean + value, info, what="mean_rpm + amplitude_rpm = ")
        return value

    @model_validator(mode="after")
    def _sweeps_a_curve(self) -> HarmonicSpeedStep:
        """A Stribeck recording needs a sweep larger than the disk's own speed ripple."""
        if self.stribeck and self.amplitude_rpm < STRIBECK_MIN_AMPLITUDE_RPM:
            error = PydanticCustomError(
                "stribeck_amplitude",
                f"amplitude_rpm {fmt(self.amplitude_rpm)} rpm is under the "
                f"{fmt(STRIBECK_MIN_AMPLITUDE_RPM)} rpm a Stribeck recording needs: a "
                "smaller sweep records the disk's own speed ripple, a curve of one speed",
                {"limit": STRIBECK_MIN_AMPLITUDE_RPM})
            raise ValidationError.from_exception_data(type(self).__name__, [
                InitErrorDetails(type=error, loc=("amplitude_rpm",),
                                 input=self.amplitude_rpm)])
        return self

    @field_validator("periods")
    @classmethod
    def _duration_in_range(cls, value: float, info: ValidationInfo) -> float:
        frequency = info.data.get("frequency_hz")
        if frequency is not None:
            check_implied_duration(value / frequency, f"{fmt(value)} periods at "
                                    f"{fmt(frequency)} Hz")
        return value


STRIBECK_MIN_SPAN_SHARE = 0.5
"""A Stribeck recording must sweep at least this share of the sliding speeds its harmonic
asks (2 amplitude_rpm at the track radius), measured on its phase-averaged points
(`swept_span_m_s`: not the raw span, which a spin-up from rest or the speed ripple fill
on their own) (chosen: half; on the reference rig at 250 N the example's sweep of
50 +- 48 rpm sweeps 99.97 % of them at 0.2 Hz and 99.8 % at 1 Hz; a disk that stalls or
slips sweeps next to nothing)."""


class HarmonicSpeed(TimedStep):
    """Disk speed mean + amplitude sin(2 pi f t); optionally records the Stribeck curve.

    A recording that did not cover the speeds asked (a disk that stood still or slipped:
    a Stribeck curve of one speed) fails the step at its end, naming what it spanned,
    rather than give a fit of nothing; a step that did not complete is not fitted."""

    kind = "harmonic_speed"

    def __init__(self, spec: HarmonicSpeedStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.periods / spec.frequency_hz
        self._record = spec.stribeck  # plain copies of what every period reads (DiskSpeed)
        self._mean_rpm, self._amplitude_rpm = spec.mean_rpm, spec.amplitude_rpm
        self._frequency_hz = spec.frequency_hz
        self._radius_m = 0.0
        self._speed = array("d")
        self._fn = array("d")
        self._ft = array("d")
        self._force = ForceStats()
        self._slowest_m_s = math.inf  # the recording's sliding speeds, |v|
        self._fastest_m_s = 0.0
        self._completed = False
        self._error: str | None = None  # why the recording is not fitted
        self.curve: StribeckCurve | None = None

    def start(self, ctx: StepContext) -> None:
        if self._record and not ctx.in_contact:
            raise StepFailed("Stribeck recording with the specimen lifted")
        self._radius_m = ctx.rig.disk.track_radius_m
        self._apply(ctx)

    def _asked_and_needed_m_s(self) -> tuple[float, float]:
        """The sliding speed span the harmonic asks, and the share of it a curve needs."""
        asked = 2.0 * self._amplitude_rpm * RPM * self._radius_m
        return asked, STRIBECK_MIN_SPAN_SHARE * asked

    def _check_span(self, ctx: StepContext) -> None:
        """The recording swept the sliding speeds asked, or the step fails (once, at its
        end: a bincount over the recording, well under a period for an hour's)."""
        asked, need = self._asked_and_needed_m_s()
        try:
            span = swept_span_m_s(np.frombuffer(self._speed), np.frombuffer(self._fn),
                                  ctx.period_s, self._frequency_hz)
        except ValueError:  # a reading not a number: nothing swept
            span = 0.0
        if not span >= need:
            self._error = (
                f"the Stribeck recording's sliding speed swept {span:.3g} m/s (its "
                f"phase-averaged points, raw {self._slowest_m_s:.4g} to "
                f"{self._fastest_m_s:.4g} m/s), under the {need:.3g} m/s needed "
                f"({STRIBECK_MIN_SPAN_SHARE:.0%} of the {asked:.3g} m/s its harmonic of "
                f"{self._mean_rpm:g} +- {self._amplitude_rpm:g} rpm asks): a curve of one "
                "speed, no fit (did the disk turn?)")
            raise StepFailed(self._error)

    def _apply(self, ctx: StepContext) -> None:
        ctx.set_disk_rpm(self._mean_rpm + self._amplitude_rpm * math.sin(
            TWO_PI * self._frequency_hz * self.elapsed_s))

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        if self._record:
            v = m.disk_speed_rad_s * self._radius_m
            self._speed.append(v)
            self._fn.append(m.normal_force_n)
            self._ft.append(m.tangential_force_n)
            a = abs(v)
            if a < self._slowest_m_s:
                self._slowest_m_s = a
            if a > self._fastest_m_s:
                self._fastest_m_s = a
        if ctx.in_contact:
            self._force.add(m.normal_force_n - ctx.force_ref_n)
        self._apply(ctx)
        done = self.done(ctx)
        if done and self._record:
            self._check_span(ctx)
        self._completed = done
        return done

    def finish(self, ctx: StepContext) -> None:
        self.figures = {"rms_force_deviation_n": self._force.rms()}
        if not self.spec.stribeck:
            return
        if not self._completed:  # aborted: what it recorded may be the fault's, no fit
            self.figures["stribeck_error"] = self._error or (
                "the step did not complete: its recording is not fitted")
            return
        ctx.run_later(lambda: self._analyse(ctx))  # ~20 ms: off the control period

    def _analyse(self, ctx: StepContext) -> None:
        try:
            self.curve = process_stribeck(
                self._speed, self._fn, self._ft, ctx.period_s, self.spec.frequency_hz,
                min_speed_span_m_s=self._asked_and_needed_m_s()[1])
        except ValueError as exc:  # no curve (too short, unloaded, of one speed): say why
            self.figures["stribeck_error"] = str(exc)
            return
        ctx.stribeck.append(self.curve)
        # the fitted parameters by the fit's own names, prefixed fit_ (fit_mu_static,
        # fit_stribeck_speed_m_s, ...): one rule, no doubled "stribeck_stribeck_"
        self.figures.update({f"fit_{k}": v for k, v in self.curve.fit.as_dict().items()})


def _check(step: HarmonicSpeedStep, i: int, seq: SequenceState) -> None:
    if step.stribeck and not seq.in_contact:
        seq.refuse(("steps", i, "stribeck"), "sequence",
                   f"a Stribeck measurement needs the specimen in contact, but "
                   f"{seq.lifted_note()}; add a touchdown step before it")


def _plan(step: HarmonicSpeedStep, plan: RunPlan) -> None:
    plan.add(step.periods / step.frequency_hz)


HARMONIC_SPEED = StepFamily(HarmonicSpeedStep, HarmonicSpeed, "harmonic_speed", _plan,
                            StepTraits(turns_disk=True), check=_check)
