"""The harmonic_force step's state machine: the normal force reference swept harmonically,
the figures of how the force loop followed it and how the friction followed the force
summed as the periods come (`controller.harmonic_analysis`: constant memory, however long
the step). Its schema, rules and family are `harmonic_force`'s; this module is imported
only when a run builds one (`registry.behaviour`)."""

from __future__ import annotations

import math

from tribo.controller.harmonic_analysis import (
    LOOP_BINS,
    HarmonicSums,
    PhaseBins,
    friction_series,
    wrapped_rad,
)
from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.figures import RunningStats
from tribo.controller.steps.harmonic_force import HarmonicForceStep
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.units import TWO_PI

__all__ = ["HarmonicForce"]

FIGURES = ("force_mean_n", "force_amplitude_n", "force_phase_deg", "amplitude_error_pct",
           "mu_mean", "friction_amplitude_n", "friction_lag_deg", "friction_lag_s")


class HarmonicForce(TimedStep):
    """F_n reference force_n + amplitude_n sin(2 pi f t); figures from the measured force.

    The figures are taken over the whole periods after the first (the loop's transient
    into the sweep), or over the first when there is only one; a step that did not run one
    whole period has none (null, and `harmonic_error` says why)."""

    kind = "harmonic_force"

    def __init__(self, spec: HarmonicForceStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.periods / spec.frequency_hz
        self._mean, self._amplitude = spec.force_n, spec.amplitude_n
        self._omega = TWO_PI * spec.frequency_hz
        whole = math.floor(spec.periods + 1e-9)
        first = 1 if whole >= 2 else 0
        # the window analysed, [from, to) in s from the step's start
        self._from_s = first / spec.frequency_hz - 1e-9
        self._to_s = whole / spec.frequency_hz - 1e-9
        self._sums = HarmonicSums(spec.frequency_hz, 3)  # reference, F_n, F_t
        self._loop = PhaseBins(spec.frequency_hz, LOOP_BINS, 2)  # F_n, F_t
        self._mu = RunningStats()

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("harmonic force step with the specimen lifted")
        if self.spec.rpm is not None:
            ctx.set_disk_rpm(self.spec.rpm)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> float:
        ref = self._mean + self._amplitude * math.sin(self._omega * self.elapsed_s)
        ctx.force_ref_n = ref
        ctx.vertical.set_force_mode(ref)
        return ref

    def update(self, ctx: StepContext) -> bool:
        if self.done(ctx):  # the mean is held after the step (its trait: it sets the force)
            ctx.force_ref_n = self._mean
            ctx.vertical.set_force_mode(self._mean)
            return True
        t = self.elapsed_s
        ref = self._apply(ctx)
        if self._from_s <= t < self._to_s:
            fn, ft = ctx.meas.normal_force_n, ctx.meas.tangential_force_n
            self._sums.add(t, (ref, fn, ft))
            self._loop.add(t, (fn, ft))
            if fn >= MIN_FORCE_FOR_MU_N:
                self._mu.add(ft / fn)
        return False

    def finish(self, ctx: StepContext) -> None:
        self.figures = analyse(self._sums, self._mu, self.spec)
        if self.figures["harmonic_error"] is None:
            f_n, f_t = self._loop.means()
            self.plot = {"normal_force_n": f_n.tolist(), **friction_series(f_n, f_t)}


def analyse(sums: HarmonicSums, mu: RunningStats,
            spec: HarmonicForceStep) -> dict[str, float | str | None]:
    """The step's figures: the measured force's mean, amplitude and phase against the
    reference the loop was given in the same periods (positive: it leads), the amplitude's
    error, mu's mean, and the friction force's amplitude and lag behind the normal force
    (degrees and seconds)."""
    asked, force, friction = (sums.harmonic(i) for i in range(3))
    if asked is None or force is None or friction is None:
        return {**dict.fromkeys(FIGURES), "harmonic_error": "the step ran less than one "
                "whole period of its force oscillation: no figures"}
    lag_rad = wrapped_rad(force.phase_rad - friction.phase_rad)
    amplitude = spec.amplitude_n
    return {
        "force_mean_n": force.mean,
        "force_amplitude_n": force.amplitude,
        "force_phase_deg": math.degrees(wrapped_rad(force.phase_rad - asked.phase_rad)),
        "amplitude_error_pct": (100.0 * (force.amplitude - amplitude) / amplitude
                                if amplitude > 0 else None),
        "mu_mean": mu.mean_or_none(),
        "friction_amplitude_n": friction.amplitude,
        "friction_lag_deg": math.degrees(lag_rad),
        "friction_lag_s": lag_rad / (TWO_PI * spec.frequency_hz),
        "harmonic_error": None,
    }
