"""The rig I/O seam: everything the control system knows of a rig, and all it can do to it.

Once a period the engine reads the rig (`RigIO.read`: the load cell's two channels and the
three encoders, as SI values) and writes it (`RigIO.write`: the two torque commands, held
for the period). Besides, the drives can be enabled and disabled, and report faults. The
controllers, the steps, the tuning and the sequencer see the rig only through this; what
is behind it may be the simulation (`controller.sim`), a bridge to real hardware over the
network, or anything else that keeps the contract below.

Encoders report counts; `angle_and_speed` turns a count into the angle and the speed
(the count difference over a period, the paper's speed measurement with its T/2 lag), the
one definition every backend uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from numba import njit

DEFAULT_MAX_MISSED_PERIODS = 25
"""Replies missed in a row before a link counts as lost: 50 ms at 2 ms."""


@dataclass(slots=True)
class Measurement:
    """One period's sensor readings (SI units, temperatures in degC); the only input of the
    control system."""

    normal_force_n: float = 0.0
    tangential_force_n: float = 0.0
    vertical_angle_rad: float = 0.0
    vertical_speed_rad_s: float = 0.0
    disk_motor_angle_rad: float = 0.0
    disk_motor_speed_rad_s: float = 0.0
    disk_angle_rad: float = 0.0
    disk_speed_rad_s: float = 0.0
    # thermocouples, degC (nan: the rig has none)
    specimen_temp_c: float = math.nan
    disk_temp_c: float = math.nan
    load_cell_temp_c: float = math.nan


@njit(cache=True)
def angle_and_speed(counts: float, previous_counts: float, rad_per_count: float,
                    period_s: float) -> tuple[float, float]:
    """An encoder's angle from its count, and its speed from the count's difference over
    one period."""
    return counts * rad_per_count, (counts - previous_counts) * rad_per_count / period_s


@runtime_checkable
class RigIO(Protocol):
    """A rig as the control system drives it.

    - `read()` returns the readings for the period that begins, set anew on every call: a
      new object, or the same one refilled (the engine corrects it in place for the load
      cell's zero offsets, so a value must not survive from one call to the next);
    - `write(vertical, disk)` commands the two motors' torques, N m, held until the next
      write; on a simulated rig it is what advances the plant by one period;
    - `enable()` / `disable(vertical, disk)` switch the drives' power stages (a disabled
      drive produces no torque whatever it is told); `enabled` says both drives are on;
    - `faults()` lists what the drives report wrong now (empty: nothing);
    - `answering` says whether the last `read()` brought new readings (False: the rig did
      not answer this period and the readings repeat older ones; nothing is to be judged
      on them, and a rig that stays silent reports it in `faults()`).
    """

    @property
    def period_s(self) -> float: ...

    @property
    def enabled(self) -> bool:
        """Both drives on."""
        ...

    def read(self) -> Measurement: ...

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None: ...

    def enable(self) -> None: ...

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        """Switch off the named drives' power stages; `enable()` switches both on."""
        ...

    def faults(self) -> tuple[str, ...]: ...

    @property
    def answering(self) -> bool: ...
