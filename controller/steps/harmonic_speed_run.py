"""The harmonic_speed step's state machine: the disk speed swept harmonically; with
`stribeck`, the friction coefficient recorded against the sliding speed and handed to the
Stribeck processing (`controller.stribeck`) at the step's end. Its schema, rules and family
are `harmonic_speed`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

import math
from array import array

import numpy as np

from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.figures import ForceStats
from tribo.controller.steps.harmonic_speed import HarmonicSpeedStep
from tribo.controller.stribeck import StribeckCurve, process_stribeck, swept_span_m_s
from tribo.controller.units import RPM_TO_RAD_S as RPM
from tribo.controller.units import TWO_PI

__all__ = ["HarmonicSpeed"]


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
        self.figures.update(self.curve.hysteresis_figures())
