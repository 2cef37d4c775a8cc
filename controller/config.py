"""Rig and controller parameters with their sourced defaults and their ranges.

Every number of the simulated rig and of the control system lives here, once, so that a
rig file, a recipe or a test can override any of them. "paper" marks a value the paper
states, "reference" a value of the reference rig (`docs/reference-rig.md`) chosen to
reproduce the paper's measurements, "chosen" a value this project picked where neither
says (reason given).

Every field has a range a real rig of this kind can have (far wider than the reference
rig, narrow enough that the loop, the tuning and the run-time estimates stay finite), and
the types are strict: no booleans or strings for numbers, no floats for integers. A rig is
accepted only if the controllers can be tuned on it (`RigConfig` runs the tuning as part
of its validation), so an untunable rig is refused with the field and the reason instead
of failing later in the control process.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.faults import MAX_FAULTS, Fault
from tribo.controller.strict import StrictModel
from tribo.controller.units import MM_PER_M, MM_PER_UM, MS_PER_S

__all__ = ["StrictModel"]  # defined in controller.strict, imported from here by most code

MIN_ENCODER_COUNTS = 1e4
"""The coarsest encoder accepted (counts per revolution)."""




class SamplingConfig(StrictModel):
    period_s: float = Field(
        0.002, ge=1e-4, le=0.02, description="controller sampling time T, s (paper: 2 ms; "
        "0.1 to 20 ms: the loop's work must fit a period, and a slower loop cannot hold the "
        "vertical mode)")
    integration_substeps: int = Field(
        8, ge=1, le=64, description="plant integration sub-steps per sampling period (chosen: "
        "halving the sub-step from 8 moves no test figure by more than 2 %)"
    )


class VerticalConfig(StrictModel):
    inertia_kgm2: float = Field(
        2e-4, ge=1e-7, le=1.0, description="J_v at the motor shaft, kg m^2 (reference)")
    torque_lag_s: float = Field(
        0.002, ge=1e-5, le=0.05, description="torque loop lag T_m, s (paper)")
    rated_torque_nm: float = Field(
        0.5, ge=1e-3, le=1000, description="rated motor torque, N m (paper)")
    peak_torque_nm: float = Field(
        1.5, ge=1e-3, le=1000, description="torque limit, N m (reference)")
    rated_speed_rpm: float = Field(
        6000.0, ge=1, le=100000, description="rated motor speed, rpm (paper)")
    coulomb_torque_nm: float = Field(
        0.05, ge=0, le=100, description="Coulomb friction M_Cv, N m (reference)")
    viscous_nm_s_per_rad: float = Field(
        1e-5, ge=0, le=10, description="viscous friction, N m s/rad (reference)")
    spindle_ratio_rad_per_mm: float = Field(
        2 * math.pi, ge=0.01, le=1000, description="spindle ratio i_v, motor angle per carrier "
        "travel, rad/mm (paper: 2 pi, 1 mm per motor revolution)"
    )
    stiffness_n_per_m: float = Field(
        1e7, ge=1e3, le=1e10, description="spindle-drive stiffness c_sp, N/m (reference)"
    )
    contact_damping_ratio: float = Field(
        0.02, ge=0, lt=1, description="damping ratio of the vertical mode (reference)"
    )
    encoder_counts_per_rev: float = Field(
        2e6, ge=MIN_ENCODER_COUNTS, le=1e9, description="vertical motor encoder counts per "
        "revolution after interpolation (chosen: the paper's disk motor encoder, the same "
        "servo family; at least 10 000: a coarser one makes the measured speed, the "
        "controllers' input, a staircase)"
    )
    initial_gap_mm: float = Field(
        0.5, ge=0.05, le=50, description="specimen height above the disk at start, mm "
        "(chosen: 0.1 s of touchdown lowering; above the surface's highest point)"
    )
    lift_height_mm: float = Field(
        0.5, ge=0.05, le=50, description="height above the contact the specimen is lifted to "
        "by lift_off and in the safe state, mm (chosen: back to the start height; above the "
        "surface's highest point)"
    )
    end_stop_margin_mm: float = Field(
        1.0, ge=0.01, le=100, description="simulation: the carrier's hard end stops lie this "
        "far beyond the soft travel limits (interlocks.travel_min_mm, travel_max_mm), mm "
        "(chosen: 1 mm, a typical stop clearance)"
    )


class SuspensionConfig(StrictModel):
    fitted: bool = Field(False, description="leaf-spring suspension mounted (paper, Fig. 3)")
    stiffness_n_per_m: float = Field(
        1e5, ge=1e2, le=1e10, description="three leaf springs c_ls, N/m (reference)")
    damping_ratio: float = Field(
        0.02, ge=0, lt=1, description="damping of the rubbing leaves, as a ratio of the suspended "
        "vertical mode (reference: light, about 0.02)"
    )


class ProfileHarmonic(StrictModel):
    harmonic: int = Field(..., ge=1, le=360, description="order per disk revolution")
    amplitude_um: float = Field(..., ge=0, le=1000, description="surface height amplitude, um")
    phase_rad: float = Field(0.0, ge=-100, le=100, description="phase at disk angle 0, rad")


def _default_profile() -> list[ProfileHarmonic]:
    # reference: harmonics 1, 2, 3 of 20, 4 and 2 um (about 40 um peak to peak);
    # phases chosen so the shape is not symmetric.
    return [
        ProfileHarmonic(harmonic=1, amplitude_um=20.0, phase_rad=0.3),
        ProfileHarmonic(harmonic=2, amplitude_um=4.0, phase_rad=1.1),
        ProfileHarmonic(harmonic=3, amplitude_um=2.0, phase_rad=-0.7),
    ]


class DiskConfig(StrictModel):
    inertia_kgm2: float = Field(
        8e-3, ge=1e-6, le=10, description="J_r at the motor shaft, kg m^2 (reference)")
    torque_lag_s: float = Field(
        0.002, ge=1e-5, le=0.05, description="torque loop lag T_m, s (paper)")
    rated_torque_nm: float = Field(
        9.8, ge=1e-3, le=10000, description="rated motor torque, N m (paper)")
    peak_torque_nm: float = Field(
        30.0, ge=1e-3, le=10000, description="torque limit, N m (reference)")
    rated_speed_rpm: float = Field(
        6000.0, ge=1, le=100000, description="rated motor speed, rpm (paper)")
    belt_ratio: float = Field(
        3.0, ge=0.1, le=100, description="belt ratio i_bd, motor/disk (paper)")
    coulomb_torque_nm: float = Field(
        0.1, ge=0, le=1000, description="drive Coulomb friction, N m (reference)")
    viscous_nm_s_per_rad: float = Field(
        2e-4, ge=0, le=100, description="drive viscous friction, N m s/rad (reference)"
    )
    track_radius_m: float = Field(
        0.1, ge=1e-3, le=1, description="wear-track radius, m (reference)")
    motor_encoder_counts_per_rev: float = Field(
        2e6, ge=MIN_ENCODER_COUNTS, le=1e9, description="motor encoder counts per revolution "
        "(paper; at least 10 000)")
    disk_encoder_counts_per_rev: float = Field(
        5e6, ge=MIN_ENCODER_COUNTS, le=1e9, description="disk-side encoder counts per "
        "revolution (paper; at least 10 000)")
    profile_um: list[ProfileHarmonic] = Field(
        default_factory=_default_profile, max_length=64, description="disk surface height"
    )


class FrictionPairConfig(StrictModel):
    """Stribeck curve mu(v) = mu_c + (mu_s - mu_c) exp(-(|v|/v_s)^delta) + mu_v |v|."""

    mu_static: float = Field(0.45, ge=0, le=2, description="near zero sliding speed (reference)")
    mu_coulomb: float = Field(0.35, ge=0, le=2, description="at speed (reference)")
    stribeck_speed_m_s: float = Field(
        0.05, ge=1e-4, le=10, description="v_s, m/s (reference)")
    exponent: float = Field(1.0, ge=0.1, le=10, description="delta (reference)")
    mu_viscous_s_per_m: float = Field(0.0, ge=0, le=10, description="mu_v (chosen: dry pair)")
    fade_per_k: float = Field(
        0.0, ge=0, le=0.05, description="fade: mu(v) is multiplied by 1 - fade_per_k (T - "
        "T_ambient) with T the specimen's temperature, at least by FADE_FLOOR, 1/K (chosen: "
        "0, a pair without fade; a clutch facing fades by about 0.002/K)")
    specific_wear_rate_mm3_per_n_m: float = Field(
        1e-5, ge=0, le=1e-2, description="the pin's Archard specific wear rate k: worn "
        "volume per normal force and sliding distance, mm^3/(N m) (chosen: 1e-5, the mild "
        "wear of a dry organic facing on steel, 1e-6 to 1e-4; simulation truth)")
    pin_contact_area_mm2: float = Field(
        28.3, ge=0.1, le=1e4, description="the pin's flat contact face, mm^2 (chosen: a "
        "6 mm diameter pin; a fact of the specimen the control system knows)")
    pin_expansion_um_per_k: float = Field(
        0.24, ge=0, le=100, description="the pin's thermal lengthening per kelvin above "
        "ambient, um/K (chosen: 20 mm of steel, 12e-6/K; a fact of the specimen)")


FADE_FLOOR = 0.2
"""The least fraction of mu(v) fade leaves: a hot pair still rubs (chosen)."""


class ThermalConfig(StrictModel):
    """The simulated rig's lumped thermal model (simulation truth; `docs/thermal-and-wear.md`).

    The friction power mu F_n v heats the contact; `partition_specimen` of it flows into the
    specimen, the rest into the disk; each is one lumped heat capacity that loses heat to
    the surroundings through one resistance (time constant tau = R C). The load cell sits
    behind the specimen holder: its temperature follows `load_cell_coupling` of the
    specimen's rise with its own time constant. Thermocouples read each with a first-order
    lag and noise. No source gives these for the reference rig: every value is chosen for a
    steel pin in a holder, a steel disk and a piezoelectric cell, reason given.
    """

    ambient_temp_c: float = Field(
        23.0, ge=-50, le=150, description="the room and every body at the start, degC "
        "(chosen: a laboratory's standard 23 degC)")
    partition_specimen: float = Field(
        0.5, ge=0, le=1, description="share of the friction power into the specimen "
        "(chosen: equal shares, between Blok's partition for a slow and a fast disk)")
    specimen_heat_capacity_j_per_k: float = Field(
        100.0, ge=0.1, le=1e6, description="specimen and holder, J/K (chosen: 0.2 kg of "
        "steel, 460 J/(kg K))")
    specimen_time_constant_s: float = Field(
        120.0, ge=0.1, le=1e6, description="specimen cooling time constant R C, s (chosen: "
        "2 min for a small holder in still air)")
    disk_heat_capacity_j_per_k: float = Field(
        1500.0, ge=0.1, le=1e7, description="the disk, J/K (chosen: 3.3 kg of steel)")
    disk_time_constant_s: float = Field(
        900.0, ge=0.1, le=1e7, description="disk cooling time constant R C, s (chosen: "
        "15 min for a turning disk on its spindle)")
    load_cell_coupling: float = Field(
        0.2, ge=0, le=1, description="share of the specimen's temperature rise the load cell "
        "reaches in the steady state (chosen: the holder between them is a heat break)")
    load_cell_time_constant_s: float = Field(
        600.0, ge=0.1, le=1e7, description="the load cell's thermal time constant, s "
        "(chosen: a steel-housed cell, 10 min)")
    normal_drift_n_per_k: float = Field(
        0.04, ge=-100, le=100, description="the normal channel's zero drift per kelvin of "
        "the load cell above ambient, N/K (chosen: 0.002 % of the 2000 N range per K, a "
        "piezoelectric cell with its charge amplifier)")
    thermocouple_lag_s: float = Field(
        1.0, ge=0, le=100, description="each thermocouple's first-order lag, s (chosen: a "
        "1.5 mm sheathed type K in a drilled hole)")
    thermocouple_noise_c: float = Field(
        0.05, ge=0, le=10, description="RMS noise of each thermocouple reading, degC "
        "(chosen: a type K amplifier's flicker)")


class LoadCellConfig(StrictModel):
    normal_range_n: float = Field(
        2000.0, ge=1, le=1e5, description="normal force range, N (paper)")
    tangential_range_n: float = Field(
        600.0, ge=1, le=1e5, description="tangential force range, N (paper)")
    noise_n: float = Field(
        0.3, ge=0, le=100, description="RMS noise of each channel, N (reference)")
    normal_offset_n: float = Field(
        0.6, ge=-100, le=100, description="the normal channel's zero offset, N (simulation "
        "truth: what a tare measures; reference: a small zero drift, 0.03 % of the range)")
    tangential_offset_n: float = Field(
        -0.4, ge=-100, le=100, description="the tangential channel's zero offset, N "
        "(simulation truth; reference: 0.07 % of the range)")


class InterlockConfig(StrictModel):
    """The trip limits the control process checks every period during a run (rig facts).

    Every default is chosen (no source gives them for this rig); the reason is given, and
    `docs/safety.md` says how each is detected and tested.
    """

    normal_force_limit_pct: float = Field(
        90.0, ge=10, le=100, description="normal force trip, % of the load cell's normal "
        "range (chosen: 10 % under the range, room for a touchdown's overshoot before the "
        "cell saturates)")
    tangential_force_limit_pct: float = Field(
        95.0, ge=10, le=100, description="tangential force trip, % of the load cell's "
        "tangential range (chosen)")
    saturation_pct: float = Field(
        99.5, ge=50, le=100, description="a raw load-cell reading at this % of its range "
        "counts as saturated (chosen: an amplifier clips within 0.5 % of its range)")
    load_cell_frozen_periods: int = Field(
        10, ge=0, le=10000, description="a load-cell channel whose reading does not change "
        "for this many periods is stuck or dropped out, 0 turns the check off (chosen: "
        "20 ms; a live channel's noise changes every reading of any real amplifier)")
    disk_overspeed_pct: float = Field(
        125.0, ge=100, le=200, description="disk overspeed trip, % of the maximum disk speed "
        "(disk motor rated speed / belt ratio) (chosen: a drive identification's torque step "
        "carries a motor up to some 15 % past its rated speed before it coasts)")
    vertical_overspeed_pct: float = Field(
        125.0, ge=100, le=200, description="vertical motor overspeed trip, % of its rated "
        "speed (chosen: as the disk's)")
    travel_min_mm: float = Field(
        -30.0, ge=-1000, le=-1, description="soft limit of the carrier's travel away from the "
        "disk, from its start position, mm (positive towards the disk; chosen: room for a "
        "vertical drive identification's 20 mm; at least 1 mm: the safe stop lifts back to "
        "the start position and may overshoot it a little)")
    travel_max_mm: float = Field(
        75.0, ge=0.05, le=1000, description="soft limit of the carrier's travel towards the "
        "disk, from its start position, mm (chosen: the largest start gap accepted, 50 mm, "
        "plus the reference leaf springs' 20 mm under the load cell's full range)")
    disk_following_error_rpm: float = Field(
        100.0, ge=1, le=10000, description="the widest the disk speed following error band "
        "gets (at high speed): the band about the (prefiltered) reference is "
        "disk_following_error_pct of the reference, at least disk_standstill_rpm and at most "
        "this, rpm (chosen: 100 rpm, a third of the wear test's 300 rpm; at most 10000 rpm, "
        "beyond any disk's speed: the band is then the share alone; above "
        "disk_standstill_rpm)")
    disk_following_error_pct: float = Field(
        20.0, ge=1, le=50, description="the disk speed following error band as a % of its "
        "(prefiltered) reference's magnitude, between disk_standstill_rpm and "
        "disk_following_error_rpm; counted while the disk moves (at rest a jam is the stall's "
        "and the standstill's to find) (chosen: 20 %; the example recipes leave it only in "
        "transients of at most 0.12 s: their speed steps, the harmonic sweep's slow turns; "
        "at most 50 %, so that a disk within the band of a reference of twice its standstill "
        "speed is moving)")
    disk_standstill_rpm: float = Field(
        0.5, ge=0.01, le=100, description="the disk counts as not moving while both its "
        "encoders read under this speed (for the standstill check: while its own encoder "
        "does, the motor's may turn on a slipping belt); it is the floor of its "
        "following-error band, and a reference of twice it asks the disk to turn, rpm "
        "(chosen: 0.5 rpm, under a third of the slowest speed the example recipes use, "
        "record_profile's 1.6 rpm, and 100 speed quanta of the reference disk motor's "
        "encoder at 2 ms; at most 100 rpm, a third of the wear test's speed, and under "
        "disk_following_error_rpm: a floor above the band's cap would invert the band)")
    vertical_following_error_rpm: float = Field(
        300.0, ge=1, le=100000, description="the widest the vertical motor speed following "
        "error band gets (speed-controlled phases only): the band is "
        "vertical_following_error_pct of the reference, at least vertical_standstill_rpm and "
        "at most this, rpm (chosen: above a touchdown's braking transient; at most 100000 "
        "rpm, beyond any motor's speed: the band is then the share alone; above "
        "vertical_standstill_rpm)")
    vertical_following_error_pct: float = Field(
        20.0, ge=1, le=50, description="the vertical motor speed following error band as a % "
        "of its reference's magnitude, between vertical_standstill_rpm and "
        "vertical_following_error_rpm, speed-controlled phases only, counted while the motor "
        "moves (chosen: 20 %, as the disk's; the example recipes leave it for at most 24 "
        "periods, a touchdown's braking and reversal)")
    vertical_standstill_rpm: float = Field(
        10.0, ge=0.01, le=1000, description="the vertical motor counts as not moving under "
        "this speed; the floor of its following-error band, and a speed reference of twice it "
        "asks it to move, rpm (chosen: 10 rpm, 0.17 mm/s of the reference carrier; a 33rd of "
        "a touchdown's 330 rpm and a tenth of the commissioning's 100 rpm lowering; at most "
        "1000 rpm, the commissioning's return speed, and under vertical_following_error_rpm: "
        "a floor above the band's cap would invert the band)")
    stall_torque_pct: float = Field(
        95.0, ge=50, le=100, description="a motor commanded at least this % of its peak torque "
        "is at its torque limit (chosen: 95 %, the speed loop's output saturated, with room "
        "for its anti-windup backing off a little)")
    stall_s: float = Field(
        0.1, ge=0.01, le=60, description="a motor at its torque limit while its axis does not "
        "move (under its standstill speed) for this long has stalled: a jam, a blocked "
        "spindle, a drive that does not make its torque, s (chosen: 0.1 s; the reference "
        "drives' peak torque carries a free axis past its standstill speed within a period, "
        "and the example recipes never hold a motor at its limit at rest for more than one)")
    standstill_s: float = Field(
        2.0, ge=0.01, le=60, description="an axis asked to move (a reference of at least twice "
        "its standstill speed, before the disk's prefilter: the disk in any step that turns "
        "it, the vertical motor in a speed-controlled phase) that stays under its standstill "
        "speed (the disk: by its own encoder) this long trips, s (chosen: 2 s, twice the "
        "longest breakaway a recipe can ask of the reference rig: the disk's speed loop "
        "builds up the static friction's torque by its integral, slowest at the lowest "
        "reference judged, twice disk_standstill_rpm, and the highest friction force a run "
        "reaches, the tangential force limit: 0.98 s at 1 rpm and 1260 N; 0.14 s at 300 N "
        "for record_profile's 1.6 rpm; at most 60 s)")
    following_error_s: float = Field(
        0.5, ge=0.01, le=60, description="how long a following error must last to trip, s "
        "(chosen: longer than the reference disk's full-range spin-up at its peak torque, "
        "0.17 s)")
    contact_lost_s: float = Field(
        0.2, ge=0.01, le=60, description="in force control, the normal force below the "
        "contact threshold for longer than this trips, s (chosen: a revolution at 300 rpm)")
    encoder_frozen_periods: int = Field(
        5, ge=1, le=10000, description="an encoder holding its count for this many periods "
        "while its drive is torqued (vertical) or while the disk's other encoder counts "
        "(disk) has frozen (chosen: 10 ms, short, for a speed loop that sees no motion drives "
        "its axis blind; under half its peak torque a vertical motor moves within a period; "
        "a count that holds at once from a speed its drive cannot brake in a period trips "
        "at once)")
    encoder_frozen_torque_pct: float = Field(
        25.0, ge=1, le=100, description="'torqued': the vertical torque command beyond what "
        "the axis's Coulomb friction and the normal force's load on the spindle hold by at "
        "least this % of the peak torque (chosen: a net torque that moves the reference "
        "vertical motor by 1500 counts in a period)")
    encoder_frozen_force_pct: float = Field(
        10.0, ge=1, le=100, description="the vertical encoder holding its count while the "
        "normal force rises by more than this % of the load cell's normal range has "
        "frozen, or its axis does not move (chosen: 200 N on the reference rig, 20 um of "
        "the spindle's compression: a carrier under force control moves long before)")
    encoder_jump_factor: float = Field(
        5.0, ge=1.5, le=1000, description="an encoder speed that changes within a period by "
        "more than this many times what the peak torque can do to the drive's inertia has "
        "jumped (chosen)")

    @model_validator(mode="after")
    def _bands_not_inverted(self) -> InterlockConfig:
        """A standstill speed at or above its following-error cap inverts the band (its
        floor above its cap) and leaves no reference that asks the axis to move within the
        band: refused, naming the field and the limit."""
        for axis in ("disk", "vertical"):
            still = getattr(self, f"{axis}_standstill_rpm")
            cap = getattr(self, f"{axis}_following_error_rpm")
            if not still < cap:
                raise ValidationError.from_exception_data(type(self).__name__, [
                    InitErrorDetails(type=PydanticCustomError(
                        "band_inverted", f"{axis}_standstill_rpm {still:g} rpm must be under "
                        f"{axis}_following_error_rpm {cap:g} rpm: the standstill speed is "
                        "the floor of the following-error band, the other its cap",
                        {"limit": cap}), loc=(f"{axis}_standstill_rpm",), input=still)])
        return self


class RigConfig(StrictModel):
    """The simulated tribometer. Defaults are the reference rig (`docs/reference-rig.md`)."""

    sampling: SamplingConfig = Field(default_factory=SamplingConfig)
    vertical: VerticalConfig = Field(default_factory=VerticalConfig)
    suspension: SuspensionConfig = Field(default_factory=SuspensionConfig)
    disk: DiskConfig = Field(default_factory=DiskConfig)
    friction_pair: FrictionPairConfig = Field(default_factory=FrictionPairConfig)
    load_cell: LoadCellConfig = Field(default_factory=LoadCellConfig)
    interlocks: InterlockConfig = Field(default_factory=InterlockConfig)
    thermal: ThermalConfig = Field(default_factory=ThermalConfig)
    faults: list[Fault] = Field(
        default_factory=list, max_length=MAX_FAULTS, description="simulation only: faults "
        "the simulated rig develops during a run (`controller.faults`)")

    @property
    def spindle_ratio_rad_per_m(self) -> float:
        return self.vertical.spindle_ratio_rad_per_mm * MM_PER_M

    @property
    def effective_stiffness_n_per_m(self) -> float:
        """Spindle in series with the leaf springs when they are fitted (paper, Sec. 2.3)."""
        c_sp = self.vertical.stiffness_n_per_m
        if not self.suspension.fitted:
            return c_sp
        c_ls = self.suspension.stiffness_n_per_m
        return c_sp * c_ls / (c_sp + c_ls)

    @property
    def max_disk_speed_rpm(self) -> float:
        return self.disk.rated_speed_rpm / self.disk.belt_ratio

    @property
    def surface_peak_mm(self) -> float:
        """The disk surface's highest point above its mean (the harmonics' amplitudes)."""
        return sum(h.amplitude_um for h in self.disk.profile_um) * MM_PER_UM

    @model_validator(mode="after")
    def _runnable(self) -> RigConfig:
        """A rig is accepted only if the simulation can integrate it, the specimen clears
        the surface at rest, and the controllers can be tuned on it (default settings): a
        rig the loop cannot run is refused here, naming the field and its limit."""
        from tribo.controller.tunability import untunable

        refusal = self._unintegrable() or untunable(self)
        if refusal is not None:
            loc, message = refusal
            raise ValidationError.from_exception_data(type(self).__name__, [InitErrorDetails(
                type=PydanticCustomError("unrunnable", message), loc=loc,
                input=getattr(getattr(self, loc[0]), loc[1]))])
        return self

    def _unintegrable(self) -> tuple[tuple[str, str], str] | None:
        """The first of the simulation's own conditions the rig breaks: a viscous friction
        the explicit sub-step integrates stably (b h / J below 1), start and lift heights
        above the surface's highest point, a soft travel limit beyond it, a load cell whose
        noise the frozen-cell interlock needs."""
        v, d = self.vertical, self.disk
        sub_step_s = self.sampling.period_s / self.sampling.integration_substeps
        for section, part, step_s in (("vertical", v, sub_step_s),
                                      ("disk", d, self.sampling.period_s)):
            limit = part.inertia_kgm2 / step_s
            if part.viscous_nm_s_per_rad >= limit:
                return (section, "viscous_nm_s_per_rad"), (
                    f"{part.viscous_nm_s_per_rad:g} N m s/rad is too much for the simulation's "
                    f"step of {step_s * MS_PER_S:g} ms with this inertia: it must stay below "
                    f"{limit:.4g} N m s/rad (inertia / step)")
        peak = self.surface_peak_mm
        for field in ("initial_gap_mm", "lift_height_mm"):
            height = getattr(v, field)
            if height <= peak:
                return ("vertical", field), (
                    f"{height:g} mm does not clear the disk surface, whose highest point is "
                    f"{peak:.4g} mm above its mean (disk.profile_um): it must be more")
        lc, lim = self.load_cell, self.interlocks
        if lc.noise_n == 0.0 and lim.load_cell_frozen_periods > 0:
            return ("load_cell", "noise_n"), (
                "a noise-free load cell reads the same value every period, which the "
                "load_cell_frozen interlock takes for a stuck cell: give noise_n more than 0 "
                "(any real amplifier's reading flickers) or set "
                "interlocks.load_cell_frozen_periods to 0")
        reach = v.initial_gap_mm + peak
        if self.interlocks.travel_max_mm <= reach:
            return ("interlocks", "travel_max_mm"), (
                f"{self.interlocks.travel_max_mm:g} mm does not reach the disk surface, "
                f"whose highest point is {reach:.4g} mm from the carrier's start "
                "(vertical.initial_gap_mm and disk.profile_um): it must be more")
        return None


TuningMethod = Literal["damping_optimum", "symmetrical_optimum"]


class ControllerConfig(StrictModel):
    """The control system's settings; the recipe's `controller` section."""

    tuning: TuningMethod = Field("damping_optimum", description="vertical speed PI tuning")
    feedforward: bool = Field(False, description="disk-unevenness feedforward (needs a profile)")
    friction_compensation: bool = Field(True, description="relay Coulomb-friction compensator")
    d2_omega: float = Field(0.5, ge=0.05, le=0.95, description="speed loop ratio D_2w (paper)")
    d3_omega: float = Field(0.5, ge=0.05, le=0.95, description="speed loop ratio D_3w (paper)")
    d2_force: float = Field(0.25, ge=0.05, le=0.95, description="force loop ratio D_2F (paper)")
    friction_lag_s: float = Field(
        0.02, ge=1e-3, le=1, description="compensator lag T_f, s (paper)")
    coulomb_estimate_nm: float | None = Field(
        None, ge=0, le=10, description="compensator magnitude; default: the rig's identified "
        "Coulomb torque"
    )
    disk_prefilter: bool = Field(
        True, description="first-order 4 T_sigma prefilter on the disk speed reference (chosen: "
        "the standard way to tame the symmetrical optimum's step overshoot)"
    )
    contact_threshold_n: float = Field(
        15.0, ge=0.1, le=500, description="touchdown detection threshold (chosen: 50 times the "
        "load-cell noise)"
    )
    settle_band_n: float = Field(
        5.0, ge=0.1, le=500, description="force is settled when within this band of the reference "
        "(chosen)"
    )
    settle_time_s: float = Field(
        0.1, ge=0, le=10, description="how long the force must stay in the band to count as "
        "settled (chosen: the paper's short delay for robust detection)"
    )
    analysis_settle_s: float = Field(
        1.0, ge=0, le=600, description="constant-speed figures skip this start-up part of a step "
        "(chosen: the disk spin-up)"
    )
