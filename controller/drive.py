"""One servo drive: torque loop lag, torque limit, inertia, friction with a stick region.

Both axes of the rig are this drive with different parameters and loads. Plain floats, no
numpy: the plant is advanced several times per 2 ms period and numpy scalars cost ~8x.
"""

from __future__ import annotations

import math


class ServoDrive:
    """Rigid drive advanced by semi-implicit Euler with an exact torque-lag update.

    The torque loop is a first-order lag; over a sub-step with a constant reference the lag
    is integrated exactly, and its mean torque over the sub-step drives the inertia. Coulomb
    friction is a true stick-slip model: at rest the drive stays stuck while the net torque
    is within the friction limit, and a speed that would cross zero in a sub-step stops at
    zero instead of chattering through it.
    """

    __slots__ = (
        "inertia", "peak_torque", "coulomb", "viscous", "torque", "torque_ref",
        "speed", "angle", "_decay", "_mean_factor", "_h", "stuck_torque",
    )

    def __init__(
        self,
        inertia_kgm2: float,
        torque_lag_s: float,
        peak_torque_nm: float,
        coulomb_torque_nm: float,
        viscous_nm_s_per_rad: float,
        substep_s: float,
    ) -> None:
        self.inertia = inertia_kgm2
        self.peak_torque = peak_torque_nm
        self.coulomb = coulomb_torque_nm
        self.viscous = viscous_nm_s_per_rad
        self._h = substep_s
        self._decay = math.exp(-substep_s / torque_lag_s)
        self._mean_factor = torque_lag_s / substep_s * (1.0 - self._decay)
        self.torque = 0.0
        self.torque_ref = 0.0
        self.speed = 0.0
        self.angle = 0.0
        self.stuck_torque = 0.0  # net torque held by static friction while stuck

    def command(self, torque_ref_nm: float) -> None:
        """Torque reference; the drive's own limit clips it as a real amplifier does."""
        p = self.peak_torque
        self.torque_ref = p if torque_ref_nm > p else (-p if torque_ref_nm < -p else torque_ref_nm)

    def advance(self, load_torque_nm: float, extra_coulomb_nm: float = 0.0) -> None:
        """One sub-step. `extra_coulomb_nm` adds a friction that can also stick (the pad)."""
        h = self._h
        ref = self.torque_ref
        m0 = self.torque
        mean_torque = ref + (m0 - ref) * self._mean_factor
        self.torque = ref + (m0 - ref) * self._decay
        w = self.speed
        drive = mean_torque - load_torque_nm - self.viscous * w
        fc = self.coulomb + extra_coulomb_nm
        if w == 0.0:
            if -fc <= drive <= fc:
                self.stuck_torque = drive
                return
            self.stuck_torque = 0.0
            w_new = h * (drive - math.copysign(fc, drive)) / self.inertia
        else:
            w_new = w + h * (drive - math.copysign(fc, w)) / self.inertia
            if w_new * w < 0.0:
                w_new = 0.0
                self.stuck_torque = drive
            else:
                self.stuck_torque = 0.0
        self.speed = w_new
        self.angle += w_new * h
