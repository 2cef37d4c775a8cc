"""What the controllers may see: encoder counts, speeds from their differences, load cell.

A real rig's controllers never know the true force or speed, only these readings, so the
controllers are fed only from here (design notes, "controllers see only what a real rig's
sensors give them"). The period's reading is one compiled call (numba), like the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controller.config import RigConfig
from controller.plant import D_ANGLE, NORMAL, TANGENTIAL, V_ANGLE, SimulatedRig
from controller.units import TWO_PI

NOISE_BLOCK = 2048  # standard normal draws made at a time (numpy, seeded)


@njit(cache=True)
def read_encoder(
    true_angle_rad: float, rad_per_count: float, previous_counts: float, period_s: float
) -> tuple[float, float, float]:
    """(counts, quantised angle, speed): the speed is the count difference over T, the
    paper's speed measurement with its T/2 lag (Sec. 4.1)."""
    counts = math.floor(true_angle_rad / rad_per_count)
    return counts, counts * rad_per_count, (counts - previous_counts) * rad_per_count / period_s


@njit(cache=True)
def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


@njit(cache=True)
def measure(state, cfg, counts, noise, at, out):
    """Fill `out` with the readings of the plant `state`; `counts` keeps the encoders'."""
    out[0] = _clip(state[NORMAL] + cfg[4] * noise[at], cfg[5])
    out[1] = _clip(state[TANGENTIAL] + cfg[4] * noise[at + 1], cfg[6])
    angles = (state[V_ANGLE], state[D_ANGLE], state[D_ANGLE] / cfg[7])
    for i in range(3):
        c, angle, speed = read_encoder(angles[i], cfg[i], counts[i], cfg[3])
        counts[i] = c
        out[2 + 2 * i] = angle
        out[3 + 2 * i] = speed


class Encoder:
    """Incremental encoder: angle quantised to counts, speed as a position difference / T."""

    __slots__ = ("_rad_per_count", "_period", "counts", "angle_rad", "speed_rad_s")

    def __init__(self, counts_per_rev: float, period_s: float) -> None:
        self._rad_per_count = TWO_PI / counts_per_rev
        self._period = period_s
        self.counts = 0
        self.angle_rad = 0.0
        self.speed_rad_s = 0.0

    def read(self, true_angle_rad: float) -> None:
        counts, self.angle_rad, self.speed_rad_s = read_encoder(
            true_angle_rad, self._rad_per_count, float(self.counts), self._period
        )
        self.counts = int(counts)


@dataclass(slots=True)
class Measurement:
    """One period's sensor readings (SI units); the only input of the control system."""

    normal_force_n: float = 0.0
    tangential_force_n: float = 0.0
    vertical_angle_rad: float = 0.0
    vertical_speed_rad_s: float = 0.0
    disk_motor_angle_rad: float = 0.0
    disk_motor_speed_rad_s: float = 0.0
    disk_angle_rad: float = 0.0
    disk_speed_rad_s: float = 0.0


class SensorSuite:
    """Reads the plant like the rig's encoders and tri-axial load cell would."""

    def __init__(self, rig: RigConfig, seed: int) -> None:
        lc = rig.load_cell
        self._cfg = np.array([
            TWO_PI / rig.vertical.encoder_counts_per_rev,
            TWO_PI / rig.disk.motor_encoder_counts_per_rev,
            TWO_PI / rig.disk.disk_encoder_counts_per_rev,
            rig.sampling.period_s, lc.noise_n, lc.normal_range_n, lc.tangential_range_n,
            rig.disk.belt_ratio,
        ])
        self._counts = np.zeros(3)
        self._out = np.zeros(8)
        self._rng = np.random.default_rng(seed)
        self._noise = self._rng.standard_normal(NOISE_BLOCK)
        self._at = 0
        self.reading = Measurement()

    def read(self, plant: SimulatedRig) -> Measurement:
        if self._at + 2 > NOISE_BLOCK:
            self._noise = self._rng.standard_normal(NOISE_BLOCK)
            self._at = 0
        measure(plant.state, self._cfg, self._counts, self._noise, self._at, self._out)
        self._at += 2
        m = self.reading
        (m.normal_force_n, m.tangential_force_n, m.vertical_angle_rad, m.vertical_speed_rad_s,
         m.disk_motor_angle_rad, m.disk_motor_speed_rad_s, m.disk_angle_rad,
         m.disk_speed_rad_s) = self._out.tolist()
        return m
