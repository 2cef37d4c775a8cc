"""The harmonic_force step's state machine: the normal force reference swept harmonically,
and at its end the figures of how the force loop followed it and how the friction followed
the force (`controller.harmonic_analysis`). Its schema, rules and family are
`harmonic_force`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

import math
from array import array

import numpy as np

from tribo.controller.harmonic_analysis import harmonic_of, wrapped_rad
from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.harmonic_force import HarmonicForceStep
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.units import TWO_PI

__all__ = ["HarmonicForce"]

PLOT_BINS = 100
"""The plot's mu against F_n: the periods analysed averaged by phase into this many bins
(chosen: a loop drawn smooth, 3.6 degrees a point)."""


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
        self._t = array("d")
        self._ref = array("d")  # the reference each recorded period's loop was given
        self._fn = array("d")
        self._ft = array("d")

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("harmonic force step with the specimen lifted")
        if self.spec.rpm is not None:
            ctx.set_disk_rpm(self.spec.rpm)
        self._apply(ctx)

    def _reference(self, t_s: float) -> float:
        return self._mean + self._amplitude * math.sin(self._omega * t_s)

    def _apply(self, ctx: StepContext) -> float:
        ref = self._reference(self.elapsed_s)
        ctx.force_ref_n = ref
        ctx.vertical.set_force_mode(ref)
        return ref

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        done = self.done(ctx)
        if done:  # the mean is held after the step (its trait: it sets the force)
            ctx.force_ref_n = self._mean
            ctx.vertical.set_force_mode(self._mean)
            return True
        self._t.append(self.elapsed_s)
        self._ref.append(self._apply(ctx))
        self._fn.append(m.normal_force_n)
        self._ft.append(m.tangential_force_n)
        return False

    def finish(self, ctx: StepContext) -> None:
        self.figures = analyse(np.frombuffer(self._t), np.frombuffer(self._ref),
                               np.frombuffer(self._fn), np.frombuffer(self._ft), self.spec)
        if self.figures.get("harmonic_error") is None:
            self.plot = mu_against_force(np.frombuffer(self._t), np.frombuffer(self._fn),
                                         np.frombuffer(self._ft), self.spec)


def _window(t: np.ndarray, spec: HarmonicForceStep) -> slice | None:
    """The samples of the whole periods analysed: after the first when there are two or
    more, else the first; None without a whole period."""
    whole = math.floor(t[-1] * spec.frequency_hz + 1e-9) if t.size else 0
    if whole < 1:
        return None
    first = 1 if whole >= 2 else 0
    lo = np.searchsorted(t, first / spec.frequency_hz - 1e-9)
    hi = np.searchsorted(t, whole / spec.frequency_hz - 1e-9)
    return slice(int(lo), int(hi))


def analyse(t: np.ndarray, ref: np.ndarray, fn: np.ndarray, ft: np.ndarray,
            spec: HarmonicForceStep) -> dict[str, float | str | None]:
    """The step's figures: the measured force's mean, amplitude and phase against the
    reference the loop was given in the same periods (positive: it leads), the amplitude's
    error, mu's mean, and the friction force's amplitude and lag behind the normal force
    (degrees and seconds)."""
    window = _window(t, spec)
    empty: dict[str, float | str | None] = dict.fromkeys(
        ("force_mean_n", "force_amplitude_n", "force_phase_deg", "amplitude_error_pct",
         "mu_mean", "friction_amplitude_n", "friction_lag_deg", "friction_lag_s"))
    if window is None or window.stop - window.start < 3:
        return {**empty, "harmonic_error": "the step ran less than one whole period of its "
                "force oscillation: no figures"}
    f = spec.frequency_hz
    tw, fw, tang = t[window], fn[window], ft[window]
    asked = harmonic_of(ref[window], tw, f)
    force = harmonic_of(fw, tw, f)
    friction = harmonic_of(tang, tw, f)
    loaded = fw >= MIN_FORCE_FOR_MU_N
    lag_rad = wrapped_rad(force.phase_rad - friction.phase_rad)
    amplitude = spec.amplitude_n
    return {
        "force_mean_n": force.mean,
        "force_amplitude_n": force.amplitude,
        "force_phase_deg": math.degrees(wrapped_rad(force.phase_rad - asked.phase_rad)),
        "amplitude_error_pct": (100.0 * (force.amplitude - amplitude) / amplitude
                                if amplitude > 0 else None),
        "mu_mean": float(np.mean(tang[loaded] / fw[loaded])) if loaded.any() else None,
        "friction_amplitude_n": friction.amplitude,
        "friction_lag_deg": math.degrees(lag_rad),
        "friction_lag_s": lag_rad / (TWO_PI * f),
        "harmonic_error": None,
    }


def mu_against_force(t: np.ndarray, fn: np.ndarray, ft: np.ndarray,
                     spec: HarmonicForceStep) -> dict[str, list[float]]:
    """mu and F_t against F_n over the periods analysed, averaged by phase (PLOT_BINS)."""
    window = _window(t, spec)
    assert window is not None
    phase = (t[window] * spec.frequency_hz) % 1.0
    bins = np.minimum((phase * PLOT_BINS).astype(np.int64), PLOT_BINS - 1)
    counts = np.bincount(bins, minlength=PLOT_BINS)
    filled = counts > 0
    f_n = np.bincount(bins, weights=fn[window], minlength=PLOT_BINS)[filled] / counts[filled]
    f_t = np.bincount(bins, weights=ft[window], minlength=PLOT_BINS)[filled] / counts[filled]
    return {"normal_force_n": f_n.tolist(), "tangential_force_n": f_t.tolist(),
            "friction_coefficient": (f_t / np.maximum(f_n, MIN_FORCE_FOR_MU_N)).tolist()}
