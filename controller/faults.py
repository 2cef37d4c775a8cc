"""Faults a simulated rig can be told to have: the schema of the rig file's `faults` list.

Simulation only. A fault acts at the rig I/O seam (`controller.sim.fault_injection`), so the
same list reaches the in-process simulation and a `tribo plant` bridge, and the control
system meets it only as a real rig's failure would show: through its readings, its drives
and its link. Each fault starts at `at_s` (run time: the simulated rig's time since the run
began) and lasts `duration_s` (None: to the end of the run).

The types and what they do:

- `load_cell_stuck`: the channel(s) keep the reading of the moment the fault began;
- `load_cell_dropout`: the channel(s) read exactly zero (an amplifier that lost its supply);
- `load_cell_saturated`: the channel reads its full range (`direction` + or -);
- `encoder_frozen`: the encoder stops counting (its count holds);
- `encoder_jump`: the encoder's count jumps by `counts` (a lost or spurious count burst);
- `vertical_torque_lost`: the vertical motor makes no torque, the drive reporting nothing
  (a broken coupling or a failed power stage that does not say so);
- `disk_jam`: a friction torque of `torque_nm` on the disk motor shaft (something caught);
- `vertical_jam`: a friction torque of `torque_nm` on the vertical motor shaft (a seized
  spindle nut, a blocked carrier guide);
- `disk_runaway`: the disk drive adds `torque_nm` to the torque it is commanded (a failed
  current loop's offset), its amplifier clipping the sum at its peak torque, the drive
  reporting nothing;
- `specimen_break`: the contact stiffness drops to `stiffness_factor` times its value;
- `io_timeout`: the rig stops answering (readings stale, the link reported lost);
- `drive_fault`: the drive reports a fault and makes no torque.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import Field

from tribo.controller.strict import StrictModel

MAX_RUN_TIME_S = 1e6
"""The latest `at_s` accepted (about 11.5 days of run time)."""

Channel = Literal["normal", "tangential", "both"]
Encoder = Literal["vertical", "disk_motor", "disk"]
"""The rig's three encoders: the vertical motor's, the disk motor's, the disk's own."""
Drive = Literal["vertical", "disk"]


class _Fault(StrictModel):
    at_s: float = Field(..., ge=0, le=MAX_RUN_TIME_S,
                        description="run time at which the fault begins, s")
    duration_s: float | None = Field(
        None, gt=0, le=MAX_RUN_TIME_S, description="how long it lasts, s (null: to the end "
        "of the run)")


class LoadCellStuck(_Fault):
    type: Literal["load_cell_stuck"]
    channel: Channel = Field("both", description="the load-cell channel(s) that stick")


class LoadCellDropout(_Fault):
    type: Literal["load_cell_dropout"]
    channel: Channel = Field("both", description="the load-cell channel(s) that read zero")


class LoadCellSaturated(_Fault):
    type: Literal["load_cell_saturated"]
    channel: Literal["normal", "tangential"] = Field(
        "normal", description="the load-cell channel that reads its full range")
    direction: Literal["positive", "negative"] = Field(
        "positive", description="the end of the range it reads")


class EncoderFrozen(_Fault):
    type: Literal["encoder_frozen"]
    encoder: Encoder = Field("vertical", description="the encoder that stops counting")


class EncoderJump(_Fault):
    type: Literal["encoder_jump"]
    encoder: Encoder = Field("vertical", description="the encoder whose count jumps")
    counts: int = Field(
        100_000, ge=-1_000_000_000, le=1_000_000_000, description="the jump, counts "
        "(chosen default: 1/20 of a revolution of the vertical motor's 2e6-count encoder)")


class VerticalTorqueLost(_Fault):
    type: Literal["vertical_torque_lost"]


class DiskJam(_Fault):
    type: Literal["disk_jam"]
    torque_nm: float = Field(
        50.0, gt=0, le=1e4, description="the friction torque at the disk motor shaft, N m "
        "(chosen default: beyond the reference disk motor's 30 N m peak, so it stops the disk)")


class VerticalJam(_Fault):
    type: Literal["vertical_jam"]
    torque_nm: float = Field(
        5.0, gt=0, le=1e4, description="the friction torque at the vertical motor shaft, N m "
        "(chosen default: beyond the reference vertical motor's 1.5 N m peak, so it blocks "
        "the carrier)")


class DiskRunaway(_Fault):
    type: Literal["disk_runaway"]
    torque_nm: float = Field(
        40.0, ge=-1e4, le=1e4, description="the torque the disk drive adds to its command, "
        "N m (the sum clipped at the drive's peak torque; chosen default: beyond the "
        "reference disk motor's 30 N m peak, so that its speed loop's full braking cannot "
        "hold it)")


class SpecimenBreak(_Fault):
    type: Literal["specimen_break"]
    stiffness_factor: float = Field(
        1e-3, gt=0, lt=1, description="the contact stiffness after the break, as a fraction "
        "of its value (chosen default: 1/1000, a specimen that crumbles)")


class IoTimeout(_Fault):
    type: Literal["io_timeout"]


class DriveFault(_Fault):
    type: Literal["drive_fault"]
    drive: Drive = Field("vertical", description="the drive that reports a fault")


Fault = Annotated[
    LoadCellStuck | LoadCellDropout | LoadCellSaturated | EncoderFrozen | EncoderJump
    | VerticalTorqueLost | DiskJam | VerticalJam | DiskRunaway | SpecimenBreak | IoTimeout
    | DriveFault,
    Field(discriminator="type"),
]
"""One fault of the list (its `type` says which)."""

FAULT_MODELS: dict[str, type[_Fault]] = {
    cls.model_fields["type"].annotation.__args__[0]: cls
    for cls in get_args(get_args(Fault)[0])}
"""Each fault type's model, by its `type` (the members of `Fault`)."""
FAULT_TYPES: tuple[str, ...] = tuple(FAULT_MODELS)

MAX_FAULTS = 64
"""The longest fault list a rig file may hold."""
