"""Recipe steps as small state machines, advanced once per period by the engine.

Each step sets the references of the two loops through the `StepContext`, says when it is
done, and keeps the figures of its own part of the run (design notes, lesson 2). Figures
come from measured signals only, like the paper's plots.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable
from concurrent.futures import Executor, Future
from typing import Any

import numpy as np

from tribo.controller import recipe as r
from tribo.controller.config import ControllerConfig
from tribo.controller.disk_control import DiskSpeedController
from tribo.controller.feedforward import DiskFeedforward, DiskProfile
from tribo.controller.interlocks import DISK, LOAD_CELL, VERTICAL, VERTICAL_ENCODER
from tribo.controller.model import RigModel
from tribo.controller.rig_io import Measurement
from tribo.controller.stribeck import StribeckCurve, process_stribeck, swept_span_m_s
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.tuning import Tuning
from tribo.controller.units import M_PER_MM, M_PER_UM, MM_PER_M, S_PER_MIN, TWO_PI, UM_PER_M
from tribo.controller.units import RPM_TO_RAD_S as RPM
from tribo.controller.vertical_control import VerticalController


class StepFailed(RuntimeError):
    """A step could not do what it was asked (no contact within its timeout, ...)."""


class StepContext:
    """What a step may read and command: the measurements, the two loops, the run's state."""

    def __init__(
        self,
        rig: RigModel,
        ctrl: ControllerConfig,
        tuning: Tuning,
        vertical: VerticalController,
        disk: DiskSpeedController,
        profile: DiskProfile | None,
        emit,
    ) -> None:
        self.rig = rig
        self.ctrl = ctrl
        self.tuning = tuning
        self.period_s = rig.sampling.period_s
        self.vertical = vertical
        self.disk = disk
        self.profile = profile
        self.emit = emit  # emit(kind, message, **data)
        self.meas = Measurement()
        self.t_s = 0.0
        self.sliding_distance_m = 0.0  # since the run started (the engine's, each period)
        self.in_contact = False
        self.force_ref_n = 0.0
        self.contact_angle_rad: float | None = None
        self.spindle_ratio_rad_per_m = rig.spindle_ratio_rad_per_m
        self.stribeck: list[StribeckCurve] = []
        # the load cell's zero offsets the engine removes, and how a tare changes them
        self.load_cell_offsets_n = (rig.load_cell.normal_offset_n,
                                    rig.load_cell.tangential_offset_n)
        self.on_tare: Callable[[float, float], None] | None = None
        # where a step's end-of-step analysis runs: None, at once (headless runs, tests); an
        # executor (the real-time loop's worker thread), so that no control period waits
        # for it; `wait_analyses` collects what is pending before a run's results are read
        self.analysis: Executor | None = None
        self._pending: list[Future[None]] = []
        if ctrl.feedforward and profile is not None:
            self.attach_feedforward(profile)

    def run_later(self, job: Callable[[], None]) -> None:
        """Run an analysis that only writes figures and curves, on `analysis` if set."""
        if self.analysis is None:
            job()
        else:
            self._pending.append(self.analysis.submit(job))

    def wait_analyses(self) -> None:
        """Until every analysis handed to `run_later` is done (its error raised here)."""
        pending, self._pending = self._pending, []
        for job in pending:
            job.result()

    def set_load_cell_offsets(self, normal_n: float, tangential_n: float) -> None:
        """A tare's result: the engine removes these offsets from the next reading on."""
        self.load_cell_offsets_n = (normal_n, tangential_n)
        if self.on_tare is not None:
            self.on_tare(normal_n, tangential_n)

    def attach_feedforward(self, profile: DiskProfile) -> None:
        self.vertical.feedforward = DiskFeedforward(profile, self.tuning.t_e_omega_s)

    def set_disk_rpm(self, rpm: float) -> None:
        self.disk.set_speed_ref(rpm * RPM)

    @property
    def disk_ref_rpm(self) -> float:
        return self.disk.speed_ref_rad_s / RPM

    @property
    def carrier_travel_m(self) -> float:
        return self.meas.vertical_angle_rad / self.spindle_ratio_rad_per_m


class Step:
    """Base: timing, and the interface the engine calls."""

    kind = "step"

    def __init__(self) -> None:
        self.elapsed_s = 0.0
        self.figures: dict[str, float | int | bool | str | None] = {}
        self.plot: dict[str, Any] = {}  # plot series (JSON-ready), for the record

    def start(self, ctx: StepContext) -> None:
        """Called once, in the period the step begins."""

    def update(self, ctx: StepContext) -> bool:
        """Called every period after the measurement; True when the step is done."""
        raise NotImplementedError

    def finish(self, ctx: StepContext) -> None:
        """Called once when the step ends (done or aborted): complete the figures."""


class ForceStats:
    """Running RMS / peak of the normal-force deviation from its reference."""

    __slots__ = ("n", "sum_sq", "peak")

    def __init__(self) -> None:
        self.n = 0
        self.sum_sq = 0.0
        self.peak = 0.0

    def add(self, deviation: float) -> None:
        self.n += 1
        self.sum_sq += deviation * deviation
        a = abs(deviation)
        if a > self.peak:
            self.peak = a

    def rms(self) -> float | None:
        return math.sqrt(self.sum_sq / self.n) if self.n else None


class RiseTimer:
    """90 % rise time and overshoot of a response to a reference change start -> target.

    The overshoot is in the unit of the quantity that overshoots (N for a force, rpm for a
    disk speed: `overshoot_n`, `overshoot_rpm`), as a touchdown's is: one unit per kind,
    comparable with the interlocks' limits whatever the size of the change."""

    __slots__ = ("start", "target", "rise_time_s", "extreme")

    def __init__(self, start: float, target: float) -> None:
        self.start = start
        self.target = target
        self.rise_time_s: float | None = None
        self.extreme = start

    def add(self, t_s: float, value: float) -> None:
        span = self.target - self.start
        if span == 0.0:
            return
        progress = (value - self.start) / span
        if self.rise_time_s is None and progress >= 0.9:
            self.rise_time_s = t_s
        if (value - self.extreme) * span > 0.0:
            self.extreme = value

    def overshoot(self) -> float | None:
        """How far the response went past the target, in the response's unit (0: never
        past it; None: no change was asked)."""
        span = self.target - self.start
        if span == 0.0:
            return None
        past = self.extreme - self.target
        return max(0.0, past if span > 0.0 else -past)


class Touchdown(Step):
    """Fig. 8: lower fast in speed mode with the disk held, detect contact by a force
    threshold, stop (or briefly reverse) for 2 T_ew, then hand over to force control; done
    once the force has stayed within the settle band for the settle time."""

    kind = "touchdown"

    def __init__(self, spec: r.TouchdownStep) -> None:
        super().__init__()
        self.spec = spec
        self.phase = "lowering"
        self._phase_s = 0.0
        self._in_band_since: float | None = None
        self.contact_s: float | None = None
        self.peak_n = 0.0

    def start(self, ctx: StepContext) -> None:
        if ctx.in_contact:
            raise StepFailed("touchdown while the specimen is already in contact")
        ctx.set_disk_rpm(0.0)
        ctx.force_ref_n = self.spec.force_n
        ctx.vertical.set_speed_mode(self.spec.lowering_speed_rpm * RPM)

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        f = m.normal_force_n
        if self.contact_s is not None and f > self.peak_n:
            self.peak_n = f
        self._phase_s += ctx.period_s
        if self.phase == "lowering":
            if f >= ctx.ctrl.contact_threshold_n:
                self.contact_s = self.elapsed_s
                self.peak_n = f
                ctx.in_contact = True
                ctx.contact_angle_rad = m.vertical_angle_rad
                ctx.emit("touchdown", f"contact detected at {f:.1f} N", force_n=f)
                w = self.spec.lowering_speed_rpm * RPM
                ctx.vertical.set_speed_mode(-w if self.spec.speed_reversal else 0.0)
                self.phase = "stopping"
                self._phase_s = 0.0
            elif self.elapsed_s >= self.spec.timeout_s:
                raise StepFailed(f"no contact within timeout_s = {self.spec.timeout_s} s")
            return False
        if self.phase == "stopping":
            if self._phase_s >= 2.0 * ctx.tuning.t_e_omega_s - 1e-12:
                ctx.vertical.set_force_mode(self.spec.force_n)
                self.phase = "force"
                self._phase_s = 0.0
            return False
        if abs(f - self.spec.force_n) <= ctx.ctrl.settle_band_n:
            if self._in_band_since is None:
                self._in_band_since = self.elapsed_s
            if self.elapsed_s - self._in_band_since >= ctx.ctrl.settle_time_s:
                return True
        else:
            self._in_band_since = None
        if self.elapsed_s >= self.spec.timeout_s:
            raise StepFailed(f"force did not settle within timeout_s = {self.spec.timeout_s} s")
        return False

    def finish(self, ctx: StepContext) -> None:
        settled = None
        if self._in_band_since is not None and self.contact_s is not None:
            settled = self._in_band_since - self.contact_s
        self.figures = {
            "force_ref_n": self.spec.force_n,
            "contact_time_s": self.contact_s,
            "peak_force_n": self.peak_n if self.contact_s is not None else None,
            "overshoot_n": max(0.0, self.peak_n - self.spec.force_n)
            if self.contact_s is not None else None,
            "settling_time_s": settled,
        }


class TimedStep(Step):
    """A step that lasts a fixed time."""

    duration_s = 0.0

    def done(self, ctx: StepContext) -> bool:
        return self.elapsed_s >= self.duration_s - 0.5 * ctx.period_s


class ForceChange(TimedStep):
    """A force reference step (or ramp over ramp_s), figures of the response."""

    kind = "force"

    def __init__(self, spec: r.ForceStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._from = 0.0
        self._rise: RiseTimer | None = None
        self._tail = ForceStats()

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("force step with the specimen lifted")
        self._from = ctx.force_ref_n
        self._rise = RiseTimer(ctx.meas.normal_force_n, self.spec.force_n)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp = self.spec.ramp_s
        if ramp > 0.0 and self.elapsed_s < ramp:
            ref = self._from + (self.spec.force_n - self._from) * self.elapsed_s / ramp
        else:
            ref = self.spec.force_n
        ctx.force_ref_n = ref
        ctx.vertical.set_force_mode(ref)

    def update(self, ctx: StepContext) -> bool:
        f = ctx.meas.normal_force_n
        self._rise.add(self.elapsed_s, f)
        if self.elapsed_s >= 0.5 * self.duration_s:
            self._tail.add(f - self.spec.force_n)
        self._apply(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        rise = self._rise
        self.figures = {
            "force_from_n": self._from,
            "force_ref_n": self.spec.force_n,
            "rise_time_90_s": rise.rise_time_s if rise else None,
            "overshoot_n": rise.overshoot() if rise else None,
            "rms_deviation_n": self._tail.rms(),
        }


class SpeedFigures:
    """Constant-speed figures after the start-up part: force deviation and disk speed."""

    def __init__(self) -> None:
        self.force = ForceStats()
        self.min_rpm = math.inf
        self.max_rpm = -math.inf
        self.sum_rpm = 0.0
        self.n = 0

    def add(self, ctx: StepContext) -> None:
        rpm = ctx.meas.disk_speed_rad_s / RPM
        self.n += 1
        self.sum_rpm += rpm
        if rpm < self.min_rpm:
            self.min_rpm = rpm
        if rpm > self.max_rpm:
            self.max_rpm = rpm
        if ctx.in_contact:
            self.force.add(ctx.meas.normal_force_n - ctx.force_ref_n)

    def as_dict(self) -> dict[str, float | None]:
        if not self.n:
            return {"rms_force_deviation_n": None, "peak_force_deviation_n": None,
                    "disk_speed_p2p_rpm": None, "mean_disk_speed_rpm": None}
        return {
            "rms_force_deviation_n": self.force.rms(),
            "peak_force_deviation_n": self.force.peak if self.force.n else None,
            "disk_speed_p2p_rpm": self.max_rpm - self.min_rpm,
            "mean_disk_speed_rpm": self.sum_rpm / self.n,
        }


MU_PLOT_POINTS = 2000
"""The most points of a step's `mu_vs_distance` plot series (chosen: about a report plot's
width in pixels; a step of any length keeps this many bins)."""

FIRST_BIN_M = 1e-3
"""The width a `mu_vs_distance` bin starts at, m (chosen: 1 mm, finer than one period's
sliding at most speeds; it doubles as the step slides on)."""


def steady_from_s(ctx: StepContext, ramp_s: float) -> float:
    """Where the steady part of a constant-speed step (disk_speed, wear_test) begins, s
    into the step: `analysis_settle_s` after the speed ramp ends. The one definition of
    "steady" for their figures: it leaves out the disk's spin-up and, in a wear test, the
    force's settling at its new reference (within some 0.2 s on the reference rig, well
    inside the default 1 s)."""
    return ramp_s + ctx.ctrl.analysis_settle_s


class RunningStats:
    """Mean and standard deviation of a signal, sample by sample (Welford's update: no
    samples kept, no cancellation in a long step)."""

    __slots__ = ("n", "mean", "_m2")

    def __init__(self) -> None:
        self.n = 0
        self.mean = 0.0
        self._m2 = 0.0

    def add(self, value: float) -> None:
        self.n += 1
        delta = value - self.mean
        self.mean += delta / self.n
        self._m2 += delta * (value - self.mean)

    def mean_or_none(self) -> float | None:
        return self.mean if self.n else None

    def std(self) -> float | None:
        """The sample standard deviation (n - 1); None below two samples."""
        return math.sqrt(self._m2 / (self.n - 1)) if self.n > 1 else None


class DistanceBins:
    """Means of a signal over bins of sliding distance, at most `points` bins: whenever
    the next sample would fall past the last bin, neighbouring bins are merged in pairs
    (the width doubles), so a step of any length keeps O(points) memory and a constant time
    per sample (the rare merges aside), and the plot is decimated where it is made."""

    def __init__(self, points: int = MU_PLOT_POINTS, width_m: float = FIRST_BIN_M) -> None:
        if points < 2 or points % 2:
            raise ValueError(f"points must be even and at least 2, got {points}")
        self.points = points
        self.width_m = width_m
        self._sum_x = array("d", bytes(8 * points))
        self._sum_y = array("d", bytes(8 * points))
        self._n = array("d", bytes(8 * points))
        # the same memory as numpy arrays, for the merge (add goes by the arrays: a scalar
        # access to an array.array costs less than one to a numpy array)
        self._views = tuple(np.frombuffer(a, dtype=np.float64)
                            for a in (self._sum_x, self._sum_y, self._n))

    def add(self, x_m: float, y: float) -> None:
        """One sample at distance `x_m` (>= 0, not decreasing: a distance slid)."""
        i = int(x_m / self.width_m)
        while i >= self.points:
            self._merge()
            i = int(x_m / self.width_m)
        self._sum_x[i] += x_m
        self._sum_y[i] += y
        self._n[i] += 1.0

    def _merge(self) -> None:
        # bin j takes bins 2j and 2j + 1, by numpy views of the arrays (a few microseconds:
        # it may run within a control period); the sum is made before it is stored
        half = self.points // 2
        for view in self._views:
            view[:half] = view[0::2] + view[1::2]
            view[half:] = 0.0
        self.width_m *= 2.0

    def series(self, x_name: str, y_name: str) -> dict[str, list[float]]:
        """{x_name: the mean distance of each bin with samples, y_name: their means}."""
        xs: list[float] = []
        ys: list[float] = []
        for sx, sy, n in zip(self._sum_x, self._sum_y, self._n, strict=True):
            if n:
                xs.append(sx / n)
                ys.append(sy / n)
        return {x_name: xs, y_name: ys}


class SlidingFigures:
    """A step's sliding distance (the engine's, from the disk encoder), the friction
    coefficient's mean and standard deviation over its steady part, and mu against the
    distance slid in the step (where the specimen is in contact: mu = F_t / F_n, above
    `MIN_FORCE_FOR_MU_N` as in the trace)."""

    def __init__(self) -> None:
        self.start_m = 0.0
        self.distance_m = 0.0
        self.mu = RunningStats()
        self.bins = DistanceBins()

    def begin(self, ctx: StepContext) -> None:
        self.start_m = ctx.sliding_distance_m

    def add(self, ctx: StepContext, steady: bool) -> None:
        s = self.distance_m = ctx.sliding_distance_m - self.start_m
        fn = ctx.meas.normal_force_n
        if ctx.in_contact and fn > MIN_FORCE_FOR_MU_N:
            mu = ctx.meas.tangential_force_n / fn
            self.bins.add(s, mu)
            if steady:
                self.mu.add(mu)

    def as_dict(self) -> dict[str, float | None]:
        return {"sliding_distance_m": self.distance_m, "mu_mean": self.mu.mean_or_none(),
                "mu_std": self.mu.std()}

    def plot(self) -> dict[str, Any]:
        """The `mu_vs_distance` series, or nothing when mu was never defined."""
        series = self.bins.series("sliding_distance_m", "friction_coefficient")
        return {"mu_vs_distance": series} if series["sliding_distance_m"] else {}


def ramp_disk(ctx: StepContext, from_rpm: float, to_rpm: float, elapsed_s: float,
              ramp_s: float) -> None:
    """The disk's reference on a linear ramp from `from_rpm` to `to_rpm` over `ramp_s`."""
    if ramp_s > 0.0 and elapsed_s < ramp_s:
        ctx.set_disk_rpm(from_rpm + (to_rpm - from_rpm) * elapsed_s / ramp_s)
    else:
        ctx.set_disk_rpm(to_rpm)


class DiskSpeed(TimedStep):
    """Constant disk speed (after an optional ramp); the force loop keeps its reference."""

    kind = "disk_speed"

    def __init__(self, spec: r.DiskSpeedStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        # plain copies of what every period reads: a pydantic field costs four times more
        self._rpm = spec.rpm
        self._ramp_s = spec.ramp_s
        self._steady_from_s = 0.0
        self._from = 0.0
        self._rise: RiseTimer | None = None
        self._steady = SpeedFigures()
        self._sliding = SlidingFigures()

    def start(self, ctx: StepContext) -> None:
        self._from = ctx.disk_ref_rpm
        self._steady_from_s = steady_from_s(ctx, self._ramp_s)
        self._rise = RiseTimer(ctx.meas.disk_speed_rad_s / RPM, self._rpm)
        self._sliding.begin(ctx)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp_disk(ctx, self._from, self._rpm, self.elapsed_s, self._ramp_s)

    def update(self, ctx: StepContext) -> bool:
        self._rise.add(self.elapsed_s, ctx.meas.disk_speed_rad_s / RPM)
        steady = self.elapsed_s >= self._steady_from_s
        if steady:
            self._steady.add(ctx)
        self._sliding.add(ctx, steady)
        self._apply(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        rise = self._rise
        self.figures = {
            "disk_speed_ref_rpm": self.spec.rpm,
            "rise_time_90_s": rise.rise_time_s if rise else None,
            "overshoot_rpm": rise.overshoot() if rise else None,
            **self._steady.as_dict(),
            **self._sliding.as_dict(),
        }
        self.plot = self._sliding.plot()


MIN_WEAR_REVOLUTIONS = 5
"""A wear estimate needs a steady part of at least this many whole disk revolutions
(chosen: a line through five per-revolution means, enough to see it is one)."""


class LineFit:
    """Least-squares line y = a + b x, accumulated sample by sample (no samples kept; the
    sums taken about the first sample, so that a long record keeps its precision)."""

    __slots__ = ("n", "_x0", "_y0", "_sx", "_sy", "_sxx", "_sxy")

    def __init__(self) -> None:
        self.n = 0
        self._x0 = self._y0 = 0.0
        self._sx = self._sy = self._sxx = self._sxy = 0.0

    def add(self, x: float, y: float) -> None:
        if not self.n:
            self._x0, self._y0 = x, y
        dx, dy = x - self._x0, y - self._y0
        self.n += 1
        self._sx += dx
        self._sy += dy
        self._sxx += dx * dx
        self._sxy += dx * dy

    def slope(self) -> float | None:
        """b, or None below two samples or without a spread in x."""
        if self.n < 2:
            return None
        den = self.n * self._sxx - self._sx * self._sx
        return (self.n * self._sxy - self._sx * self._sy) / den if den > 0.0 else None


class RevolutionLine:
    """A least-squares line of a signal against the sliding distance through its means over
    whole disk revolutions. A mean over a whole turn takes out all that repeats once per
    revolution (the disk's surface profile, which the carrier follows, whatever its
    harmonics), which a line through the samples would only average down as one over the
    turns. The last, incomplete revolution is left out."""

    def __init__(self, revolution_m: float) -> None:
        self.revolution_m = revolution_m
        self.line = LineFit()
        self.from_m: float | None = None  # the distance of the first sample
        self._turn = 0
        self._sx = self._sy = 0.0
        self._n = 0

    def add(self, distance_m: float, value: float) -> None:
        if self.from_m is None:
            self.from_m = distance_m
        turn = int((distance_m - self.from_m) / self.revolution_m)
        if turn != self._turn:
            if self._n:
                self.line.add(self._sx / self._n, self._sy / self._n)
            self._turn, self._sx, self._sy, self._n = turn, 0.0, 0.0, 0
        self._sx += distance_m
        self._sy += value
        self._n += 1

    @property
    def revolutions(self) -> int:
        """The whole revolutions in the line."""
        return self.line.n

    def slope(self) -> float | None:
        return self.line.slope()


class WearTest(Step):
    """A pin-on-disk wear test: force control at force_n, the disk at rpm (ramped over
    ramp_s), until the distance slid in the step reaches distance_m (the engine's, from the
    disk encoder) or duration_s has passed.

    The wear depth comes from the carrier's travel: at a constant normal force the
    spindle's compression does not change, so the carrier moves towards the disk by what
    the pin loses, less what the pin lengthens as it warms (the rig model's
    pin_expansion_um_per_k times the specimen thermocouple's rise, added back). Over the
    steady part (`steady_from_s`) a least-squares line of that corrected travel against the
    distance slid, through its means over whole disk revolutions (`RevolutionLine`: the
    disk's surface profile taken out), gives the depth per metre; times the step's whole
    sliding distance, the wear depth (Archard: at a constant load the wear grows in
    proportion to the distance, so the steady part's rate stands for the start too; a
    running-in that wears faster at first is under-counted). Without a specimen
    thermocouple (nan) the travel is taken as it is and `thermal_correction` is false.
    The wear volume is the depth times the pin's contact area (a flat pin: the area stays
    as it wears); the specific wear rate is the volume over the mean measured normal force
    and the sliding distance."""

    kind = "wear_test"

    def __init__(self, spec: r.WearTestStep) -> None:
        super().__init__()
        self.spec = spec
        # plain copies of what every period reads (DiskSpeed)
        self._force_n, self._rpm, self._ramp_s = spec.force_n, spec.rpm, spec.ramp_s
        self._distance_m = spec.distance_m
        self._duration_s = spec.duration_s
        self._from = 0.0
        self._steady_from_s = 0.0
        self._timeout_s = math.inf
        self._expansion_m_per_k = 0.0
        self._sliding = SlidingFigures()
        self._steady = SpeedFigures()
        self._force = RunningStats()
        self._travel: RevolutionLine | None = None  # from the start, on the rig's track
        self._steady_begun = False
        self._temp_from_c = math.nan  # the specimen temperature where the steady part began
        self._temp_c = math.nan  # the last specimen temperature read

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("wear test with the specimen lifted")
        ctx.force_ref_n = self._force_n
        ctx.vertical.set_force_mode(self._force_n)
        self._from = ctx.disk_ref_rpm
        self._steady_from_s = steady_from_s(ctx, self._ramp_s)
        self._expansion_m_per_k = ctx.rig.friction_pair.pin_expansion_um_per_k * M_PER_UM
        self._travel = RevolutionLine(TWO_PI * ctx.rig.disk.track_radius_m)
        if self._distance_m is not None:
            # a disk that does not slide (a jam the interlocks did not catch) must not
            # hold the run: half as long again as planned, and 2 s (as record_profile)
            speed_m_s = self._rpm * RPM * ctx.rig.disk.track_radius_m
            self._timeout_s = 1.5 * (self._distance_m / speed_m_s + 0.5 * self._ramp_s) + 2.0
        self._sliding.begin(ctx)
        self._apply(ctx)

    def _apply(self, ctx: StepContext) -> None:
        ramp_disk(ctx, self._from, self._rpm, self.elapsed_s, self._ramp_s)

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        steady = self.elapsed_s >= self._steady_from_s
        sliding = self._sliding
        sliding.add(ctx, steady)
        if steady and ctx.in_contact:
            self._steady.add(ctx)
            self._force.add(m.normal_force_n)
            temp = m.specimen_temp_c
            if temp == temp:  # not nan
                self._temp_c = temp
            if not self._steady_begun:
                self._steady_begun = True
                self._temp_from_c = self._temp_c
            travel = ctx.carrier_travel_m
            if self._temp_from_c == self._temp_from_c:
                travel += self._expansion_m_per_k * (self._temp_c - self._temp_from_c)
            self._travel.add(sliding.distance_m, travel)
        self._apply(ctx)
        if self._distance_m is None:
            return self.elapsed_s >= self._duration_s - 0.5 * ctx.period_s
        if sliding.distance_m >= self._distance_m:
            return True
        if self.elapsed_s > self._timeout_s:
            raise StepFailed(f"the disk did not slide distance_m = {self._distance_m:g} m "
                             f"within {self._timeout_s:.3g} s (1.5 times its time at "
                             f"{self._rpm:g} rpm, and 2 s)")
        return False

    def finish(self, ctx: StepContext) -> None:
        sliding = self._sliding
        distance_m = sliding.distance_m
        corrected = self._temp_from_c == self._temp_from_c
        line = self._travel
        steady_m = (distance_m - line.from_m if line is not None and line.from_m is not None
                    else 0.0)
        slope = line.slope() if line is not None else None
        turns = line.revolutions if line is not None else 0
        depth_um = volume_mm3 = rate = None
        error = None
        if turns < MIN_WEAR_REVOLUTIONS or slope is None:
            error = (f"the steady part slid {steady_m:.4g} m, {turns} whole disk revolutions, "
                     f"fewer than {MIN_WEAR_REVOLUTIONS}: no wear estimate")
        else:
            depth_m = slope * distance_m
            depth_um = depth_m * UM_PER_M
            volume_mm3 = depth_m * MM_PER_M * ctx.rig.friction_pair.pin_contact_area_mm2
            force_n = self._force.mean
            rate = volume_mm3 / (force_n * distance_m) if force_n > 0.0 else None
        self.figures = {
            "force_ref_n": self._force_n,
            "disk_speed_ref_rpm": self._rpm,
            "duration_s": self.elapsed_s,
            **sliding.as_dict(),
            "mean_normal_force_n": self._force.mean_or_none(),
            **self._steady.as_dict(),
            "steady_distance_m": steady_m,
            "wear_depth_um": depth_um,
            "wear_volume_mm3": volume_mm3,
            "specific_wear_rate_mm3_per_n_m": rate,
            "thermal_correction": corrected,
            "specimen_temp_rise_k": (self._temp_c - self._temp_from_c) if corrected else None,
        }
        if error is not None:
            self.figures["wear_error"] = error
        self.plot = sliding.plot()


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

    def __init__(self, spec: r.HarmonicSpeedStep) -> None:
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


class RecordProfile(Step):
    """Record the disk profile (vertical motor angle against disk angle) at low disk speed
    under force control, as the paper does at 1.6 rpm (Fig. 2)."""

    kind = "record_profile"

    def __init__(self, spec: r.RecordProfileStep) -> None:
        super().__init__()
        self.spec = spec
        self._previous_rpm = 0.0
        self._recording = False
        self._start_angle = 0.0
        self._disk = array("d")
        self._vertical = array("d")
        self._turns_rad = spec.revolutions * TWO_PI
        # half as long again as the revolutions take at the step's speed, and the spin-up
        self._timeout_s = 1.5 * spec.revolutions * S_PER_MIN / spec.rpm + 2.0
        self.profile: DiskProfile | None = None

    def start(self, ctx: StepContext) -> None:
        if not ctx.in_contact:
            raise StepFailed("profile recording with the specimen lifted")
        self._previous_rpm = ctx.disk_ref_rpm
        ctx.vertical.feedforward = None  # record the raw surface, never the compensated one
        ctx.set_disk_rpm(self.spec.rpm)

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        if not self._recording:
            if self.elapsed_s >= 0.5:  # spin-up of the disk and the force loop's transient
                self._recording = True
                self._start_angle = m.disk_angle_rad
            return False
        self._disk.append(m.disk_angle_rad)
        self._vertical.append(m.vertical_angle_rad)
        if self.elapsed_s > self._timeout_s:  # a disk that does not turn (a jam)
            raise StepFailed(f"the disk did not turn {self.spec.revolutions:g} revolutions "
                             f"within {self._timeout_s:.3g} s (1.5 times their time at "
                             f"{self.spec.rpm:g} rpm, and 2 s)")
        return m.disk_angle_rad - self._start_angle >= self._turns_rad

    def finish(self, ctx: StepContext) -> None:
        ctx.set_disk_rpm(self._previous_rpm)
        if len(self._disk) < 2:
            return
        try:
            self.profile = DiskProfile.from_samples(
                self._disk, self._vertical, ctx.spindle_ratio_rad_per_m
            )
        except ValueError as exc:
            self.figures = {"profile_error": str(exc)}
            return
        ctx.profile = self.profile
        if ctx.ctrl.feedforward:
            ctx.attach_feedforward(self.profile)
        heights = self.profile.surface_height_um
        self.figures = {
            "samples": len(self._disk),
            "revolutions": (self._disk[-1] - self._disk[0]) / TWO_PI,
            "profile_p2p_um": max(heights) - min(heights),
        }
        ctx.emit("profile_recorded", f"disk profile recorded, {max(heights) - min(heights):.1f} "
                 "um peak to peak")


class Hold(TimedStep):
    kind = "hold"

    def __init__(self, spec: r.HoldStep) -> None:
        super().__init__()
        self.spec = spec
        self.duration_s = spec.duration_s
        self._steady = SpeedFigures()

    def update(self, ctx: StepContext) -> bool:
        self._steady.add(ctx)
        return self.done(ctx)

    def finish(self, ctx: StepContext) -> None:
        self.figures = self._steady.as_dict()


FORCE_LIFT_S = 1.0
"""The longest pull of a lift by force: a motor that makes no torque cannot lift (chosen)."""
FORCE_BRAKE_S = 0.03
"""The shortest pull of a lift by force: the peak torque stops the reference rig's vertical
motor from its rated speed in 0.08 s, from a run-away of 1500 rpm (a blind speed loop's
50 ms) in 0.02 s (chosen)."""

DISK_STILL_PERIODS = 25
"""The safe stop counts the disk stopped after this many periods at rest (chosen: 50 ms)."""


class Lift(Step):
    """Raise the specimen to lift_height_mm above where it touched (or back to the start)."""

    kind = "lift_off"
    lift_speed_rpm = r.LIFT_OFF_SPEED_RPM
    stop_disk = False

    def __init__(self, spec: r.LiftOffStep | None = None) -> None:
        super().__init__()
        self._target_rad = 0.0
        self._stopped_s: float | None = None
        self._still_periods = 0
        self.lift = True  # False: the vertical axis is switched off, nothing to lift with
        self.by_position = False  # True: the load cell failed; lifted means at the target
        self.by_force = False  # True: the vertical encoder failed; lift until the cell is free
        self._pull_s = 0.0

    def start(self, ctx: StepContext) -> None:
        lift = ctx.rig.vertical.lift_height_mm * M_PER_MM * ctx.spindle_ratio_rad_per_m
        contact = ctx.contact_angle_rad
        self._target_rad = max(0.0, contact - lift) if contact is not None else 0.0
        ctx.force_ref_n = 0.0
        if self.stop_disk:
            ctx.set_disk_rpm(0.0)
        if self.by_force:  # no encoder to go by: `_lift_by_force` from the first update
            return
        if ctx.meas.vertical_angle_rad > self._target_rad:
            ctx.vertical.set_speed_mode(-self.lift_speed_rpm * RPM)
        else:
            ctx.vertical.set_speed_mode(0.0)
            self._stopped_s = 0.0

    def update(self, ctx: StepContext) -> bool:
        m = ctx.meas
        if self.by_force:
            self._lift_by_force(ctx)
        elif self._stopped_s is None and (m.vertical_angle_rad <= self._target_rad
                                          or not self.lift):
            ctx.vertical.set_speed_mode(0.0)
            self._stopped_s = self.elapsed_s
        if ctx.in_contact and (m.normal_force_n < ctx.ctrl.contact_threshold_n
                               or (self.by_position and self._stopped_s is not None)):
            ctx.in_contact = False
        lifted = (self._stopped_s is not None and self.elapsed_s - self._stopped_s >= 0.05
                  and (not ctx.in_contact or not self.lift))
        # the disk still for a while: a braking that swings through zero is not at rest
        if not self.stop_disk or abs(m.disk_speed_rad_s) < 0.05 * RPM:
            self._still_periods += 1
        else:
            self._still_periods = 0
        disk_still = self._still_periods >= DISK_STILL_PERIODS
        if self.elapsed_s > 60.0:
            raise StepFailed("lift did not complete within 60 s")
        return lifted and disk_still

    def _lift_by_force(self, ctx: StepContext) -> None:
        """Without the vertical encoder: pull up at the peak torque for FORCE_BRAKE_S (a
        carrier running blind towards the disk is braked) and for as long as the load cell
        reads contact, then no torque (the carrier coasts to rest on its friction); at most
        FORCE_LIFT_S, in case the motor makes no torque."""
        if self._stopped_s is not None:
            return
        if (ctx.meas.normal_force_n >= ctx.ctrl.contact_threshold_n
                or self._pull_s < FORCE_BRAKE_S) and self._pull_s < FORCE_LIFT_S:
            ctx.vertical.set_torque_mode(-ctx.rig.vertical.peak_torque_nm)
            self._pull_s += ctx.period_s
            return
        ctx.vertical.set_torque_mode(0.0)
        self._stopped_s = self.elapsed_s
        self.lift = False  # done with the vertical axis: its drive goes off at the end

    def finish(self, ctx: StepContext) -> None:
        ctx.in_contact = False
        ctx.contact_angle_rad = None
        self.figures = {"carrier_position_mm": ctx.carrier_travel_m * MM_PER_M}


class SafeStop(Lift):
    """The end of every run, completed or aborted: specimen lifted, disk stopped, by the
    paths an interlock trip left trusted (`distrust`)."""

    kind = "safe_stop"
    stop_disk = True

    @property
    def pulling(self) -> bool:
        """A lift by force is under way."""
        return self.by_force and self._pull_s > 0.0 and self._stopped_s is None

    @property
    def lifted_by_position(self) -> bool:
        """The lift reached its target by the carrier's position (what says the specimen is
        up when the load cell cannot)."""
        return self.lift and self._stopped_s is not None

    def distrust(self, untrusted: frozenset[str]) -> None:
        """Do without what `untrusted` names (`controller.interlocks`): an axis switched
        off is neither lifted nor waited for; without the vertical encoder the specimen is
        pulled up by a torque command until the load cell reads it free; a failed load cell
        is not asked whether the specimen has lifted (the carrier's position says it)."""
        self.lift = VERTICAL not in untrusted and VERTICAL_ENCODER not in untrusted
        # a pull already under way goes on when the load cell fails (saturated by the
        # force it is taking off, as a rule): switched off, nothing would brake the carrier
        by_force = (VERTICAL_ENCODER in untrusted and VERTICAL not in untrusted
                    and (LOAD_CELL not in untrusted or self.pulling))
        if by_force and not self.by_force:  # where the encoder said it was is no longer so
            self._stopped_s = None
        self.by_force = by_force
        self.stop_disk = DISK not in untrusted
        self.by_position = LOAD_CELL in untrusted


def build_step(spec: r.Step) -> Step:
    from tribo.controller.identification_steps import IDENTIFICATION_STEPS  # they build on these

    table = {
        "touchdown": Touchdown,
        "record_profile": RecordProfile,
        "force": ForceChange,
        "disk_speed": DiskSpeed,
        "wear_test": WearTest,
        "harmonic_speed": HarmonicSpeed,
        "hold": Hold,
        "lift_off": Lift,
        **IDENTIFICATION_STEPS,
    }
    return table[spec.type](spec)
