"""The presliding step's state machine: the track's displacement held to amplitude_um
sin(2 pi f t) through the disk motor's torque, then the optional breakaway ramp; at its end
the contact's tangential stiffness, the energy a loop dissipates and the breakaway, from
the disk encoder's track position and the load cell's tangential force. Its schema, rules
and family are `presliding`'s; this module is imported only when a run builds one
(`registry.behaviour`).

Why not the speed loop: at micrometres the contact is a spring far stiffer than the speed
loop's integral makes the disk (sigma0 F_n, 1e6 N/m and more at the track, against some
1e4 N/m), so a speed reference barely moves it. The loop here is a cascade on the
disk's torque, bypassing the speed loop: an inner tangential force loop (the motor's torque
is the pad's force times r / i_bd while the disk sticks, whatever the contact's stiffness:
a feedforward of that, and an integral of the force error against the drive's own
friction) under an outer displacement loop whose force is the stiffness the cycle before
measured times the displacement asked, plus an integral of the displacement error. The
first cycle runs on a guess of the stiffness and is not analysed."""

from __future__ import annotations

import math

import numpy as np

from tribo.controller.harmonic_analysis import LOOP_BINS, PhaseBins, friction_series
from tribo.controller.steps.base import Step, StepContext, StepFailed
from tribo.controller.steps.presliding import (
    BREAKAWAY_MU_LIMIT,
    REST_S,
    REST_TIMEOUT_S,
    UNLOAD_HOLD_S,
    UNLOAD_S,
    PreslidingStep,
)
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.units import M_PER_UM, TWO_PI, UM_PER_M

__all__ = ["Presliding"]

STIFFNESS_GUESS_PER_M = 5e4
"""The first cycle's stiffness per newton of normal force, 1/m: a metal contact's sigma0
(1e4 to 1e6 1/m in the literature on presliding; the loop follows within a few cycles
from a guess ten times off, and the first cycle is not analysed) (chosen)."""
STIFFNESS_STEP = 4.0
"""A cycle's stiffness estimate moves the loop's by at most this factor (chosen: a cycle
that slipped or stuck in the drive does not throw the loop far)."""
MIDDLE_SHARE = 0.5
"""The stiffness is the slope of F_T on x where the displacement asked is within this share
of its amplitude of the centre, each branch with its own intercept (chosen: the middle
half; there the contact's deflection passes zero and the slope is its initial stiffness,
which the whole loop's slope underestimates by its curvature: at an amplitude of two
thirds of mu_s / sigma0 the whole loop gives 0.82 sigma0, the middle halves 0.93)."""
STILL_COUNTS = 1.0
"""The disk is still: its speed within this many counts of its encoder per period."""
SETTLED_SHARE = 0.1
"""A cycle ran on the contact's stiffness: the one it measured within this share of the
loop's (chosen: a tenth; the loop's amplitude then within some percent of the one asked,
and the cycle is analysed)."""
FOLLOW_TOLERANCE_PCT = 20.0
"""The displacement the contact followed: its measured amplitude within this of the one
asked (chosen: a fifth, as for an oscillation's stroke)."""
SLIP_AMPLITUDES = 2.0
"""The track slid: its displacement error beyond this many amplitudes plus SLIP_MARGIN_M
(chosen: the loop on a stiffness guess five times off still stays within one amplitude;
the step stops and says the contact slid)."""
SLIP_MARGIN_M = 2e-6
BREAKAWAY_SPEED_M_S = 1e-3
"""Breakaway: the track's speed beyond this (chosen: 1 mm/s, 15 counts per period of the
reference rig's disk encoder at the track, some thirty times a presliding cycle's speed)."""
BREAKAWAY_ENCODER_COUNTS = 8.0
"""... or beyond this many counts of the disk encoder per period (a coarser encoder)."""


class Presliding(Step):
    """rest (the speed loop stops the disk, until it stays still) -> unload (the
    tangential force the stop left brought to zero: the contact relaxed, the loop's cycles
    about its centre) -> cycles (the displacement) -> ramp (optional, to breakaway); figures
    over the cycles after the first, summed as the periods come (constant memory, however
    long the step)."""

    kind = "presliding"

    def __init__(self, spec: PreslidingStep) -> None:
        super().__init__()
        self.spec = spec
        self.cycles_s = spec.cycles / spec.frequency_hz
        self._omega = TWO_PI * spec.frequency_hz
        self._amplitude_m = spec.amplitude_um * M_PER_UM
        self._phase = "rest"
        self._phase_from_s = 0.0  # when the phase began (the step's elapsed time)
        self._cycles_from_s: float | None = None  # when the cycles began, once they ended
        self._still_s = 0.0  # how long the disk has been still, at rest
        self._radius_m = 0.0
        self._lever_m = 0.0  # disk motor torque per track force
        self._count_m = 0.0
        self._angle0 = 0.0
        self._unload_from_n = 0.0
        self._stiffness_n_per_m = 0.0  # the outer loop's, updated each cycle
        self._scale = 1.0  # the feedforward's correction of the amplitude, each cycle
        self._x_gain_per_s = 0.0
        self._f_gain_per_s = 0.0
        self._x_integral_m = 0.0
        self._f_integral_n = 0.0
        self._cycle = 0
        self._cycle_samples = 0  # a whole cycle's, set at the start
        self._now = _Cycle()
        self._done: list[_Cycle] = []
        self._still_n = -math.inf  # the most force a cycle that did not move took
        self._still_cycles = 0  # how many did not move
        self._loop = PhaseBins(spec.frequency_hz, LOOP_BINS, 3)  # x, F_n, F_t
        self._slid: str | None = None
        self._ramp: _Ramp | None = None

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("presliding with the specimen lifted")
        disk = ctx.rig.disk
        self._radius_m = disk.track_radius_m
        self._lever_m = disk.track_radius_m / disk.belt_ratio
        # the inner force loop's integral gain at the speed loop's bandwidth, 1 / (4 T_eq)
        # with T_eq = 4 T_sigma; the outer displacement loop's half of it
        t_sigma = disk.torque_lag_s + ctx.period_s
        self._f_gain_per_s = 1.0 / (16.0 * t_sigma)
        self._x_gain_per_s = 0.5 * self._f_gain_per_s
        self._coulomb_nm = disk.coulomb_torque_nm
        self._cycle_samples = round(1.0 / (self.spec.frequency_hz * ctx.period_s))
        count_m = TWO_PI / disk.disk_encoder_counts_per_rev * self._radius_m
        self._count_m = count_m  # a count of the disk encoder at the track
        self._still_m_s = STILL_COUNTS * count_m / ctx.period_s
        self._breakaway_m_s = max(BREAKAWAY_SPEED_M_S,
                                  BREAKAWAY_ENCODER_COUNTS * count_m / ctx.period_s)
        ctx.set_disk_rpm(0.0)

    def _track_m(self, ctx: StepContext) -> float:
        return (ctx.meas.disk_angle_rad - self._angle0) * self._radius_m

    def _apply(self, ctx: StepContext, force_ref_n: float, force_n: float,
               direction: float = 0.0) -> None:
        """The inner loop: the torque that holds `force_ref_n` on the pad while it sticks,
        the drive's Coulomb friction (the model's) in the `direction` the track is moved,
        and the integral of the force error (what the model's friction misses)."""
        self._f_integral_n += self._f_gain_per_s * (force_ref_n - force_n) * ctx.period_s
        ctx.disk.set_torque_mode((force_ref_n + self._f_integral_n) * self._lever_m
                                 + direction * self._coulomb_nm)

    def _enter(self, phase: str) -> None:
        if self._phase == "cycles":
            self._cycles_from_s = self._phase_from_s
        self._phase = phase
        self._phase_from_s = self.elapsed_s

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        t = self.elapsed_s - self._phase_from_s
        if self._phase == "rest":
            speed = abs(m.disk_speed_rad_s) * self._radius_m
            self._still_s = self._still_s + ctx.period_s if speed <= self._still_m_s else 0.0
            if self._still_s >= REST_S:
                # the speed loop's torque taken over without a jump
                self._unload_from_n = m.tangential_force_n
                self._f_integral_n = ctx.disk.torque_nm / self._lever_m - m.tangential_force_n
                self._enter("unload")
                self._apply(ctx, m.tangential_force_n, m.tangential_force_n)
            elif t >= REST_TIMEOUT_S:
                raise StepFailed(f"the disk did not come to rest within {REST_TIMEOUT_S:g} s "
                                 "for the presliding")
            return False
        if self._phase == "unload":
            share = min(t / UNLOAD_S, 1.0)
            self._apply(ctx, (1.0 - share) * self._unload_from_n, m.tangential_force_n)
            if t >= UNLOAD_S + UNLOAD_HOLD_S:
                self._angle0 = m.disk_angle_rad
                self._stiffness_n_per_m = STIFFNESS_GUESS_PER_M * max(m.normal_force_n,
                                                                      MIN_FORCE_FOR_MU_N)
                self._enter("cycles")
            return False
        x = self._track_m(ctx)
        if self._phase == "ramp":
            return self._ramp_update(ctx, x)
        if self._slid is not None or t >= self.cycles_s - 0.5 * ctx.period_s:
            self._close()
            if self._slid is None and self.spec.breakaway_mu_per_s is not None:
                self._ramp = _Ramp(x, m.tangential_force_n)
                self._enter("ramp")
                return self._ramp_update(ctx, x)
            ctx.set_disk_rpm(0.0)  # the disk left at rest, held by the speed loop
            return True
        cycle = math.floor(t * self.spec.frequency_hz + 1e-9)
        if cycle != self._cycle:
            self._close()
            self._cycle = cycle
        x_ref = self._amplitude_m * math.sin(self._omega * t)
        error = x_ref - x
        if abs(error) > SLIP_AMPLITUDES * self._amplitude_m + SLIP_MARGIN_M:
            self._slid = (f"the track slid {t:.3g} s into the cycles: "
                          f"{x * UM_PER_M:.3g} um from their start where {x_ref * UM_PER_M:.3g} "
                          f"um was asked, under F_T = {m.tangential_force_n:.3g} N; the "
                          "amplitude is beyond this pair's presliding (lower amplitude_um)")
            ctx.set_disk_rpm(0.0)
            return True
        self._now.add(x, m.normal_force_n, m.tangential_force_n, self._omega * t)
        if cycle >= 1:
            self._loop.add(t, (x, m.normal_force_n, m.tangential_force_n))
        self._x_integral_m += self._x_gain_per_s * error * ctx.period_s
        force_ref = self._stiffness_n_per_m * (self._scale * x_ref + self._x_integral_m)
        self._apply(ctx, force_ref, m.tangential_force_n,
                    math.copysign(1.0, math.cos(self._omega * t)))
        return False

    def _close(self) -> None:
        """The cycle that ended: its stiffness the loop's next (within STIFFNESS_STEP of
        the last); a cycle that ran on the stiffness it measured (within SETTLED_SHARE) is
        settled: its amplitude corrects the feedforward's, and it is analysed (the first
        cycle never: it ran on a guess)."""
        now = self._now
        self._now = _Cycle()
        if now.samples < max(4, self._cycle_samples - 1):  # a cycle the step cut short
            return
        measured = now.loop_stiffness_n_per_m()
        if measured is None or now.amplitude_m() < self._count_m:  # the track did not move
            self._still_n = max(self._still_n, now.f_max)
            self._still_cycles += 1
            return
        if not measured > 0.0:
            return
        k = self._stiffness_n_per_m
        self._stiffness_n_per_m = min(max(measured, k / STIFFNESS_STEP), k * STIFFNESS_STEP)
        if abs(measured / k - 1.0) > SETTLED_SHARE:
            return
        made = now.amplitude_m()
        if made > 0.0:  # a secant step on the amplitude: the loop's lag, learnt
            self._scale = min(max(self._scale * self._amplitude_m / made, 0.5), 2.0)
        if self._cycle >= 1:
            self._done.append(now)

    def _ramp_update(self, ctx: StepContext, x: float) -> bool:
        """The tangential force ramped until the track slides (or the ramp's limit)."""
        m = ctx.meas
        ramp = self._ramp
        ramp.add(x, m.tangential_force_n, ctx.period_s)
        speed = abs(m.disk_speed_rad_s) * self._radius_m
        threshold = self._breakaway_m_s
        limit = BREAKAWAY_MU_LIMIT * max(m.normal_force_n, MIN_FORCE_FOR_MU_N)
        if speed > threshold:
            ramp.broke = True
        force_ref = ramp.force0_n + self.spec.breakaway_mu_per_s * max(
            m.normal_force_n, MIN_FORCE_FOR_MU_N) * ramp.elapsed_s
        if ramp.broke or force_ref > limit:
            ramp.ended = True
            ramp.normal_force_n = m.normal_force_n
            ctx.set_disk_rpm(0.0)
            return True
        self._apply(ctx, force_ref, m.tangential_force_n, 1.0)
        return False

    def finish(self, ctx: StepContext) -> None:
        if ctx.disk.torque_ref_nm is not None:  # aborted in torque mode: the loop back
            ctx.set_disk_rpm(0.0)
        self.figures = analyse(self._done, self.spec, self._slid, self._ramp, self._still_n,
                               self._still_cycles)
        self.figures["cycles_start_s"] = (self._phase_from_s if self._phase == "cycles"
                                          else self._cycles_from_s)
        if self.figures["presliding_error"] is None:
            x, f_n, f_t = self._loop.means()
            self.plot = {"displacement_um": (x * UM_PER_M).tolist(),
                         **friction_series(f_n, f_t)}


class _Line:
    """Sums for a least-squares line of F_T on x."""

    __slots__ = ("n", "sx", "sf", "sxx", "sxf")

    def __init__(self) -> None:
        self.n = 0
        self.sx = self.sf = self.sxx = self.sxf = 0.0

    def add(self, x: float, ft: float) -> None:
        self.n += 1
        self.sx += x
        self.sf += ft
        self.sxx += x * x
        self.sxf += x * ft

    def centred(self) -> tuple[float, float]:
        """(S_xx, S_xf) about the means: a slope's denominator and numerator."""
        if self.n == 0:
            return 0.0, 0.0
        return (self.sxx - self.sx * self.sx / self.n, self.sxf - self.sx * self.sf / self.n)


def slope(lines: list[_Line]) -> float | None:
    """The common slope of lines with each its own intercept (None without a spread)."""
    sxx = sxf = 0.0
    for line in lines:
        cxx, cxf = line.centred()
        sxx += cxx
        sxf += cxf
    return sxf / sxx if sxx > 0.0 else None


class _Cycle:
    """One cycle's sums: the displacement's and the force's fundamentals, the force's top,
    the line of F_T on x over the whole loop (the loop's own stiffness) and over each
    branch's middle half (the contact's stiffness where its deflection passes zero), the
    loop's work, the normal force."""

    __slots__ = ("samples", "f_max", "loop", "forward", "backward", "work_j", "last_x", "fn",
                 "x_sin", "x_cos", "f_sin", "f_cos")

    def __init__(self) -> None:
        self.samples = 0
        self.f_max = -math.inf
        self.loop = _Line()
        self.forward = _Line()
        self.backward = _Line()
        self.work_j = 0.0
        self.last_x: float | None = None
        self.fn = 0.0
        self.x_sin = self.x_cos = self.f_sin = self.f_cos = 0.0

    def add(self, x: float, fn: float, ft: float, phase: float) -> None:
        self.samples += 1
        sin, cos = math.sin(phase), math.cos(phase)
        self.x_sin += x * sin
        self.x_cos += x * cos
        self.f_sin += ft * sin
        self.f_cos += ft * cos
        self.f_max = max(self.f_max, ft)
        self.loop.add(x, ft)
        if abs(sin) <= MIDDLE_SHARE:
            (self.forward if cos > 0.0 else self.backward).add(x, ft)
        self.fn += fn
        if self.last_x is not None:
            self.work_j += ft * (x - self.last_x)
        self.last_x = x

    def amplitude_m(self) -> float:
        """The displacement's amplitude at the step's frequency (its Fourier coefficient
        over the cycle: the encoder's counts and the loop's distortion averaged out)."""
        return 2.0 * math.hypot(self.x_sin, self.x_cos) / self.samples

    def complex_stiffness_n_per_m(self) -> complex | None:
        """F_T's fundamental over the displacement's: its real part the loop's storage
        stiffness, its imaginary part the loss (what the loop dissipates, in quadrature)."""
        x = complex(self.x_sin, self.x_cos)
        return complex(self.f_sin, self.f_cos) / x if x != 0 else None

    def force_amplitude_n(self) -> float:
        """F_T's amplitude at the step's frequency (the load cell's noise averaged out)."""
        return 2.0 * math.hypot(self.f_sin, self.f_cos) / self.samples

    def loop_stiffness_n_per_m(self) -> float | None:
        return slope([self.loop])

    def stiffness_n_per_m(self) -> float | None:
        return slope([self.forward, self.backward])


class _Ramp:
    """The breakaway ramp's record: its start, the largest force and where it came, and
    how it ended (broke away, or reached its limit; neither: it was cut short)."""

    __slots__ = ("x0", "force0_n", "elapsed_s", "peak_n", "peak_x", "broke", "ended",
                 "normal_force_n")

    def __init__(self, x0: float, force0_n: float) -> None:
        self.x0 = x0
        self.force0_n = force0_n
        self.elapsed_s = 0.0
        self.peak_n = -math.inf
        self.peak_x = x0
        self.broke = False
        self.ended = False
        self.normal_force_n = 0.0

    def add(self, x: float, ft: float, period_s: float) -> None:
        self.elapsed_s += period_s
        if ft > self.peak_n:
            self.peak_n, self.peak_x = ft, x


def analyse(cycles: list[_Cycle], spec: PreslidingStep, slid: str | None,
            ramp: _Ramp | None, still_n: float = -math.inf, still_cycles: int = 0
            ) -> dict[str, float | str | bool | None]:
    """The figures: the displacement's measured amplitude (its fundamental), its error
    against the one asked and whether the contact followed it, the tangential force's
    amplitude (its fundamental), the stiffness (the slope of F_T on the displacement over
    the branches' middle halves of the cycles analysed, with the 95 % interval of the mean of its
    per-cycle values) and as sigma0 (per newton of the mean normal force), the loop's
    dynamic stiffness (the force's amplitude over the displacement's, both fundamentals:
    below the stiffness by the loop's curvature) and its loss part (in quadrature with the
    displacement), the energy one loop
    dissipates (the work of F_T over the displacement), and the breakaway ramp's force, mu
    and displacement from the ramp's start. `still_n`: the most force a cycle took that did
    not move the track (a contact rigid to the encoder), `still_cycles` how many did not
    (among cycles that did: the track stopped following, a jam or an encoder lost)."""
    names = ("displacement_amplitude_um", "displacement_error_pct", "displacement_followed",
             "force_amplitude_n", "stiffness_n_per_m", "stiffness_ci95_n_per_m",
             "sigma0_per_m", "sigma0_ci95_per_m", "dynamic_stiffness_n_per_m",
             "loss_stiffness_n_per_m",
             "loop_energy_j", "normal_force_n", "cycles_analysed", "presliding_note")
    breakaway = _breakaway(ramp)
    cycles = [c for c in cycles if c.stiffness_n_per_m() is not None]
    error = slid
    if error is None and not cycles:
        error = ("no cycle of the presliding ran on the stiffness it measured (within "
                 f"{SETTLED_SHARE:.0%}: the loop adapts over the first cycles, and at a very "
                 "low frequency the contact's creep may keep it from settling; ask more cycles "
                 "or a higher frequency_hz): no figures")
        if still_n > -math.inf:
            error = (f"the track did not move under F_T up to {still_n:.3g} N: the contact is "
                     "rigid to the disk encoder (no presliding it can see), or the disk is "
                     "held (a jam): no figures")
    if error is not None:
        return {**dict.fromkeys(names), **breakaway, "presliding_error": error}
    stiffness = slope([line for c in cycles for line in (c.forward, c.backward)])
    per_cycle = [c.stiffness_n_per_m() for c in cycles]
    ci = None
    if len(per_cycle) > 1:
        from scipy.stats import t as student  # lazy: scipy's import is slow

        ci = float(student.ppf(0.975, len(per_cycle) - 1) * np.std(per_cycle, ddof=1)
                   / math.sqrt(len(per_cycle)))
    fn = sum(c.fn for c in cycles) / sum(c.samples for c in cycles)
    amplitude_m = float(np.mean([c.amplitude_m() for c in cycles]))
    force_amplitude = float(np.mean([c.force_amplitude_n() for c in cycles]))
    amplitude_um = amplitude_m * UM_PER_M
    error_pct = 100.0 * (amplitude_um - spec.amplitude_um) / spec.amplitude_um
    followed = abs(error_pct) <= FOLLOW_TOLERANCE_PCT
    notes = [] if followed else [
        f"the contact did not follow the displacement: {amplitude_um:.3g} um of the "
        f"{spec.amplitude_um:g} um asked ({error_pct:+.0f} %, beyond "
        f"{FOLLOW_TOLERANCE_PCT:g} %); the stiffness is of the motion it made"]
    if still_cycles:
        followed = False
        notes.append(f"{still_cycles} cycle(s) did not move the track under F_T up to "
                     f"{still_n:.3g} N where the others moved it (a jam, or the disk encoder "
                     f"lost): the figures are of the {len(cycles)} that did")
    note = "; ".join(notes) or None
    per_n = max(fn, MIN_FORCE_FOR_MU_N)
    return {"displacement_amplitude_um": amplitude_um, "displacement_error_pct": error_pct,
            "displacement_followed": followed, "force_amplitude_n": force_amplitude,
            "stiffness_n_per_m": stiffness, "stiffness_ci95_n_per_m": ci,
            "sigma0_per_m": stiffness / per_n,
            "sigma0_ci95_per_m": None if ci is None else ci / per_n,
            "dynamic_stiffness_n_per_m": force_amplitude / amplitude_m if amplitude_m > 0.0
            else None,
            "loss_stiffness_n_per_m": _mean_or_none(
                [k.imag for c in cycles if (k := c.complex_stiffness_n_per_m()) is not None]),
            "loop_energy_j": float(np.mean([c.work_j for c in cycles])),
            "normal_force_n": fn, "cycles_analysed": len(cycles), "presliding_note": note,
            "presliding_error": None, **breakaway}


def _mean_or_none(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _breakaway(ramp: _Ramp | None) -> dict[str, float | bool | str | None]:
    """The ramp's figures (all None without a ramp; the force and displacement None when
    the contact did not break away before the ramp's limit, and `broke_away` too, with a
    note, when the ramp was cut short)."""
    figures: dict[str, float | bool | str | None] = {
        "broke_away": None, "breakaway_force_n": None, "breakaway_mu": None,
        "breakaway_displacement_um": None, "breakaway_note": None}
    if ramp is None:
        return figures
    if not ramp.ended:
        figures["breakaway_note"] = (
            f"the ramp was cut short {ramp.elapsed_s:.3g} s in, at F_T {ramp.peak_n:.3g} N at "
            "most, before the track slid or the ramp reached its limit: no breakaway measured")
        return figures
    if not ramp.broke:
        figures["broke_away"] = False
        figures["breakaway_note"] = (f"the contact held to the ramp's limit, mu "
                                     f"{BREAKAWAY_MU_LIMIT:g}, without sliding")
        return figures
    figures.update({
        "broke_away": True, "breakaway_force_n": ramp.peak_n,
        "breakaway_mu": ramp.peak_n / max(ramp.normal_force_n, MIN_FORCE_FOR_MU_N),
        "breakaway_displacement_um": (ramp.peak_x - ramp.x0) * UM_PER_M})
    return figures
