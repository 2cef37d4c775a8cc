"""The oscillation step's state machine: the disk speed reference the derivative of the
stroke amplitude_mm sin(2 pi f t), and at its end the friction in each direction at
mid-stroke and the energy each cycle dissipates, from the disk encoder's track position.
Its schema, rules and family are `oscillation`'s; this module is imported only when a run
builds one (`registry.behaviour`)."""

from __future__ import annotations

import math

import numpy as np

from tribo.controller.harmonic_analysis import LOOP_BINS, PhaseBins, friction_series
from tribo.controller.steps.base import StepContext, StepFailed, TimedStep
from tribo.controller.steps.figures import RunningStats
from tribo.controller.steps.oscillation import OscillationStep, peak_disk_rad_s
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


class Oscillation(TimedStep):
    """The disk reciprocating; figures over the cycles after the first (the first alone
    when there is only one), summed as the periods come (constant memory, however long the
    step); a step that did not run one whole cycle has none.

    Mid-stroke is judged against the stroke the cycle before made (its centre and half its
    peak-to-peak), the first cycle's against the stroke asked."""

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
        whole = math.floor(spec.cycles + 1e-9)
        self._first = 1 if whole >= 2 else 0
        self._whole = whole
        self._cycle = -1  # the cycle the samples are in
        self._range = (-spec.amplitude_mm * M_PER_MM, spec.amplitude_mm * M_PER_MM)
        self._now = _Cycle()
        self._done: list[_Cycle] = []  # the cycles analysed, each with its figures
        self._loop = PhaseBins(spec.frequency_hz, LOOP_BINS, 3)  # x, F_n, F_t

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("oscillation with the specimen lifted")
        self._radius_m = ctx.rig.disk.track_radius_m
        self._peak_rad_s = peak_disk_rad_s(self.spec.amplitude_mm, self.spec.frequency_hz,
                                           self._radius_m)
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
        if self.done(ctx):
            self._close()
            ctx.set_disk_rpm(0.0)  # the disk left at rest
            return True
        t = self.elapsed_s
        cycle = math.floor(t * self.spec.frequency_hz + 1e-9)
        if cycle != self._cycle:
            self._close()
            self._cycle = cycle
        v = m.disk_speed_rad_s * self._radius_m
        self._now.add(x, v, m.normal_force_n, m.tangential_force_n, self._range, ctx.period_s)
        if self._first <= cycle < self._whole:
            self._loop.add(t, (x, m.normal_force_n, m.tangential_force_n))
        self._apply(ctx, x)
        return False

    def _close(self) -> None:
        """The cycle that ended: kept if it is analysed; its stroke judges the next one's
        mid-stroke."""
        now = self._now
        if now.samples:
            if self._first <= self._cycle < self._whole:
                self._done.append(now)
            self._range = (now.x_min, now.x_max)
        self._now = _Cycle()

    def finish(self, ctx: StepContext) -> None:
        self.figures = analyse(self._done, self.spec)
        if self.figures["oscillation_error"] is None:
            x, f_n, f_t = self._loop.means()
            self.plot = {"displacement_mm": (x * MM_PER_M).tolist(),
                         **friction_series(f_n, f_t)}


class _Cycle:
    """One cycle's sums: its stroke, mu at mid-stroke each way, the friction's work."""

    __slots__ = ("samples", "x_min", "x_max", "peak_m_s", "forward", "backward", "work_j")

    def __init__(self) -> None:
        self.samples = 0
        self.x_min, self.x_max = math.inf, -math.inf
        self.peak_m_s = 0.0
        self.forward = RunningStats()
        self.backward = RunningStats()
        self.work_j = 0.0

    def add(self, x: float, v: float, fn: float, ft: float, stroke: tuple[float, float],
            period_s: float) -> None:
        self.samples += 1
        self.x_min, self.x_max = min(self.x_min, x), max(self.x_max, x)
        self.peak_m_s = max(self.peak_m_s, abs(v))
        self.work_j += ft * v * period_s
        lo, hi = stroke
        half = 0.5 * (hi - lo)
        if fn >= MIN_FORCE_FOR_MU_N and abs(x - (lo + half)) <= MID_STROKE_SHARE * half:
            if v > 0.0:
                self.forward.add(ft / fn)
            elif v < 0.0:
                self.backward.add(-ft / fn)


def analyse(cycles: list[_Cycle], spec: OscillationStep) -> dict[str, float | str | None]:
    """The figures: the stroke's measured amplitude, its error against the one asked and
    whether the disk followed it, the peak speed, mu at mid-stroke in each direction (both
    as magnitudes) and their spread over the cycles, the energy one cycle dissipates (the
    friction force's work over the track, J)."""
    names = ("stroke_amplitude_mm", "stroke_error_pct", "stroke_followed", "peak_speed_m_s",
             "mu_forward", "mu_backward", "mu_forward_std", "mu_backward_std",
             "energy_per_cycle_j", "cycles_analysed")
    cycles = [c for c in cycles if c.samples >= 4]
    if not cycles:
        return {**dict.fromkeys(names), "oscillation_note": None,
                "oscillation_error": "the step ran less than one whole cycle of its "
                "oscillation: no figures"}
    forward = [c.forward.mean for c in cycles if c.forward.n]
    backward = [c.backward.mean for c in cycles if c.backward.n]

    def mean(values: list[float]) -> float | None:
        return float(np.mean(values)) if values else None

    def std(values: list[float]) -> float | None:
        return float(np.std(values, ddof=1)) if len(values) > 1 else None

    stroke_mm = float(np.mean([0.5 * (c.x_max - c.x_min) for c in cycles])) * MM_PER_M
    error_pct = 100.0 * (stroke_mm - spec.amplitude_mm) / spec.amplitude_mm
    followed = abs(error_pct) <= STROKE_TOLERANCE_PCT
    note = None if followed else (
        f"the disk did not follow the stroke: {stroke_mm:.3g} mm of the {spec.amplitude_mm:g} "
        f"mm asked ({error_pct:+.0f} %, beyond {STROKE_TOLERANCE_PCT:g} %); the friction "
        "figures are of the motion it made, not of the test asked")
    return {"stroke_amplitude_mm": stroke_mm, "stroke_error_pct": error_pct,
            "stroke_followed": followed, "oscillation_note": note,
            "peak_speed_m_s": mean([c.peak_m_s for c in cycles]), "mu_forward": mean(forward),
            "mu_backward": mean(backward), "mu_forward_std": std(forward),
            "mu_backward_std": std(backward),
            "energy_per_cycle_j": mean([c.work_j for c in cycles]),
            "cycles_analysed": len(cycles), "oscillation_error": None}
