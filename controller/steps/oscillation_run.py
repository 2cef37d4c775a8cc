"""The oscillation step's state machine: the disk speed reference the derivative of the
stroke amplitude_mm sin(2 pi f t), and at its end the friction in each direction at
mid-stroke and the energy each cycle dissipates, from the disk encoder's track position.
Its schema, rules and family are `oscillation`'s; this module is imported only when a run
builds one (`registry.behaviour`)."""

from __future__ import annotations

import math
from array import array

import numpy as np

from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.oscillation import OscillationStep
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.units import M_PER_MM, MM_PER_M, RAD_S_TO_RPM, TWO_PI

__all__ = ["Oscillation"]

MID_STROKE_SHARE = 0.25
"""Mid-stroke: within this share of the measured stroke amplitude of its centre, where the
speed is within 3 % of its peak (cos asin 0.25 = 0.97) (chosen: the friction of one speed
in each direction, far from the reversals' presliding)."""
STROKE_TOLERANCE_PCT = 20.0
"""A stroke the disk followed: its measured amplitude within this of the one asked (chosen:
a fifth; beyond it the friction was measured at a stroke and speed the test did not ask,
and the figures say so)."""
PLOT_BINS = 100
"""The friction loop: the cycles analysed averaged by phase into this many bins (chosen: a
loop drawn smooth, 3.6 degrees a point)."""


class Oscillation(TimedStep):
    """The disk reciprocating; figures over the cycles after the first (the first alone
    when there is only one), a step that did not run one whole cycle has none."""

    kind = "oscillation"

    def __init__(self, spec: OscillationStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.cycles / spec.frequency_hz
        self._omega = TWO_PI * spec.frequency_hz
        self._peak_rad_s = 0.0  # the disk's peak speed reference, set at the start
        self._radius_m = 0.0
        self._angle0 = 0.0
        self._gain_per_s = 0.0
        self._t = array("d")
        self._x = array("d")  # the track's position from where the step began, m
        self._v = array("d")
        self._fn = array("d")
        self._ft = array("d")

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("oscillation with the specimen lifted")
        self._radius_m = ctx.rig.disk.track_radius_m
        self._peak_rad_s = self.spec.amplitude_mm * M_PER_MM * self._omega / self._radius_m
        self._angle0 = ctx.meas.disk_angle_rad
        # the position loop's P gain: a quarter of the speed loop's bandwidth, 1 / (4 T_eq)
        # with T_eq = 4 T_sigma its equivalent lag under the symmetrical optimum
        t_sigma = ctx.rig.disk.torque_lag_s + ctx.period_s
        self._gain_per_s = 1.0 / (16.0 * t_sigma)
        self._apply(ctx)

    def _apply(self, ctx: StepContext, x_m: float = 0.0) -> None:
        """The speed loop's reference: the stroke's speed, and the position loop's
        correction of the track's position against the stroke's (disk rad/s)."""
        phase = self._omega * self.elapsed_s
        x_ref = self._peak_rad_s / self._omega * math.sin(phase)
        error = x_ref - x_m / self._radius_m  # disk rad
        ctx.set_disk_rpm((self._peak_rad_s * math.cos(phase) + self._gain_per_s * error)
                         * RAD_S_TO_RPM)

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        x = (m.disk_angle_rad - self._angle0) * self._radius_m
        self._t.append(self.elapsed_s)
        self._x.append(x)
        self._v.append(m.disk_speed_rad_s * self._radius_m)
        self._fn.append(m.normal_force_n)
        self._ft.append(m.tangential_force_n)
        done = self.done(ctx)
        if done:
            ctx.set_disk_rpm(0.0)  # the disk left at rest
        else:
            self._apply(ctx, x)
        return done

    def finish(self, ctx: StepContext) -> None:
        arrays = [np.frombuffer(a) for a in (self._t, self._x, self._v, self._fn, self._ft)]
        self.figures = analyse(*arrays, self.spec, ctx.period_s)
        if self.figures.get("oscillation_error") is None:
            self.plot = friction_loop(*arrays, self.spec)


def _cycles(t: np.ndarray, spec: OscillationStep) -> list[slice]:
    """Each whole cycle analysed: those after the first, or the first when it is the only
    one."""
    whole = math.floor(t[-1] * spec.frequency_hz + 1e-9) if t.size else 0
    edges = np.searchsorted(t, np.arange(whole + 1) / spec.frequency_hz - 1e-9)
    cycles = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return cycles[1:] if len(cycles) > 1 else cycles


def analyse(t: np.ndarray, x: np.ndarray, v: np.ndarray, fn: np.ndarray, ft: np.ndarray,
            spec: OscillationStep, period_s: float) -> dict[str, float | str | None]:
    """The figures: the stroke's measured amplitude, its error against the one asked and
    whether the disk followed it, the peak speed, mu at mid-stroke in each direction (both
    as magnitudes) and their spread over the cycles, the energy one cycle dissipates (the
    friction force's work over the track, J)."""
    names = ("stroke_amplitude_mm", "stroke_error_pct", "stroke_followed", "peak_speed_m_s",
             "mu_forward", "mu_backward", "mu_forward_std", "mu_backward_std",
             "energy_per_cycle_j", "cycles_analysed")
    cycles = [c for c in _cycles(t, spec) if c.stop - c.start >= 4]
    if not cycles:
        return {**dict.fromkeys(names), "oscillation_note": None,
                "oscillation_error": "the step ran less than one whole cycle of its "
                "oscillation: no figures"}
    forward, backward, energy, strokes, peaks = [], [], [], [], []
    for c in cycles:
        xc, vc, fnc, ftc = x[c], v[c], fn[c], ft[c]
        half = 0.5 * float(np.ptp(xc))
        centre = float(xc.min()) + half
        mid = (np.abs(xc - centre) <= MID_STROKE_SHARE * half) & (fnc >= MIN_FORCE_FOR_MU_N)
        mu = np.zeros_like(ftc)
        np.divide(ftc, fnc, out=mu, where=fnc >= MIN_FORCE_FOR_MU_N)
        ahead, back = mid & (vc > 0.0), mid & (vc < 0.0)
        if ahead.any():
            forward.append(float(mu[ahead].mean()))
        if back.any():
            backward.append(float(-mu[back].mean()))
        energy.append(float(np.sum(ftc * vc) * period_s))
        strokes.append(half)
        peaks.append(float(np.abs(vc).max()))

    def mean(values: list[float]) -> float | None:
        return float(np.mean(values)) if values else None

    def std(values: list[float]) -> float | None:
        return float(np.std(values, ddof=1)) if len(values) > 1 else None

    stroke_mm = float(np.mean(strokes)) * MM_PER_M
    error_pct = 100.0 * (stroke_mm - spec.amplitude_mm) / spec.amplitude_mm
    followed = abs(error_pct) <= STROKE_TOLERANCE_PCT
    note = None if followed else (
        f"the disk did not follow the stroke: {stroke_mm:.3g} mm of the {spec.amplitude_mm:g} "
        f"mm asked ({error_pct:+.0f} %, beyond {STROKE_TOLERANCE_PCT:g} %); the friction "
        "figures are of the motion it made, not of the test asked")
    return {"stroke_amplitude_mm": stroke_mm, "stroke_error_pct": error_pct,
            "stroke_followed": followed, "oscillation_note": note,
            "peak_speed_m_s": mean(peaks), "mu_forward": mean(forward),
            "mu_backward": mean(backward), "mu_forward_std": std(forward),
            "mu_backward_std": std(backward), "energy_per_cycle_j": mean(energy),
            "cycles_analysed": len(cycles), "oscillation_error": None}


def friction_loop(t: np.ndarray, x: np.ndarray, v: np.ndarray, fn: np.ndarray,
                  ft: np.ndarray, spec: OscillationStep) -> dict[str, list[float]]:
    """F_t and mu against the track's position over the cycles analysed, averaged by
    phase (PLOT_BINS): the friction loop, whose area is the energy a cycle dissipates."""
    cycles = _cycles(t, spec)
    keep = np.concatenate([np.arange(c.start, c.stop) for c in cycles])
    phase = (t[keep] * spec.frequency_hz) % 1.0
    bins = np.minimum((phase * PLOT_BINS).astype(np.int64), PLOT_BINS - 1)
    counts = np.bincount(bins, minlength=PLOT_BINS)
    filled = counts > 0

    def binned(values: np.ndarray) -> np.ndarray:
        return np.bincount(bins, weights=values[keep], minlength=PLOT_BINS)[filled] / counts[
            filled]

    f_n, f_t = binned(fn), binned(ft)
    return {"displacement_mm": (binned(x) * MM_PER_M).tolist(),
            "tangential_force_n": f_t.tolist(),
            "friction_coefficient": (f_t / np.maximum(f_n, MIN_FORCE_FOR_MU_N)).tolist()}
