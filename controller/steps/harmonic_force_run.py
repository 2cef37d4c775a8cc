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
from tribo.controller.harmonic_learning import HarmonicLearning, LearningWindow
from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.figures import RunningStats
from tribo.controller.steps.harmonic_force import HarmonicForceStep
from tribo.controller.steps.schema import MIN_FORCE_N
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.units import RAD_S_TO_RPM, TWO_PI

__all__ = ["HarmonicForce"]

FIGURES = ("force_mean_n", "force_amplitude_n", "force_phase_deg", "amplitude_error_pct",
           "mu_mean", "friction_amplitude_n", "friction_lag_deg", "friction_lag_s")
LEARNING_MAX_RATIO = 4.0
"""The learning may command at most this many times the amplitude asked (chosen: a loop
that loses more than three quarters of it at the frequency is beyond what a feedforward
should push through; the figures then say the learning saturated)."""


class HarmonicForce(TimedStep):
    """F_n reference force_n + amplitude_n sin(2 pi f t); figures from the measured force.

    The figures are taken over the whole periods after the first (the loop's transient
    into the sweep), or over the first when there is only one; a step that did not run one
    whole period has none (null, and `harmonic_error` says why). With the recipe's
    `controller.learning` the sinusoid given to the force loop is learnt window by window
    (`controller.harmonic_learning`), and the figures are those of the last whole window:
    the force the learnt reference made."""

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
        self._fresh_sums()
        self._learning: HarmonicLearning | None = None
        self._learnt: tuple[HarmonicSums, PhaseBins, RunningStats] | None = None

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("harmonic force step with the specimen lifted")
        if self.spec.rpm is not None:
            ctx.set_disk_rpm(self.spec.rpm)
        if ctx.ctrl.learning and self._amplitude > 0.0:
            # the reference the loop is given stays pressed and within the run's interlock
            room = min(self._mean - MIN_FORCE_N, ctx.normal_force_limit_n - self._mean)
            rpm = self.spec.rpm if self.spec.rpm is not None else ctx.disk_ref_rpm
            if not math.isfinite(rpm):  # the disk in torque mode: as it turns now
                rpm = ctx.meas.disk_speed_rad_s * RAD_S_TO_RPM
            self._learning = HarmonicLearning(
                self._amplitude, self.spec.frequency_hz, ctx.ctrl.learning_gain,
                min(LEARNING_MAX_RATIO * self._amplitude, room), rpm)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> float:
        """The sinusoid asked, at this period; the loop is given it, or the learnt one."""
        t = self.elapsed_s
        asked = self._mean + self._amplitude * math.sin(self._omega * t)
        given = asked if self._learning is None else self._mean + self._learning.offset(t)
        ctx.force_ref_n = given
        ctx.vertical.set_force_mode(given)
        return asked

    def update(self, ctx: StepContext) -> bool:
        if self.done(ctx):  # the mean is held after the step (its trait: it sets the force)
            if self._learning is not None and self._learning.advance(
                    round(self.elapsed_s / ctx.period_s) * ctx.period_s):
                self._window_ended()  # the step ended with a window
            ctx.force_ref_n = self._mean
            ctx.vertical.set_force_mode(self._mean)
            return True
        t = self.elapsed_s
        fn, ft = ctx.meas.normal_force_n, ctx.meas.tangential_force_n
        if self._learning is not None and self._learning.add(t, fn, ctx.meas.disk_angle_rad):
            self._window_ended()
        ref = self._apply(ctx)
        if self._learning is not None or self._from_s <= t < self._to_s:
            self._sums.add(t, (ref, fn, ft))
            self._loop.add(t, (fn, ft))
            if fn >= MIN_FORCE_FOR_MU_N:
                self._mu.add(ft / fn)
        return False

    def _window_ended(self) -> None:
        """A learning window ended: its sums are the learnt state's so far (the figures',
        with the command it ran on); the next begins anew."""
        self._learnt = (self._sums, self._loop, self._mu)
        self._fresh_sums()

    def _fresh_sums(self) -> None:
        """Empty sums for the figures: reference, F_n and F_t at f; the loop's F_n, F_t."""
        self._sums = HarmonicSums(self.spec.frequency_hz, 3)
        self._loop = PhaseBins(self.spec.frequency_hz, LOOP_BINS, 2)
        self._mu = RunningStats()

    def finish(self, ctx: StepContext) -> None:
        sums, loop, mu = self._sums, self._loop, self._mu
        if self._learning is not None:
            # the last whole window's (none: nothing analysed)
            sums, loop, mu = self._learnt or (HarmonicSums(self.spec.frequency_hz, 3),
                                              loop, RunningStats())
        self.figures = analyse(sums, mu, self.spec)
        self.figures.update(learning_figures(self._learning))
        if self.figures["harmonic_error"] is None:
            f_n, f_t = loop.means()
            self.plot = {"normal_force_n": f_n.tolist(), **friction_series(f_n, f_t)}
        if self._learning is not None and self._learning.windows:
            self.plot["learning"] = learning_series(self._learning.windows)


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


def learning_figures(learning: HarmonicLearning | None) -> dict[str, float | bool | str | None]:
    """Whether the step learnt, how many windows, the last window's error and whether it
    converged (within CONVERGED_PCT of the harmonic asked), the command that window ran on
    (the figures' window), and a note when it did not converge (saturated at its bound, or
    too few windows)."""
    if learning is None:
        return {"learning": False, "learning_windows": None, "learning_error_pct": None,
                "learning_converged": None, "learning_amplitude_n": None,
                "learning_phase_deg": None, "learning_note": None}
    windows = learning.windows
    last = windows[-1] if windows else None
    note = None
    if last is None:
        note = "the step ran less than one learning window: nothing was learnt"
    elif not last.converged:
        note = (f"the learning did not converge: the force is {last.error_pct:.3g} % off the "
                f"harmonic asked after {len(windows)} windows of "
                f"{learning.window_periods} period(s)")
        if last.saturated:
            note += (f"; the reference's amplitude is at its bound, "
                     f"{learning.max_amplitude:.4g} N (the force must stay pressed, within "
                     f"the interlock and at most {LEARNING_MAX_RATIO:g} times the amplitude "
                     "asked)")
        else:
            note += ": give the step more periods"
    return {"learning": True, "learning_windows": len(windows),
            "learning_error_pct": None if last is None else last.error_pct,
            "learning_converged": None if last is None else last.converged,
            "learning_amplitude_n": None if last is None else last.command_amplitude,
            "learning_phase_deg": None if last is None else last.command_phase_deg,
            "learning_note": note}


def learning_series(windows: list[LearningWindow]) -> dict[str, list[float]]:
    """The learning's progress, a point per window: for the record and the run page."""
    return {"end_period": [w.end_period for w in windows],
            "error_pct": [w.error_pct for w in windows],
            "amplitude_error_pct": [w.amplitude_error_pct for w in windows],
            "phase_error_deg": [w.phase_error_deg for w in windows],
            "command_amplitude_n": [w.command_amplitude for w in windows],
            "command_phase_deg": [w.command_phase_deg for w in windows]}
