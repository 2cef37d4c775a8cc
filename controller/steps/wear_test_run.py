"""The wear_test step's state machine: the pin-on-disk wear test (ASTM G99), force and disk
speed held for a sliding distance or a time, the wear estimated from the carrier's travel.
Its schema and family are `wear_test`'s; this module is imported only when a run builds one
(`registry.behaviour`)."""

from __future__ import annotations

import math

from tribo.controller.steps.base import Step, StepContext, StepFailed
from tribo.controller.steps.figures import (
    RunningStats,
    SlidingFigures,
    SpeedFigures,
    ramp_disk,
    steady_from_s,
)
from tribo.controller.steps.wear_test import WearTestStep
from tribo.controller.units import M_PER_UM, MM_PER_M, TWO_PI, UM_PER_M
from tribo.controller.units import RPM_TO_RAD_S as RPM

__all__ = ["LineFit", "RevolutionLine", "WearTest"]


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

    def __init__(self, spec: WearTestStep) -> None:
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
