"""Disk speed loop (paper Fig. 5): PI on the disk motor speed, symmetrical optimum (14)-(15),
with an optional first-order reference prefilter of 4 T_sigma against its step overshoot.
In torque mode (the drive identification's torque steps, eqs. 17-18) the loop is bypassed
and the motor torque is commanded directly.
"""

from __future__ import annotations

import math

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.pi import DiscretePI
from tribo.controller.rig_io import Measurement
from tribo.controller.tuning import Tuning


class DiskSpeedController:
    def __init__(self, rig: RigModel, ctrl: ControllerConfig, tuning: Tuning) -> None:
        period = rig.sampling.period_s
        self.pi = DiscretePI(tuning.k_rd, tuning.t_rd_s, period, rig.disk.peak_torque_nm)
        self.belt_ratio = rig.disk.belt_ratio
        t_sigma_d = rig.disk.torque_lag_s + period
        self._a = math.exp(-period / (4.0 * t_sigma_d)) if ctrl.disk_prefilter else 0.0
        self.speed_ref_rad_s = 0.0  # disk speed reference, as commanded by the sequencer
        self.filtered_ref_rad_s = 0.0
        self.torque_ref_nm: float | None = None  # set: torque mode, the loop bypassed
        self._disk_speed_rad_s = 0.0  # measured, kept in torque mode for the hand-over
        self.torque_nm = 0.0  # the torque commanded last (a torque-mode step takes it over)

    def set_speed_ref(self, speed_ref_rad_s: float) -> None:
        """Follow a disk speed reference (leaving torque mode without a jump: the prefilter
        starts from the measured speed, the PI's integral from the torque last commanded)."""
        if self.torque_ref_nm is not None:
            self.pi.preset(self.torque_ref_nm)
            self.filtered_ref_rad_s = self._disk_speed_rad_s
            self.torque_ref_nm = None
        self.speed_ref_rad_s = speed_ref_rad_s

    def set_torque_mode(self, torque_nm: float) -> None:
        """Command the disk motor torque directly (clipped to the peak torque); the speed
        reference reads NaN meanwhile."""
        lim = self.pi.limit
        self.torque_ref_nm = lim if torque_nm > lim else (-lim if torque_nm < -lim else torque_nm)
        self.speed_ref_rad_s = math.nan

    def update(self, m: Measurement) -> float:
        """Torque reference for the disk motor this period."""
        torque = self.torque_ref_nm
        if torque is not None:
            self._disk_speed_rad_s = m.disk_speed_rad_s
            self.torque_nm = torque
            return torque
        a = self._a
        r = a * self.filtered_ref_rad_s + (1.0 - a) * self.speed_ref_rad_s
        self.filtered_ref_rad_s = r
        self.torque_nm = self.pi.update(r * self.belt_ratio - m.disk_motor_speed_rad_s)
        return self.torque_nm
