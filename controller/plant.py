"""The simulated tribometer: vertical spindle axis, disk drive, contact, friction pair.

Vertical axis (paper Sec. 2, eq. 5): motor angle alpha_v drives the carrier down by
x = alpha_v / i_v through the spindle. While the specimen touches the disk the normal
force is F_v = c*delta + d*d(delta)/dt with delta the penetration below the disk surface
and c the spindle stiffness, in series with the leaf springs when they are fitted. The
carrier is massless next to the reflected motor inertia (i_v^2 J_v ~ 7900 kg), so the
series springs act as one; the light damping d is set by a damping ratio of the vertical
mode. Contact is unilateral: no force is ever pulled, and the specimen can lift off.

Disk (paper Sec. 2.1): the motor turns the disk through a belt of ratio i_bd; the pad's
friction F_t = mu(v) F_v at the wear-track radius loads it, and sticks like Coulomb
friction when the disk is at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.config import RigConfig
from controller.drive import ServoDrive
from controller.stribeck import stribeck_mu
from controller.surface import DiskSurface


@dataclass(frozen=True)
class PlantTruth:
    """The simulation's hidden state, for tests and the 3D view; never for controllers."""

    normal_force_n: float
    tangential_force_n: float
    carrier_travel_m: float
    vertical_speed_rad_s: float
    disk_angle_rad: float
    disk_speed_rad_s: float
    in_contact: bool


class SimulatedRig:
    """Advances the physics by one controller period under constant torque references."""

    def __init__(self, rig: RigConfig) -> None:
        self.config = rig
        period = rig.sampling.period_s
        n = rig.sampling.integration_substeps
        self._substeps = n
        h = period / n
        self._h = h
        v, d = rig.vertical, rig.disk
        self.vertical = ServoDrive(
            v.inertia_kgm2, v.torque_lag_s, v.peak_torque_nm, v.coulomb_torque_nm,
            v.viscous_nm_s_per_rad, h,
        )
        # The disk drive is rigid and slow next to the contact: one step per period, loaded
        # by the pad friction from the period's mean normal force.
        self.disk = ServoDrive(
            d.inertia_kgm2, d.torque_lag_s, d.peak_torque_nm, d.coulomb_torque_nm,
            d.viscous_nm_s_per_rad, period,
        )
        self.surface = DiskSurface(d.profile_um)
        self._i_v = rig.spindle_ratio_rad_per_m
        self._gap_m = v.initial_gap_mm * 1e-3
        self._c = rig.effective_stiffness_n_per_m
        zeta = rig.suspension.damping_ratio if rig.suspension.fitted else v.contact_damping_ratio
        reflected_mass = self._i_v**2 * v.inertia_kgm2
        self._damping = 2.0 * zeta * math.sqrt(self._c * reflected_mass)
        self._belt = d.belt_ratio
        self._radius = d.track_radius_m
        fp = rig.friction_pair
        self._mu_args = (
            fp.mu_static, fp.mu_coulomb, fp.stribeck_speed_m_s, fp.exponent, fp.mu_viscous_s_per_m
        )
        self._mu_static_total = fp.mu_static  # mu at zero sliding speed (viscous term is zero)
        self.normal_force_n = 0.0
        self.tangential_force_n = 0.0
        self.in_contact = False

    def advance(self, vertical_torque_ref_nm: float, disk_torque_ref_nm: float) -> None:
        """One controller period T: the torque references are held (zero-order hold)."""
        vd = self.vertical
        dd = self.disk
        vd.command(vertical_torque_ref_nm)
        dd.command(disk_torque_ref_nm)
        belt = self._belt
        h = self._h
        i_v = self._i_v
        c = self._c
        damping = self._damping
        gap = self._gap_m
        lookup = self.surface.lookup
        disk_speed = dd.speed / belt
        disk_angle = dd.angle / belt
        force = 0.0
        force_sum = 0.0
        for _ in range(self._substeps):
            disk_angle += disk_speed * h
            z, dz = lookup(disk_angle)
            penetration = vd.angle / i_v - gap + z
            if penetration > 0.0:
                force = c * penetration + damping * (vd.speed / i_v + dz * disk_speed)
                if force < 0.0:
                    force = 0.0
            else:
                force = 0.0
            force_sum += force
            vd.advance(force / i_v)
        mean_force = force_sum / self._substeps
        lever = self._radius / belt
        if disk_speed == 0.0:
            mu = self._mu_static_total
        else:
            mu = stribeck_mu(disk_speed * self._radius, *self._mu_args)
        dd.advance(0.0, mu * mean_force * lever)
        disk_speed = dd.speed / belt
        self.in_contact = force > 0.0
        self.normal_force_n = force
        if disk_speed != 0.0:
            mu = stribeck_mu(disk_speed * self._radius, *self._mu_args)
            self.tangential_force_n = math.copysign(mu * force, disk_speed)
        else:
            # At rest the pad holds its share of the stuck torque (split with the drive's own
            # friction in proportion to their limits).
            pad = self._mu_static_total * mean_force * lever
            total = pad + dd.coulomb
            share = dd.stuck_torque * pad / total if total > 0.0 else 0.0
            self.tangential_force_n = share / lever

    def truth(self) -> PlantTruth:
        return PlantTruth(
            normal_force_n=self.normal_force_n,
            tangential_force_n=self.tangential_force_n,
            carrier_travel_m=self.vertical.angle / self._i_v,
            vertical_speed_rad_s=self.vertical.speed,
            disk_angle_rad=self.disk.angle / self._belt,
            disk_speed_rad_s=self.disk.speed / self._belt,
            in_contact=self.in_contact,
        )
