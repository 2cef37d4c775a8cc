"""The figures several steps share: a force's deviation, a response's rise and overshoot,
the steady part of a constant speed, the friction coefficient against the distance slid."""

from __future__ import annotations

import math
from array import array
from typing import Any

import numpy as np

from tribo.controller.steps.base import StepContext
from tribo.controller.trace import MIN_FORCE_FOR_MU_N
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["FIRST_BIN_M", "MU_PLOT_POINTS", "DistanceBins", "ForceStats", "RiseTimer",
           "RunningStats", "SlidingFigures", "SpeedFigures", "ramp_disk", "steady_from_s"]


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
