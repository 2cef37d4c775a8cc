"""The rig's hardware facts: what a lab writes down of its tribometer, and all the control
system is told of it by the rig file.

The sampling period, the motors' ratings and torque limits, the spindle and belt ratios,
the track radius, the encoders' resolutions, the start and lift heights, whether the
leaf-spring suspension is fitted, the specimen's contact area and thermal lengthening, the
load cell's ranges, the interlocks' trip limits. "paper" marks a value the paper states,
"reference" a value of the reference rig (`docs/reference-rig.md`) chosen to reproduce the
paper's measurements, "chosen" a value this project picked where neither says (reason
given). Every field has a range a real rig of this kind can have (far wider than the
reference rig, narrow enough that the loop, the tuning and the run-time estimates stay
finite), and the types are strict: no booleans or strings for numbers, no floats for
integers.

What only the simulated plant knows (its friction pair, surface, drives' true parameters,
stiffness and damping, noise, thermal model) is `controller.sim.truth`'s; the rig file
composes the two section by section, with the faults the simulated rig is told to develop
(`controller.sim.rig_file.RigConfig`, a `RigFacts`), so the control system reads a rig
file through these fields alone and never imports the simulation's truth. The rig model
(`controller.model`) is these facts with what commissioning measures.
"""

from __future__ import annotations

import math

from pydantic import Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from tribo.controller.strict import StrictModel
from tribo.controller.units import MM_PER_M

MIN_ENCODER_COUNTS = 1e4
"""The coarsest encoder accepted (counts per revolution)."""


class SamplingFacts(StrictModel):
    period_s: float = Field(
        0.002, ge=1e-4, le=0.02, description="controller sampling time T, s (paper: 2 ms; "
        "0.1 to 20 ms: the loop's work must fit a period, and a slower loop cannot hold the "
        "vertical mode)")


class VerticalFacts(StrictModel):
    rated_torque_nm: float = Field(
        0.5, ge=1e-3, le=1000, description="rated motor torque, N m (paper)")
    peak_torque_nm: float = Field(
        1.5, ge=1e-3, le=1000, description="torque limit, N m (reference)")
    rated_speed_rpm: float = Field(
        6000.0, ge=1, le=100000, description="rated motor speed, rpm (paper)")
    spindle_ratio_rad_per_mm: float = Field(
        2 * math.pi, ge=0.01, le=1000, description="spindle ratio i_v, motor angle per carrier "
        "travel, rad/mm (paper: 2 pi, 1 mm per motor revolution)"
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


class SuspensionFacts(StrictModel):
    fitted: bool = Field(False, description="leaf-spring suspension mounted (paper, Fig. 3)")


class DiskFacts(StrictModel):
    rated_torque_nm: float = Field(
        9.8, ge=1e-3, le=10000, description="rated motor torque, N m (paper)")
    peak_torque_nm: float = Field(
        30.0, ge=1e-3, le=10000, description="torque limit, N m (reference)")
    rated_speed_rpm: float = Field(
        6000.0, ge=1, le=100000, description="rated motor speed, rpm (paper)")
    belt_ratio: float = Field(
        3.0, ge=0.1, le=100, description="belt ratio i_bd, motor/disk (paper)")
    track_radius_m: float = Field(
        0.1, ge=1e-3, le=1, description="wear-track radius, m (reference)")
    motor_encoder_counts_per_rev: float = Field(
        2e6, ge=MIN_ENCODER_COUNTS, le=1e9, description="motor encoder counts per revolution "
        "(paper; at least 10 000)")
    disk_encoder_counts_per_rev: float = Field(
        5e6, ge=MIN_ENCODER_COUNTS, le=1e9, description="disk-side encoder counts per "
        "revolution (paper; at least 10 000)")


class FrictionPairFacts(StrictModel):
    """The specimen's facts a lab writes down (its friction and wear are the test's
    result, not facts)."""

    pin_contact_area_mm2: float = Field(
        28.3, ge=0.1, le=1e4, description="the pin's flat contact face, mm^2 (chosen: a "
        "6 mm diameter pin; a fact of the specimen the control system knows)")
    pin_expansion_um_per_k: float = Field(
        0.24, ge=0, le=100, description="the pin's thermal lengthening per kelvin above "
        "ambient, um/K (chosen: 20 mm of steel, 12e-6/K; a fact of the specimen)")


class LoadCellFacts(StrictModel):
    normal_range_n: float = Field(
        2000.0, ge=1, le=1e5, description="normal force range, N (paper)")
    tangential_range_n: float = Field(
        600.0, ge=1, le=1e5, description="tangential force range, N (paper)")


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


class RigFacts(StrictModel):
    """The rig file's hardware facts, section by section as the rig file has them; a rig
    file (`controller.sim.rig_file.RigConfig`) is one. Defaults are the reference rig."""

    sampling: SamplingFacts = Field(default_factory=SamplingFacts)
    vertical: VerticalFacts = Field(default_factory=VerticalFacts)
    suspension: SuspensionFacts = Field(default_factory=SuspensionFacts)
    disk: DiskFacts = Field(default_factory=DiskFacts)
    friction_pair: FrictionPairFacts = Field(default_factory=FrictionPairFacts)
    load_cell: LoadCellFacts = Field(default_factory=LoadCellFacts)
    interlocks: InterlockConfig = Field(default_factory=InterlockConfig)

    @property
    def spindle_ratio_rad_per_m(self) -> float:
        return self.vertical.spindle_ratio_rad_per_mm * MM_PER_M

    @property
    def max_disk_speed_rpm(self) -> float:
        return self.disk.rated_speed_rpm / self.disk.belt_ratio


def rig_file_facts() -> frozenset[str]:
    """The facts as dotted rig-file paths (`disk.track_radius_m`): every field of a
    `RigFacts` section. Everything else of the rig file is the simulation's truth."""
    return frozenset(f"{section}.{name}" for section, info in RigFacts.model_fields.items()
                     for name in info.annotation.model_fields)
