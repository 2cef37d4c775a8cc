"""What the controllers may see: encoder counts, speeds from their differences, load cell.

A real rig's controllers never know the true force or speed, only these readings, so the
controllers are fed only from here (design notes, "controllers see only what a real rig's
sensors give them").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.config import RigConfig
from controller.plant import SimulatedRig

TWO_PI = 2.0 * math.pi


class Encoder:
    """Incremental encoder: angle quantised to counts, speed as a position difference / T.

    The difference quotient is the paper's speed measurement, with its T/2 lag (Sec. 4.1).
    """

    __slots__ = ("_rad_per_count", "_period", "counts", "angle_rad", "speed_rad_s")

    def __init__(self, counts_per_rev: float, period_s: float) -> None:
        self._rad_per_count = TWO_PI / counts_per_rev
        self._period = period_s
        self.counts = 0
        self.angle_rad = 0.0
        self.speed_rad_s = 0.0

    def read(self, true_angle_rad: float) -> None:
        counts = math.floor(true_angle_rad / self._rad_per_count)
        self.speed_rad_s = (counts - self.counts) * self._rad_per_count / self._period
        self.counts = counts
        self.angle_rad = counts * self._rad_per_count


@dataclass(slots=True)
class Measurement:
    """One period's sensor readings (SI units); the only input of the control system."""

    normal_force_n: float = 0.0
    tangential_force_n: float = 0.0
    vertical_angle_rad: float = 0.0
    vertical_speed_rad_s: float = 0.0
    disk_motor_speed_rad_s: float = 0.0
    disk_angle_rad: float = 0.0
    disk_speed_rad_s: float = 0.0


class SensorSuite:
    """Reads the plant like the rig's encoders and tri-axial load cell would."""

    def __init__(self, rig: RigConfig, seed: int) -> None:
        period = rig.sampling.period_s
        self._vertical = Encoder(rig.vertical.encoder_counts_per_rev, period)
        self._disk_motor = Encoder(rig.disk.motor_encoder_counts_per_rev, period)
        self._disk = Encoder(rig.disk.disk_encoder_counts_per_rev, period)
        self._noise = rig.load_cell.noise_n
        self._belt = rig.disk.belt_ratio
        self._normal_range = rig.load_cell.normal_range_n
        self._tangential_range = rig.load_cell.tangential_range_n
        self._rng = np.random.default_rng(seed)
        self._noise_block: list[float] = []
        self._noise_at = 0
        self.reading = Measurement()

    def _normal_pair(self) -> tuple[float, float]:
        """Two standard normal draws; drawn 8192 at a time (numpy, seeded) for speed."""
        i = self._noise_at
        block = self._noise_block
        if i + 2 > len(block):
            block = self._noise_block = self._rng.standard_normal(8192).tolist()
            i = 0
        self._noise_at = i + 2
        return block[i], block[i + 1]

    def read(self, plant: SimulatedRig) -> Measurement:
        m = self.reading
        noise = self._noise
        n1, n2 = self._normal_pair()
        fn = plant.normal_force_n + noise * n1
        ft = plant.tangential_force_n + noise * n2
        rn = self._normal_range
        rt = self._tangential_range
        m.normal_force_n = rn if fn > rn else (-rn if fn < -rn else fn)
        m.tangential_force_n = rt if ft > rt else (-rt if ft < -rt else ft)
        ve = self._vertical
        ve.read(plant.vertical_angle_rad)
        m.vertical_angle_rad = ve.angle_rad
        m.vertical_speed_rad_s = ve.speed_rad_s
        dm = self._disk_motor
        dm.read(plant.disk_motor_angle_rad)
        m.disk_motor_speed_rad_s = dm.speed_rad_s
        de = self._disk
        de.read(plant.disk_motor_angle_rad / self._belt)
        m.disk_angle_rad = de.angle_rad
        m.disk_speed_rad_s = de.speed_rad_s
        return m
