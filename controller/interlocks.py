"""The interlocks: the trip limits checked every period of a run, as the operator reads them,
and the trip one of them reports.

Each interlock judges the period's readings (and the torques commanded in the period
before) against a limit of the rig model (`interlocks` of the rig file, the load cell's
ranges, the motors' ratings) and, when it trips, says by which path the rig can still be
brought to its safe state: a failed sensor must not be used to get there (a load cell
that is stuck cannot say the specimen has lifted; an encoder that froze cannot steer its
drive), so the trip names what is no longer to be trusted and the safe stop does without
it, switching off a drive it can no longer steer. The rig I/O's own faults (a drive
fault, a lost link) trip `rig_io`: both drives off, since the rig may not answer at all.

This module is the catalogue (`INTERLOCKS`, what each judges by, `JUDGES`) and the `Trip`;
`controller.interlock_monitor.Monitor` checks them, inside the control process.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tribo.controller.axes import DISK, LOAD_CELL, VERTICAL, VERTICAL_ENCODER


@dataclass(frozen=True)
class Interlock:
    """One interlock as the operator reads it."""

    name: str
    title: str
    reading: str | None
    """The trace column whose value the limit judges, in the limit's unit (None: no single
    column does: a count of periods, a time, a band about a reference)."""
    unit: str
    detection: str
    """How soon it trips once the condition is there (periods or the condition's time)."""
    safe_path: str
    what_to_do: str
    untrusted: tuple[str, ...] = ()


INTERLOCKS: tuple[Interlock, ...] = (
    Interlock("load_cell_saturated", "load cell saturated", "normal_force_n", "N",
              "1 period", "lift by the carrier position (not by the force), stop the disk",
              "check the load cell and its amplifier before the reset; the reset needs the "
              "cell to read under the contact threshold", (LOAD_CELL,)),
    Interlock("load_cell_frozen", "load cell stuck or dropped out", None,
              "periods", "interlocks.load_cell_frozen_periods",
              "lift by the carrier position (not by the force), stop the disk",
              "check the load cell's cable and amplifier: its reading stopped changing",
              (LOAD_CELL,)),
    Interlock("normal_force", "normal force", "normal_force_n", "N", "1 period",
              "lift the specimen, stop the disk",
              "look for what overloaded the specimen (touchdown speed, force steps, the "
              "recipe's max_normal_force_n)"),
    Interlock("tangential_force", "tangential force", "tangential_force_n", "N", "1 period",
              "lift the specimen, stop the disk",
              "look for seizure of the friction pair; lower the load or the speed"),
    Interlock("encoder_jump", "encoder jump", None, "rpm per period", "1 period",
              "vertical: pull the specimen up by force, then its drive off; disk: its drive "
              "off; the other axis to rest",
              "check the encoder's cable and shield for interference"),
    Interlock("vertical_overspeed", "vertical overspeed", "vertical_speed_rpm", "rpm",
              "1 period", "switch off the vertical drive, stop the disk",
              "check the vertical drive's tuning and the encoder", (VERTICAL,)),
    Interlock("disk_overspeed", "disk overspeed", "disk_speed_rpm", "rpm", "1 period",
              "switch off the disk drive, lift the specimen",
              "check the disk drive's tuning and the encoders", (DISK,)),
    Interlock("encoder_frozen", "encoder frozen or axis not moving", None, "rpm",
              "1 period from a speed the drive cannot brake in one, or (vertical) once the "
              "force rose by interlocks.encoder_frozen_force_pct of the range without a "
              "count; interlocks.encoder_frozen_periods under torque (vertical) or of the "
              "two disk encoders disagreeing",
              "vertical: pull the specimen up by force, then its drive off; disk: its drive "
              "off; the other axis to rest",
              "check the encoder and its cable, the motor's torque (coupling, power stage) "
              "and the spindle: a blocked axis or a lost torque looks the same"),
    Interlock("carrier_travel", "carrier travel", "carrier_position_mm", "mm", "1 period",
              "lift the specimen (back inside the limits), stop the disk",
              "check the specimen's length and the soft travel limits of the rig"),
    Interlock("disk_following_error", "disk speed following error", None, "% of the reference",
              "interlocks.following_error_s", "switch off the disk drive, lift the specimen",
              "look for a jam of the disk or a failing disk drive (judged by the motor's "
              "encoder, which the speed loop follows: a slipping or broken belt shows as the "
              "disk not turning, disk_standstill, or its encoders disagreeing, "
              "encoder_frozen)", (DISK,)),
    Interlock("vertical_following_error", "vertical speed following error",
              None, "% of the reference", "interlocks.following_error_s",
              "switch off the vertical drive, stop the disk",
              "look for a lost vertical drive torque (coupling, power stage) or a blocked "
              "spindle", (VERTICAL,)),
    Interlock("disk_stall", "disk motor stalled at its torque limit", None, "N m",
              "interlocks.stall_s", "switch off the disk drive, lift the specimen",
              "free the disk: something jams it (debris, a seized bearing, the specimen "
              "holder), or its drive does not make the torque commanded", (DISK,)),
    Interlock("vertical_stall", "vertical motor stalled at its torque limit", None, "N m",
              "interlocks.stall_s", "switch off the vertical drive, stop the disk",
              "look for a blocked spindle or carrier guide, or a vertical drive that does not "
              "make the torque commanded", (VERTICAL,)),
    Interlock("disk_standstill", "disk not turning", None, "s",
              "interlocks.standstill_s", "switch off the disk drive, lift the specimen",
              "look for a jam of the disk, a slipping or broken belt (judged by the disk's "
              "own encoder: a motor that turns on a broken belt does not count), or a disk "
              "drive that does not answer its commands", (DISK,)),
    Interlock("vertical_standstill", "vertical motor not moving", None, "s",
              "interlocks.standstill_s", "switch off the vertical drive, stop the disk",
              "look for a blocked spindle, a broken coupling or a vertical drive that does "
              "not answer its commands", (VERTICAL,)),
    Interlock("contact_lost", "contact lost in force control", None, "s",
              "interlocks.contact_lost_s", "lift the specimen, stop the disk",
              "inspect the specimen: it may have broken or worn through"),
    Interlock("rig_io", "rig I/O fault", None, "", "1 period",
              "switch off both drives (the rig may no longer answer)",
              "check the drives' fault displays and the link to the rig", (VERTICAL, DISK)),
)
BY_NAME: dict[str, Interlock] = {i.name: i for i in INTERLOCKS}

JUDGES: dict[str, frozenset[str]] = {
    **dict.fromkeys(("load_cell_saturated", "load_cell_frozen", "normal_force",
                     "tangential_force", "contact_lost"), frozenset({LOAD_CELL})),
    **dict.fromkeys(("vertical_overspeed", "carrier_travel", "vertical_following_error",
                     "vertical_stall", "vertical_standstill"),
                    frozenset({VERTICAL, VERTICAL_ENCODER})),
    **dict.fromkeys(("disk_overspeed", "disk_following_error", "disk_stall",
                     "disk_standstill"), frozenset({DISK})),
}
"""What each interlock judges by (the encoders' own trips: the axis they name): once that
is untrusted, what it reads trips nothing."""


@dataclass
class Trip:
    """An interlock that tripped: its name, what it measured, what is no longer trusted."""

    name: str
    message: str
    values: dict[str, float | str]
    untrusted: frozenset[str] = field(default_factory=frozenset)

    @property
    def reason(self) -> str:
        """The run's reason."""
        return f"interlock {self.name}: {self.message}"

    @classmethod
    def of(cls, name: str, message: str, untrusted: tuple[str, ...] = (),
           **values: float | str) -> Trip:
        """A trip of interlock `name`; what it leaves untrusted, unless said, is what its
        entry in the catalogue says."""
        return cls(name, message, values, frozenset(untrusted or BY_NAME[name].untrusted))

    def as_dict(self) -> dict:
        spec = BY_NAME[self.name]
        return {"name": self.name, "title": spec.title, "message": self.message,
                "values": self.values, "untrusted": sorted(self.untrusted),
                "safe_path": spec.safe_path, "what_to_do": spec.what_to_do}


def rig_io_trip(faults: tuple[str, ...]) -> Trip:
    """The trip of the rig I/O's own faults."""
    return Trip.of("rig_io", "; ".join(faults), faults="; ".join(faults))
