"""The interlocks' monitor: every interlock (`controller.interlocks`) checked once a period
of a run, inside the control process, on limits derived once from the rig model.

`Monitor.check` is on the control period's path: one pass of plain comparisons on
precomputed limits while nothing is wrong (`benchmarks/bench_interlocks.py`); any other
period goes through every interlock in turn, keeping the counters of those that must last
(a frozen cell, a following error, a stall, a standstill, a lost contact).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

from tribo.controller.axes import DISK, VERTICAL_ENCODER
from tribo.controller.disk_control import DiskSpeedController
from tribo.controller.interlocks import JUDGES, Trip
from tribo.controller.model import RigModel
from tribo.controller.rig_io import Measurement
from tribo.controller.steps.schema import normal_force_limit_n
from tribo.controller.units import M_PER_MM, MM_PER_M, RAD_S_TO_RPM, RPM_TO_RAD_S, TWO_PI
from tribo.controller.vertical_control import VerticalController

if TYPE_CHECKING:  # the steps import this module
    from tribo.controller.steps.base import StepContext

MIN_COUNTS = 20
"""A jump or a hold is judged on at least this many encoder counts in a period (chosen)."""

ENCODERS_AGREE_RPM = 1.0
"""The disk's two encoders (the motor's through the belt, the disk's own) agree within this
(chosen: 20 times the coarser one's speed quantum at 2 ms)."""


class Monitor:
    """The interlocks of one run on the rig `model` (with the recipe's own maximum normal
    force, if any), checked once per period by `check`."""

    def __init__(self, model: RigModel, contact_threshold_n: float,
                 max_normal_force_n: float | None = None) -> None:
        lim = model.interlocks
        lc, v, d = model.load_cell, model.vertical, model.disk
        period = model.sampling.period_s
        self.normal_limit_n = normal_force_limit_n(model)
        if max_normal_force_n is not None and max_normal_force_n < self.normal_limit_n:
            self.normal_limit_n = max_normal_force_n
        self.tangential_limit_n = lc.tangential_range_n * lim.tangential_force_limit_pct / 100
        self.saturation_n = (lc.normal_range_n * lim.saturation_pct / 100.0,
                             lc.tangential_range_n * lim.saturation_pct / 100.0)
        self.frozen_load_cell_periods = lim.load_cell_frozen_periods or math.inf
        max_disk_rad_s = model.max_disk_speed_rpm * RPM_TO_RAD_S
        self.disk_overspeed_rad_s = max_disk_rad_s * lim.disk_overspeed_pct / 100.0
        self.vertical_overspeed_rad_s = (v.rated_speed_rpm * RPM_TO_RAD_S
                                         * lim.vertical_overspeed_pct / 100.0)
        i_v = model.spindle_ratio_rad_per_m
        self.travel_rad = (lim.travel_min_mm * M_PER_MM * i_v, lim.travel_max_mm * M_PER_MM * i_v)
        self.spindle_ratio_rad_per_m = i_v
        self.belt = d.belt_ratio
        # following-error bands: a share of the reference, between the standstill speed
        # (the floor) and the widest band (the cap)
        self.disk_band_rad_s = lim.disk_following_error_rpm * RPM_TO_RAD_S
        self.vertical_band_rad_s = lim.vertical_following_error_rpm * RPM_TO_RAD_S
        self.disk_band_share = lim.disk_following_error_pct / 100.0
        self.vertical_band_share = lim.vertical_following_error_pct / 100.0
        self.disk_still_rad_s = lim.disk_standstill_rpm * RPM_TO_RAD_S
        self.vertical_still_rad_s = lim.vertical_standstill_rpm * RPM_TO_RAD_S
        self.following_periods = round(lim.following_error_s / period)
        # a motor at its torque limit, its axis not moving: stalled
        self.stall_share = lim.stall_torque_pct / 100.0
        self.peak_torque_nm = (v.peak_torque_nm, d.peak_torque_nm)
        self.stall_torque_nm = (v.peak_torque_nm * lim.stall_torque_pct / 100.0,
                                d.peak_torque_nm * lim.stall_torque_pct / 100.0)
        self.stall_periods = round(lim.stall_s / period)
        self.standstill_periods = round(lim.standstill_s / period)
        self.contact_threshold_n = contact_threshold_n
        self.contact_lost_periods = round(lim.contact_lost_s / period)
        self.frozen_encoder_periods = lim.encoder_frozen_periods
        # the most a drive's speed can change in a period: its peak torque on its inertia
        brake = (period * v.peak_torque_nm / v.inertia_kgm2,
                 period * d.peak_torque_nm / d.inertia_kgm2,
                 period * d.peak_torque_nm / d.inertia_kgm2 / d.belt_ratio)
        # ... but never less than a few counts of the encoder in a period (a weak drive on
        # a heavy axis changes its speed by less than its encoder can tell)
        quantum = (TWO_PI / v.encoder_counts_per_rev / period,
                   TWO_PI / d.motor_encoder_counts_per_rev / period,
                   TWO_PI / d.disk_encoder_counts_per_rev / period)
        self.jump_rad_s = tuple(max(lim.encoder_jump_factor * b, MIN_COUNTS * q)
                                for b, q in zip(brake, quantum, strict=True))
        # a count that holds right after a speed twice what the drive can brake in a period
        # has frozen (twice: room for the load's own braking)
        self.frozen_from_rad_s = tuple(max(2.0 * b, MIN_COUNTS * q)
                                       for b, q in zip(brake, quantum, strict=True))
        self.agree_rad_s = ENCODERS_AGREE_RPM * RPM_TO_RAD_S
        self.period_s = period
        # 'torqued': a command beyond what the axis's friction (the model's) and the normal
        # force's load on the spindle hold, by a share of the peak torque: it must move
        self._torqued_nm = (v.coulomb_torque_nm
                            + v.peak_torque_nm * lim.encoder_frozen_torque_pct / 100.0)
        self._per_spindle = 1.0 / i_v
        self.frozen_force_n = lc.normal_range_n * lim.encoder_frozen_force_pct / 100.0
        # the common period's limits in one tuple: one load, one unpack (`check`)
        agree = self.agree_rad_s
        self._fast = (math.nan, math.nan, *self.jump_rad_s, *self.frozen_from_rad_s,
                      1.0 / self.belt, agree, *self.travel_rad,
                      # a speed within these bands of a reference within the motor's rating
                      # (the recipe's and the loops' limits) is under its overspeed limit:
                      # the bands, narrowed where needed, check both (the disk's two
                      # encoders within `agree` of each other)
                      min(self.disk_band_rad_s, self.disk_overspeed_rad_s - agree
                          - max_disk_rad_s), max_disk_rad_s,
                      min(self.vertical_band_rad_s, self.vertical_overspeed_rad_s
                          - v.rated_speed_rpm * RPM_TO_RAD_S),
                      contact_threshold_n, self._torqued_nm, self.frozen_force_n,
                      self._per_spindle,
                      # within the bands (a share of at most 50 %) of a reference that asks
                      # an axis to move, the axis moves: no standstill counts (the vertical
                      # motor's judged in speed control only: in force control it follows
                      # the surface, tens of rpm off the force loop's speed reference)
                      self.disk_still_rad_s, self.disk_band_share, self.vertical_still_rad_s,
                      self.vertical_band_share, *self.stall_torque_nm)
        self.set_offsets(0.0, 0.0)
        self.pressing = False  # the step presses in force control, its touchdown over
        self.taken: set[tuple[str, frozenset[str]]] = set()
        """The trips the engine acted on (name, untrusted): not reported again."""
        self.untrusted: frozenset[str] = frozenset()
        """What the trips so far left untrusted (the engine's): not judged any more."""
        self.vertical_torque_nm = 0.0  # the command that led to these readings (the engine's)
        self.reset()

    def set_offsets(self, normal_n: float, tangential_n: float) -> None:
        """The load cell's zero offsets the engine removes: a raw reading within the bounds
        derived here keeps the corrected force within its limit and the cell short of its
        saturation (`check`'s common period)."""
        sat_n, sat_t = self.saturation_n
        self._fast = (min(sat_n, self.normal_limit_n - abs(normal_n)),
                      min(sat_t, self.tangential_limit_n - abs(tangential_n)), *self._fast[2:])

    def reset(self) -> None:
        """Forget the history (a new run)."""
        # raw n, t; speeds v, d; the normal force when the vertical encoder last counted;
        # the disk motor's speed
        self._last = (math.nan, math.nan, 0.0, 0.0, math.nan, 0.0)
        self._same = [0, 0]
        self._first = True
        self._frozen = [0, 0, 0]  # vertical (under torque), disk motor, disk: periods held
        self._disk_late = 0
        self._vertical_late = 0
        self._stalled = [0, 0]  # vertical, disk: periods at the torque limit without moving
        self._still = [0, 0]  # vertical, disk: periods not moving while asked to
        self._lost = 0
        self._counting = True  # a counter may be running: the full check (and the first)

    def limits(self) -> dict[str, float]:
        """Each interlock's limit in its unit (`Interlock.unit`); `rig_io` has none. The
        following errors' is their band's share of the reference (its floor and cap:
        `bands`)."""
        return {
            "load_cell_saturated": self.saturation_n[0],
            "load_cell_frozen": self.frozen_load_cell_periods,
            "normal_force": self.normal_limit_n,
            "tangential_force": self.tangential_limit_n,
            "encoder_jump": self.jump_rad_s[0] * RAD_S_TO_RPM,
            "vertical_overspeed": self.vertical_overspeed_rad_s * RAD_S_TO_RPM,
            "disk_overspeed": self.disk_overspeed_rad_s * RAD_S_TO_RPM,
            "encoder_frozen": self.frozen_from_rad_s[0] * RAD_S_TO_RPM,
            "carrier_travel": self.travel_rad[1] / self.spindle_ratio_rad_per_m * MM_PER_M,
            "disk_following_error": self.disk_band_share * 100.0,
            "vertical_following_error": self.vertical_band_share * 100.0,
            "disk_stall": self.stall_torque_nm[1],
            "vertical_stall": self.stall_torque_nm[0],
            "disk_standstill": self.standstill_periods * self.period_s,
            "vertical_standstill": self.standstill_periods * self.period_s,
            "contact_lost": self.contact_lost_periods * self.period_s,
        }

    def bands(self) -> dict[str, dict[str, float]]:
        """The following errors' bands: a share of the reference (%), at least the axis's
        standstill speed (the floor), at most the widest band (the cap), rpm."""
        return {
            "disk_following_error": {
                "pct_of_reference": self.disk_band_share * 100.0,
                "floor_rpm": self.disk_still_rad_s * RAD_S_TO_RPM,
                "cap_rpm": self.disk_band_rad_s * RAD_S_TO_RPM},
            "vertical_following_error": {
                "pct_of_reference": self.vertical_band_share * 100.0,
                "floor_rpm": self.vertical_still_rad_s * RAD_S_TO_RPM,
                "cap_rpm": self.vertical_band_rad_s * RAD_S_TO_RPM},
        }

    def watch(self, vertical: VerticalController, disk: DiskSpeedController,
              ctx: StepContext) -> None:
        """The loops and the run whose references and contact `check` judges."""
        self._vertical = vertical
        self._disk = disk
        self._ctx = ctx

    def check(self, m: Measurement, raw_normal_n: float, raw_tangential_n: float) -> Trip | None:
        """The first interlock this period's readings trip, or None.

        `raw_*`: the load cell's channels as read (its zero offsets not removed: it
        saturates at its range). The common period (nothing near a limit, no counter
        running) is one expression of comparisons, written so that a reading that is not a
        number fails it; any other goes through every interlock in turn (`_check`).
        """
        fn = m.normal_force_n
        wv = m.vertical_speed_rad_s
        wd = m.disk_speed_rad_s
        wm = m.disk_motor_speed_rad_s
        last = self._last
        ln, lt, pv, pd, moving_n, pm = last
        if wv:  # the vertical encoder counts: the force it moved at
            moving_n = fn
        self._last = (raw_normal_n, raw_tangential_n, wv, wd, moving_n, wm)
        (cell_n, cell_t, jv, jm, jd, fv, fm, fd, per_belt, agree, low, high, band_d, max_d,
         band_v, threshold, torqued, frozen_n, per_iv, still_d, share_d, still_v, share_v,
         stall_v, stall_d) = self._fast
        w_disk = wm * per_belt
        disk = self._disk
        ref_d = disk.filtered_ref_rad_s
        asked_d = disk.speed_ref_rad_s
        ref_v = self._vertical.applied_speed_ref_rad_s
        torque_v = self.vertical_torque_nm
        # a speed of exactly 0 (a count that held) must come from one the drive could brake
        # (the vertical's, without a torque or a rising force that would have moved it)
        if (not self._counting and raw_normal_n != ln and raw_tangential_n != lt
                and abs(raw_normal_n) < cell_n and abs(raw_tangential_n) < cell_t
                and abs(wv - pv) <= jv
                and (wv or (abs(pv) <= fv
                            and abs(self.vertical_torque_nm) < torqued + abs(fn) * per_iv
                            and fn - moving_n <= frozen_n))
                and abs(wm - pm) <= jm and abs(wd - pd) <= jd
                and (wm or abs(pm) <= fm) and (wd or abs(pd) <= fd)
                and abs(w_disk - wd) <= agree and low <= m.vertical_angle_rad <= high
                and abs(ref_d - w_disk) <= min(band_d, max(still_d, share_d * abs(ref_d)))
                and abs(ref_d) <= max_d
                and (abs(wd) >= still_d or abs(asked_d) < 2.0 * still_d)
                and abs(ref_v - wv) <= band_v
                and (abs(ref_v - wv) <= max(still_v, share_v * abs(ref_v))
                     or self._vertical.mode != "speed")
                and abs(torque_v) < stall_v
                and disk.torque_ref_nm is None and abs(disk.pi.output) < stall_d
                and (fn >= threshold or not self._ctx.in_contact)):
            return None
        vertical, disk = self._vertical, self._disk
        trips = list(self._check(
            m, raw_normal_n, raw_tangential_n,
            vertical.applied_speed_ref_rad_s if vertical.mode == "speed" else math.nan,
            vertical.mode == "force" and self.pressing, self._ctx.in_contact,
            disk.filtered_ref_rad_s if disk.torque_ref_nm is None else math.nan, last,
            disk.pi.output if disk.torque_ref_nm is None else disk.torque_ref_nm,
            disk.speed_ref_rad_s if disk.torque_ref_nm is None else math.nan))
        # the first not yet taken, on readings still trusted: a trip whose condition lasts
        # must not hide the next one, and what a failed sensor reads is no news
        trip = next((t for t in trips if (t.name, t.untrusted) not in self.taken
                     and not (JUDGES.get(t.name, t.untrusted) & self.untrusted)), None)
        self._counting = bool(self._same[0] or self._same[1] or self._frozen[0] or self._frozen[1]
                              or self._frozen[2] or self._disk_late or self._vertical_late
                              or self._stalled[0] or self._stalled[1] or self._still[0]
                              or self._still[1] or self._lost)
        return trip

    def _check(self, m: Measurement, raw_normal_n: float, raw_tangential_n: float,
               vertical_ref_rad_s: float, force_mode: bool, in_contact: bool,
               disk_ref_rad_s: float, last: tuple[float, ...],
               disk_torque_nm: float, disk_asked_rad_s: float) -> Iterator[Trip]:
        """Every interlock in turn, each that trips in order; the counters kept (`last`:
        the previous period's; the torques: those commanded in the previous period, which
        led to these readings; `disk_asked_rad_s`: the disk's reference before its
        prefilter, which asks it to turn). Run to its end, so that every counter counts."""
        # --- the load cell: saturated, frozen, over its limits
        sat_n, sat_t = self.saturation_n
        if not (abs(raw_normal_n) < sat_n and abs(raw_tangential_n) < sat_t):
            yield self._saturated(raw_normal_n, raw_tangential_n)
        last_n, last_t, pv, pd, moving_n, pm = last
        same = self._same
        if raw_normal_n == last_n:
            same[0] += 1
            if same[0] >= self.frozen_load_cell_periods:
                yield self._frozen_cell("normal", raw_normal_n, same[0])
        else:
            same[0] = 0
        if raw_tangential_n == last_t:
            same[1] += 1
            if same[1] >= self.frozen_load_cell_periods:
                yield self._frozen_cell("tangential", raw_tangential_n, same[1])
        else:
            same[1] = 0
        fn = m.normal_force_n
        if not abs(fn) <= self.normal_limit_n:
            yield Trip.of("normal_force", f"the normal force read {fn:.1f} N, beyond the limit "
                         f"{self.normal_limit_n:.1f} N", normal_force_n=fn,
                         limit_n=self.normal_limit_n)
        ft = m.tangential_force_n
        if not abs(ft) <= self.tangential_limit_n:
            yield Trip.of("tangential_force", f"the tangential force read {ft:.1f} N, beyond "
                         f"the limit {self.tangential_limit_n:.1f} N", tangential_force_n=ft,
                         limit_n=self.tangential_limit_n)
        # --- the encoders: frozen counts, jumps, overspeed
        wv, wm, wd = m.vertical_speed_rad_s, m.disk_motor_speed_rad_s, m.disk_speed_rad_s
        if wv == 0.0 or wm == 0.0 or wd == 0.0:  # a count held: from a speed it can't be?
            fv, fm, fd = self.frozen_from_rad_s
            for w, p, f, axis, what in ((wv, pv, fv, VERTICAL_ENCODER, "the vertical motor's"),
                                        (wm, pm, fm, DISK, "the disk motor's"),
                                        (wd, pd, fd, DISK, "the disk's")):
                if w == 0.0 and abs(p) > f:
                    yield Trip.of("encoder_frozen", f"{what} encoder stopped counting at once "
                                 f"from {p * RAD_S_TO_RPM:.0f} rpm, faster than its drive can "
                                 f"brake (from {f * RAD_S_TO_RPM:.0f} rpm at most)", (axis,),
                                 encoder=what, speed_before_rpm=p * RAD_S_TO_RPM,
                                 limit_rpm=f * RAD_S_TO_RPM)
        # a vertical count that holds while the force rises (the carrier must have moved in;
        # a force that falls may be a broken specimen or a failed cell) or while the drive
        # is torqued: the encoder froze, or the axis does not move
        if wv == 0.0:
            if math.isnan(moving_n):  # the run's first reading
                moving_n = fn
                self._last = (*self._last[:4], fn, wm)
            change = fn - moving_n
            if not change <= self.frozen_force_n:
                yield Trip.of("encoder_frozen", f"the normal force rose by {change:.0f} N "
                             "while the vertical motor's encoder did not count: a frozen "
                             "encoder, a lost motor torque or a blocked axis", (VERTICAL_ENCODER,),
                             force_change_n=change, limit_n=self.frozen_force_n)
        frozen = self._frozen
        if wv == 0.0 and not (abs(self.vertical_torque_nm)
                              < self._torqued_nm + abs(fn) * self._per_spindle):
            frozen[0] += 1
            if frozen[0] >= self.frozen_encoder_periods:
                yield Trip.of("encoder_frozen", f"the vertical motor's encoder did not count for "
                             f"{frozen[0]} periods under a torque command of "
                             f"{self.vertical_torque_nm:.2f} N m: a frozen encoder, a lost "
                             "motor torque or a blocked axis", (VERTICAL_ENCODER,),
                             periods=frozen[0],
                             torque_nm=self.vertical_torque_nm)
        else:
            frozen[0] = 0
        jv, jm, jd = self.jump_rad_s
        if not (abs(wv - pv) <= jv and abs(wm - pm) <= jm and abs(wd - pd) <= jd):
            if not self._first:
                yield self._jump(wv - pv, wm - pm, wd - pd)
        self._first = False
        if not abs(wv) <= self.vertical_overspeed_rad_s:
            yield self._overspeed("vertical_overspeed", "vertical motor", wv,
                                   self.vertical_overspeed_rad_s)
        w_disk = wm / self.belt
        if not (abs(wd) <= self.disk_overspeed_rad_s
                and abs(w_disk) <= self.disk_overspeed_rad_s):
            w = wd if abs(wd) > abs(w_disk) else w_disk
            yield self._overspeed("disk_overspeed", "disk", w, self.disk_overspeed_rad_s)
        # the disk's two encoders: one that holds its count while the other one moves
        # (slowly: faster, the hold is seen at once above)
        if abs(w_disk - wd) > self.agree_rad_s:
            if wm == 0.0:
                frozen[1] += 1
                if frozen[1] >= self.frozen_encoder_periods:
                    yield self._frozen_encoder("the disk motor's encoder", frozen[1],
                                                disk_speed_rpm=wd * RAD_S_TO_RPM)
            elif wd == 0.0:
                frozen[2] += 1
                if frozen[2] >= self.frozen_encoder_periods:
                    yield self._frozen_encoder("the disk's encoder", frozen[2],
                                                disk_motor_speed_rpm=wm * RAD_S_TO_RPM)
        else:
            frozen[1] = frozen[2] = 0
        # --- the carrier's travel
        angle = m.vertical_angle_rad
        low, high = self.travel_rad
        if not low <= angle <= high:
            yield self._travel(angle)
        # --- following errors (a NaN reference: torque mode, nothing to follow), counted
        # while the axis moves: from rest, its static friction's breakaway may take the
        # loop's integral a while at a crawl, and an axis that does not move at all is the
        # stall's and the standstill's to judge
        still_d, still_v = self.disk_still_rad_s, self.vertical_still_rad_s
        moving_d = abs(w_disk) >= still_d or abs(wd) >= still_d
        moving_v = abs(wv) >= still_v
        band = min(self.disk_band_rad_s, max(still_d, self.disk_band_share * abs(disk_ref_rad_s)))
        if moving_d and abs(disk_ref_rad_s - w_disk) > band:
            self._disk_late += 1
            if self._disk_late >= self.following_periods:
                yield self._following("disk_following_error", "disk", disk_ref_rad_s, w_disk,
                                       band, self._disk_late)
        else:
            self._disk_late = 0
        band = min(self.vertical_band_rad_s,
                   max(still_v, self.vertical_band_share * abs(vertical_ref_rad_s)))
        if moving_v and abs(vertical_ref_rad_s - wv) > band:
            self._vertical_late += 1
            if self._vertical_late >= self.following_periods:
                yield self._following("vertical_following_error", "vertical motor",
                                       vertical_ref_rad_s, wv, band, self._vertical_late)
        else:
            self._vertical_late = 0
        # --- stalls: a motor at its torque limit, its axis not moving
        stalled, limit_v, limit_d = self._stalled, *self.stall_torque_nm
        if not moving_v and abs(self.vertical_torque_nm) >= limit_v:
            stalled[0] += 1
            if stalled[0] >= self.stall_periods:
                yield self._stall("vertical_stall", "vertical motor", self.vertical_torque_nm,
                                  limit_v, wv, still_v, stalled[0])
        else:
            stalled[0] = 0
        if not moving_d and abs(disk_torque_nm) >= limit_d:
            stalled[1] += 1
            if stalled[1] >= self.stall_periods:
                yield self._stall("disk_stall", "disk motor", disk_torque_nm, limit_d,
                                  max(abs(w_disk), abs(wd)), still_d, stalled[1])
        else:
            stalled[1] = 0
        # --- standstill: an axis asked to move (a reference of twice its standstill speed:
        # the disk in any step that turns it, by its reference before the prefilter, which
        # a reference of exactly twice the standstill speed only approaches; the vertical
        # motor in speed control) that does not. The disk is judged by its own encoder: a
        # motor that turns on a slipping or broken belt does not turn the disk
        still = self._still
        if not moving_v and abs(vertical_ref_rad_s) >= 2.0 * still_v:
            still[0] += 1
            if still[0] >= self.standstill_periods:
                yield self._standstill("vertical_standstill", "vertical motor",
                                       vertical_ref_rad_s, wv, still_v, still[0])
        else:
            still[0] = 0
        if not abs(wd) >= still_d and abs(disk_asked_rad_s) >= 2.0 * still_d:
            still[1] += 1
            if still[1] >= self.standstill_periods:
                yield self._standstill("disk_standstill", "disk", disk_asked_rad_s, wd,
                                       still_d, still[1])
        else:
            still[1] = 0
        # --- contact lost while the force loop presses
        if force_mode and in_contact and fn < self.contact_threshold_n:
            self._lost += 1
            if self._lost >= self.contact_lost_periods:
                yield Trip.of("contact_lost", f"the normal force stayed under the contact "
                             f"threshold {self.contact_threshold_n:g} N for "
                             f"{self._lost * self.period_s:.3f} s in force control (now "
                             f"{fn:.1f} N)", normal_force_n=fn,
                             threshold_n=self.contact_threshold_n,
                             duration_s=self._lost * self.period_s)
        else:
            self._lost = 0

    # --- the trips' messages (off the common path) --------------------------------------
    def _saturated(self, raw_n: float, raw_t: float) -> Trip:
        sat_n, sat_t = self.saturation_n
        channel, raw, sat = (("normal", raw_n, sat_n) if not abs(raw_n) < sat_n
                             else ("tangential", raw_t, sat_t))
        return Trip.of("load_cell_saturated", f"the load cell's {channel} channel read {raw:.1f} "
                       f"N raw, at its saturation {sat:.1f} N", channel=channel, raw_n=raw,
                       saturation_n=sat)

    def _frozen_cell(self, channel: str, raw: float, periods: int) -> Trip:
        what = "dropped out (reads exactly 0)" if raw == 0.0 else "stuck"
        return Trip.of("load_cell_frozen", f"the load cell's {channel} channel {what}: "
                       f"{raw:.3f} N raw for {periods} periods", channel=channel, raw_n=raw,
                       periods=periods)

    def _jump(self, dv: float, dm: float, dd: float) -> Trip:
        jv, jm, jd = self.jump_rad_s
        name, change, limit, axis = max(
            (("the vertical motor's", dv, jv, VERTICAL_ENCODER),
             ("the disk motor's", dm, jm, DISK),
             ("the disk's", dd, jd, DISK)),
            key=lambda c: abs(c[1]) / c[2] if c[1] == c[1] else math.inf)  # NaN: the worst
        return Trip.of("encoder_jump", f"{name} encoder speed changed by "
                       f"{change * RAD_S_TO_RPM:.0f} rpm in one period, more than the drive can "
                       f"({limit * RAD_S_TO_RPM:.0f} rpm)", (axis,), encoder=name,
                       speed_change_rpm=change * RAD_S_TO_RPM, limit_rpm=limit * RAD_S_TO_RPM)

    def _overspeed(self, name: str, what: str, w: float, limit: float) -> Trip:
        return Trip.of(name, f"the {what} turned at {w * RAD_S_TO_RPM:.0f} rpm, beyond "
                       f"{limit * RAD_S_TO_RPM:.0f} rpm", speed_rpm=w * RAD_S_TO_RPM,
                       limit_rpm=limit * RAD_S_TO_RPM)

    def _frozen_encoder(self, what: str, periods: int, **values: float) -> Trip:
        return Trip.of("encoder_frozen", f"{what} stopped counting for {periods} periods "
                       f"while the disk's other encoder counted", (DISK,), periods=periods,
                       **values)

    def _travel(self, angle: float) -> Trip:
        mm = angle / self.spindle_ratio_rad_per_m * MM_PER_M
        low, high = (a / self.spindle_ratio_rad_per_m * MM_PER_M for a in self.travel_rad)
        side = (f"past the soft limit {high:g} mm towards the disk"
                if not angle <= self.travel_rad[1]
                else f"past the soft limit {low:g} mm away from the disk")
        return Trip.of("carrier_travel", f"the carrier travelled to {mm:.3f} mm, {side}",
                       carrier_position_mm=mm, travel_min_mm=low, travel_max_mm=high)

    def _following(self, name: str, what: str, ref: float, w: float, band: float,
                   periods: int) -> Trip:
        return Trip.of(name, f"the {what} speed {w * RAD_S_TO_RPM:.4g} rpm stayed more than "
                       f"{band * RAD_S_TO_RPM:.4g} rpm off its reference "
                       f"{ref * RAD_S_TO_RPM:.4g} rpm for {periods * self.period_s:.2f} s",
                       speed_rpm=w * RAD_S_TO_RPM, reference_rpm=ref * RAD_S_TO_RPM,
                       band_rpm=band * RAD_S_TO_RPM, duration_s=periods * self.period_s)


    def _stall(self, name: str, what: str, torque: float, limit: float, w: float,
               still: float, periods: int) -> Trip:
        peak = self.peak_torque_nm[0 if name == "vertical_stall" else 1]
        return Trip.of(name, f"the {what} was commanded {torque:.2f} N m, at its torque limit "
                       f"(at least {self.stall_share * 100:g} % of its {peak:g} N m peak: "
                       f"{limit:.2f} N m), for {periods * self.period_s:.3f} s while it did not "
                       f"move ({abs(w) * RAD_S_TO_RPM:.2f} rpm, under {still * RAD_S_TO_RPM:g} "
                       "rpm)", torque_nm=torque, limit_nm=limit, peak_torque_nm=peak,
                       speed_rpm=w * RAD_S_TO_RPM, standstill_rpm=still * RAD_S_TO_RPM,
                       duration_s=periods * self.period_s)

    def _standstill(self, name: str, what: str, ref: float, w: float, still: float,
                    periods: int) -> Trip:
        return Trip.of(name, f"the {what} stood still ({abs(w) * RAD_S_TO_RPM:.2f} rpm, under "
                       f"{still * RAD_S_TO_RPM:g} rpm) for {periods * self.period_s:.3f} s while "
                       f"its reference asked {ref * RAD_S_TO_RPM:.2f} rpm",
                       speed_rpm=w * RAD_S_TO_RPM, reference_rpm=ref * RAD_S_TO_RPM,
                       standstill_rpm=still * RAD_S_TO_RPM, duration_s=periods * self.period_s)
