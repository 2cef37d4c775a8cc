"""The simulated rig's sensors: encoders that count, a load cell with noise and ranges,
thermocouples with their lag and noise.

A real rig's controllers never know the true force or speed, only these readings. Each
period is one compiled call (numba): the plant's advance, then the readings of the next
period, which the controllers see only when that period begins (`SimulatedRigIO`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tribo.controller.rig_io import Measurement, angle_and_speed
from tribo.controller.sim.plant import (
    D_ANGLE,
    NORMAL,
    STATE_SIZE,
    T_DISK,
    T_LOAD_CELL,
    T_SPECIMEN,
    TANGENTIAL,
    V_ANGLE,
    SimulatedRig,
    advance_buffer,
)
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.units import TWO_PI

NOISE_BLOCK = 2048  # the load cell's standard normal draws made at a time (numpy, seeded)
TEMP_NOISE_BLOCK = NOISE_BLOCK * 3 // 2  # the thermocouples', 3 per reading to its 2
# the suite's buffer: configuration, the encoders' last counts, the load cell's noise
# block, the thermocouples' lagged readings (rises above ambient, K) and their noise block
(V_STEP, M_STEP, D_STEP, PERIOD_S, NOISE_N, NORMAL_RANGE, TANGENTIAL_RANGE, BELT,
 NORMAL_OFFSET, TANGENTIAL_OFFSET, AMBIENT_C, TC_DECAY, TC_NOISE_C, DRIFT_N_PER_K) = range(14)
_COUNTS = 14
_NOISE = _COUNTS + 3
_LAG = _NOISE + NOISE_BLOCK
_TEMP_NOISE = _LAG + 3
BUFFER_SIZE = _TEMP_NOISE + TEMP_NOISE_BLOCK


@njit(cache=True)
def read_encoder(
    true_angle_rad: float, rad_per_count: float, previous_counts: float, period_s: float
) -> tuple[float, float, float]:
    """(counts, quantised angle, speed): an incremental encoder's count of the true angle,
    read as every backend reads a count (`angle_and_speed`)."""
    counts = math.floor(true_angle_rad / rad_per_count)
    angle, speed = angle_and_speed(counts, previous_counts, rad_per_count, period_s)
    return counts, angle, speed


@njit(cache=True)
def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


@njit(cache=True)
def _thermocouple(lag: np.ndarray, i: int, rise_k: float, cfg: np.ndarray,
                  noise: float) -> float:
    """A thermocouple's reading, degC: its first-order lag behind the body's rise, one
    period on, plus its noise."""
    lag[i] = lag[i] * cfg[TC_DECAY] + rise_k * (1.0 - cfg[TC_DECAY])
    return cfg[AMBIENT_C] + lag[i] + cfg[TC_NOISE_C] * noise


@njit(cache=True)
def measure(state: np.ndarray, cfg: np.ndarray, counts: np.ndarray, noise: np.ndarray,
            lag: np.ndarray, temp_noise: np.ndarray, at: int) -> tuple[float, ...]:
    """The readings of the plant `state`, in `Measurement`'s field order; `counts` keeps
    the encoders' counts for the next speed difference, `lag` the thermocouples' state."""
    drift = cfg[DRIFT_N_PER_K] * state[T_LOAD_CELL]  # the cell's zero moves with its heat
    normal = _clip(state[NORMAL] + cfg[NORMAL_OFFSET] + drift + cfg[NOISE_N] * noise[at],
                   cfg[NORMAL_RANGE])
    tangential = _clip(state[TANGENTIAL] + cfg[TANGENTIAL_OFFSET] + cfg[NOISE_N] * noise[at + 1],
                       cfg[TANGENTIAL_RANGE])
    period = cfg[PERIOD_S]
    c0, v_angle, v_speed = read_encoder(state[V_ANGLE], cfg[V_STEP], counts[0], period)
    c1, m_angle, m_speed = read_encoder(state[D_ANGLE], cfg[M_STEP], counts[1], period)
    c2, d_angle, d_speed = read_encoder(state[D_ANGLE] / cfg[BELT], cfg[D_STEP], counts[2],
                                        period)
    counts[0] = c0
    counts[1] = c1
    counts[2] = c2
    t = (at // 2) * 3
    specimen = _thermocouple(lag, 0, state[T_SPECIMEN], cfg, temp_noise[t])
    disk = _thermocouple(lag, 1, state[T_DISK], cfg, temp_noise[t + 1])
    load_cell = _thermocouple(lag, 2, state[T_LOAD_CELL], cfg, temp_noise[t + 2])
    return (normal, tangential, v_angle, v_speed, m_angle, m_speed, d_angle, d_speed,
            specimen, disk, load_cell)


@njit(cache=True)
def measure_buffer(plant_buf: np.ndarray, sensor_buf: np.ndarray, at: int) -> tuple[float, ...]:
    """`measure` on a plant buffer and a sensor buffer (`SensorSuite.buffer`)."""
    return measure(plant_buf[:STATE_SIZE], sensor_buf[:_COUNTS], sensor_buf[_COUNTS:_NOISE],
                   sensor_buf[_NOISE:_LAG], sensor_buf[_LAG:_TEMP_NOISE],
                   sensor_buf[_TEMP_NOISE:], at)


@njit(cache=True)
def advance_and_measure(plant_buf: np.ndarray, sensor_buf: np.ndarray, v_ref: float,
                        d_ref: float, at: int) -> tuple[float, ...]:
    """The plant's period under the torque references, then its readings: one call, where
    two cost twice numba's dispatch (a large part of a 5 us period)."""
    advance_buffer(plant_buf, v_ref, d_ref)
    return measure_buffer(plant_buf, sensor_buf, at)


class SensorSuite:
    """Reads the plant like the rig's encoders and tri-axial load cell would."""

    def __init__(self, rig: RigConfig, seed: int) -> None:
        lc, th = rig.load_cell, rig.thermal
        self.buffer = np.zeros(BUFFER_SIZE)
        self._cfg = self.buffer[:_COUNTS]
        period = rig.sampling.period_s
        self._cfg[:] = (
            TWO_PI / rig.vertical.encoder_counts_per_rev,
            TWO_PI / rig.disk.motor_encoder_counts_per_rev,
            TWO_PI / rig.disk.disk_encoder_counts_per_rev,
            period, lc.noise_n, lc.normal_range_n, lc.tangential_range_n,
            rig.disk.belt_ratio, lc.normal_offset_n, lc.tangential_offset_n,
            th.ambient_temp_c,
            math.exp(-period / th.thermocouple_lag_s) if th.thermocouple_lag_s > 0 else 0.0,
            th.thermocouple_noise_c, th.normal_drift_n_per_k,
        )
        self._noise = self.buffer[_NOISE:_LAG]
        self._temp_noise = self.buffer[_TEMP_NOISE:]
        self._rng = np.random.default_rng(seed)
        # the thermocouples' own stream: the load cell's noise stays what it was without them
        self._temp_rng = np.random.default_rng([seed, 1])
        self._rng.standard_normal(out=self._noise)
        self._temp_rng.standard_normal(out=self._temp_noise)
        self._at = 0
        self.reading = Measurement()

    def _draws(self) -> int:
        """Where this reading's two noise draws are; a new block once this one is used."""
        at = self._at
        if at + 2 > NOISE_BLOCK:
            self._rng.standard_normal(out=self._noise)
            self._temp_rng.standard_normal(out=self._temp_noise)
            at = 0
        self._at = at + 2
        return at

    def read(self, plant: SimulatedRig) -> Measurement:
        """Read the plant as it is now; the readings become `reading`."""
        return self.publish(self.sample(plant))

    def sample(self, plant: SimulatedRig) -> tuple[float, ...]:
        """Read the plant as it is now, without publishing the readings."""
        return measure_buffer(plant.buffer, self.buffer, self._draws())

    def advance_and_sample(self, plant: SimulatedRig, vertical_torque_ref_nm: float,
                           disk_torque_ref_nm: float) -> tuple[float, ...]:
        """`plant.advance(...)`, then the readings after it (not yet `publish`ed)."""
        return advance_and_measure(plant.buffer, self.buffer, vertical_torque_ref_nm,
                                   disk_torque_ref_nm, self._draws())

    @property
    def counts(self) -> tuple[int, int, int]:
        """The encoders' counts of the last reading (vertical motor, disk motor, disk): what
        a bridge to hardware sends over the network instead of angles."""
        c = self.buffer[_COUNTS:_NOISE]
        return int(c[0]), int(c[1]), int(c[2])

    def publish(self, readings: tuple[float, ...]) -> Measurement:
        """Make readings (`advance_and_sample`) the current `reading`, in place."""
        m = self.reading
        (m.normal_force_n, m.tangential_force_n, m.vertical_angle_rad, m.vertical_speed_rad_s,
         m.disk_motor_angle_rad, m.disk_motor_speed_rad_s, m.disk_angle_rad,
         m.disk_speed_rad_s, m.specimen_temp_c, m.disk_temp_c, m.load_cell_temp_c) = readings
        return m
