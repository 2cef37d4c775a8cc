"""Normal-force cascade (paper Fig. 5): P force controller over a PI speed controller,
with the relay Coulomb-friction compensator (13) and the disk-unevenness feedforward (1).

Two modes, as the touchdown strategy needs (Fig. 8): `speed` follows a vertical speed
reference with the force feedback disconnected; `force` closes the force loop. A third,
`torque`, bypasses both loops and commands the motor torque directly: the drive
identification's torque steps (eqs. 17-18) need the drive alone, without a controller.
"""

from __future__ import annotations

import math

from tribo.controller.config import ControllerConfig
from tribo.controller.feedforward import DiskFeedforward
from tribo.controller.model import RigModel
from tribo.controller.pi import DiscretePI
from tribo.controller.rig_io import Measurement
from tribo.controller.tuning import Tuning
from tribo.controller.units import RPM_TO_RAD_S


class VerticalController:
    def __init__(self, rig: RigModel, ctrl: ControllerConfig, tuning: Tuning) -> None:
        period = rig.sampling.period_s
        self.pi = DiscretePI(tuning.k_rv, tuning.t_rv_s, period, rig.vertical.peak_torque_nm)
        self.k_rf = tuning.k_rf
        self.max_speed_rad_s = rig.vertical.rated_speed_rpm * RPM_TO_RAD_S
        self.compensate = ctrl.friction_compensation
        self._a_f = math.exp(-period / ctrl.friction_lag_s)
        self._b_f = 1.0 - self._a_f
        m_hat = ctrl.coulomb_estimate_nm
        self._m_hat = rig.vertical.coulomb_torque_nm if m_hat is None else m_hat  # the model's
        self.feedforward: DiskFeedforward | None = None
        self.mode = "speed"
        self.speed_ref_rad_s = 0.0
        self.force_ref_n = 0.0
        self.torque_ref_nm = 0.0
        self.friction_torque_nm = 0.0
        self.applied_speed_ref_rad_s = 0.0

    def _leave_torque_mode(self) -> None:
        """Hand the torque back to the speed PI without a jump (its integral takes the
        torque last commanded; the compensator starts from zero)."""
        if self.mode == "torque":
            self.pi.preset(self.torque_ref_nm)
            self.friction_torque_nm = 0.0

    def set_speed_mode(self, speed_ref_rad_s: float) -> None:
        self._leave_torque_mode()
        self.mode = "speed"
        self.speed_ref_rad_s = speed_ref_rad_s

    def set_force_mode(self, force_ref_n: float) -> None:
        self._leave_torque_mode()
        self.mode = "force"
        self.force_ref_n = force_ref_n

    def set_torque_mode(self, torque_nm: float) -> None:
        """Command the motor torque directly (clipped to the peak torque): no speed or
        force loop, no compensator; the applied speed reference reads NaN meanwhile."""
        self.mode = "torque"
        lim = self.pi.limit
        self.torque_ref_nm = lim if torque_nm > lim else (-lim if torque_nm < -lim else torque_nm)

    def update(self, m: Measurement) -> float:
        """Torque reference for this period."""
        if self.mode == "torque":
            self.applied_speed_ref_rad_s = math.nan
            return self.torque_ref_nm
        y = self.friction_torque_nm * self._a_f
        if self.mode == "force":
            error = self.force_ref_n - m.normal_force_n
            w_ref = self.k_rf * error
            ff = self.feedforward
            if ff is not None:
                w_ref += ff.speed_ref_rad_s(m.disk_angle_rad, m.disk_speed_rad_s)
            if self.compensate and error != 0.0:
                y += self._b_f * math.copysign(self._m_hat, error)
        else:
            w_ref = self.speed_ref_rad_s
        lim = self.max_speed_rad_s
        w_ref = lim if w_ref > lim else (-lim if w_ref < -lim else w_ref)
        self.friction_torque_nm = y
        self.applied_speed_ref_rad_s = w_ref
        return self.pi.update(w_ref - m.vertical_speed_rad_s, y)
