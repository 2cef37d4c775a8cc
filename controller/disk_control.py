"""Disk speed loop (paper Fig. 5): PI on the disk motor speed, symmetrical optimum (14)-(15),
with an optional first-order reference prefilter of 4 T_sigma against its step overshoot.
"""

from __future__ import annotations

import math

from controller.config import ControllerConfig
from controller.model import RigModel
from controller.pi import DiscretePI
from controller.rig_io import Measurement
from controller.tuning import Tuning


class DiskSpeedController:
    def __init__(self, rig: RigModel, ctrl: ControllerConfig, tuning: Tuning) -> None:
        period = rig.sampling.period_s
        self.pi = DiscretePI(tuning.k_rd, tuning.t_rd_s, period, rig.disk.peak_torque_nm)
        self.belt_ratio = rig.disk.belt_ratio
        t_sigma_d = rig.disk.torque_lag_s + period
        self._a = math.exp(-period / (4.0 * t_sigma_d)) if ctrl.disk_prefilter else 0.0
        self.speed_ref_rad_s = 0.0  # disk speed reference, as commanded by the sequencer
        self.filtered_ref_rad_s = 0.0

    def update(self, m: Measurement) -> float:
        """Torque reference for the disk motor this period."""
        a = self._a
        r = a * self.filtered_ref_rad_s + (1.0 - a) * self.speed_ref_rad_s
        self.filtered_ref_rad_s = r
        return self.pi.update(r * self.belt_ratio - m.disk_motor_speed_rad_s)
