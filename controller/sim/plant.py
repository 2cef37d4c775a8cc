"""The simulated tribometer: vertical spindle axis, disk drive, contact, friction pair.

Vertical axis (paper Sec. 2, eq. 5): motor angle alpha_v drives the carrier down by
x = alpha_v / i_v through the spindle. While the specimen touches the disk the normal
force is F_v = c*delta + d*d(delta)/dt with delta the penetration below the disk surface
and c the spindle stiffness, in series with the leaf springs when they are fitted. The
carrier is massless next to the reflected motor inertia (i_v^2 J_v ~ 7900 kg), so the
series springs act as one; the light damping d is set by a damping ratio of the vertical
mode. Contact is unilateral: no force is ever pulled, and the specimen can lift off.

The carrier's travel ends at hard stops a margin beyond the soft travel limits
(`interlocks.travel_min_mm`, `travel_max_mm`, `vertical.end_stop_margin_mm`): an inelastic
stop, so a carrier that runs away (a specimen that broke, a lost encoder) is held there,
not sent on without end.

Disk (paper Sec. 2.1): the motor turns the disk through a belt of ratio i_bd; the pad's
friction at the wear-track radius loads it. A static pair (`friction_pair.dynamics.model`
"static") rubs with F_t = mu(v) F_v and sticks like Coulomb friction when the disk is at
rest; the disk drive is rigid and slow next to the contact, so it takes one step per
period, loaded by the period's mean normal force. A LuGre pair ("lugre",
`controller.sim.lugre`, `docs/dynamic-friction.md`) is elastic before it slides: the disk
then takes the vertical axis's sub-steps, each against that sub-step's normal force, with
the contact's stiff spring taken implicitly.

Heat and wear (`docs/thermal-and-wear.md`): the period's friction power mu F_v v heats the
specimen and the disk, lumped bodies that cool to the room, and the load cell behind the
specimen; mu fades with the specimen's temperature (`friction_pair.fade_per_k`); the pin
wears by Archard's law (k F_v s / A) and lengthens with its heat, so the gap the carrier
closes grows by the wear and shrinks by the expansion.

The period is one compiled kernel over a state vector (numba): at 400x real time the whole
control period, trace included, has 5 us, and a pure-Python plant alone took 20 us.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from tribo.controller.sim.drive import drive_substep, lag_coefficients
from tribo.controller.sim.lugre import bristle_slope, bristle_update
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.sim.surface import TABLE_POINTS, DiskSurface, surface_at
from tribo.controller.sim.truth import FADE_FLOOR, REFERENCE_NORMAL_FORCE_N
from tribo.controller.stribeck import mu_scalar
from tribo.controller.units import M_PER_MM, M_PER_UM, MM_PER_M

# state vector (PERIODS: the periods advanced, the simulated rig's clock; WEAR: the pin's
# worn length, m; T_SPECIMEN, T_DISK, T_LOAD_CELL: temperature rises above ambient, K;
# BRISTLE: a LuGre pair's bristle deflection z, m; LAGGED_LOAD: the normal force the
# friction follows, through the pair's load lag, N)
(V_TORQUE, V_SPEED, V_ANGLE, V_STUCK, D_TORQUE, D_SPEED, D_ANGLE, D_STUCK, NORMAL, TANGENTIAL,
 PERIODS, WEAR, T_SPECIMEN, T_DISK, T_LOAD_CELL, BRISTLE, LAGGED_LOAD) = range(17)
STATE_SIZE = 17
# parameter vector (STOP_LO, STOP_HI: the carrier's end stops as vertical motor angles, rad;
# WEAR_COEF: worn length per newton and metre of sliding, m/(N m); EXPANSION: the pin's
# lengthening, m/K; *_DECAY, *_GAIN: a thermal body's exact one-period update, see
# `thermal_coefficients`; LC_COUPLING: the load cell's share of the specimen's rise;
# LUGRE: 1 for a LuGre pair, 0 for a static one; SIGMA0, SIGMA1, N_EXP: its bristles and
# load exponent; LOAD_DECAY: its load lag over a sub-step; DSUB_DECAY, DSUB_MEAN: the disk
# drive's torque lag over a sub-step, where a LuGre pair sub-steps the disk too)
(VJ, VCOUL, VVISC, VDECAY, VMEAN, H, DJ, DCOUL, DVISC, DDECAY, DMEAN, PERIOD, IV, GAP, STIFF,
 DAMP, BELT, RADIUS, MU_S, MU_C, V_S, DELTA, MU_V, SUBSTEPS, V_PEAK, D_PEAK, SCALE, STOP_LO,
 STOP_HI, WEAR_COEF, EXPANSION, FADE, PARTITION, S_DECAY, S_GAIN, TD_DECAY, TD_GAIN,
 LC_DECAY, LC_COUPLING, LUGRE, SIGMA0, SIGMA1, N_EXP, LOAD_DECAY, DSUB_DECAY,
 DSUB_MEAN) = range(46)
PARAM_SIZE = 46
# the plant's buffer: state, parameters, then the surface's height, slope and curvature
# tables; one array, so that a period's compiled call unpacks one argument, not six
_P0 = STATE_SIZE
_Z0 = _P0 + PARAM_SIZE
_TABLE = TABLE_POINTS + 2
BUFFER_SIZE = _Z0 + 3 * _TABLE


@njit(cache=True)
def advance_period(state, p, z_tab, dz_tab, ddz_tab, scale, v_ref, d_ref):
    """One controller period under held torque references (zero-order hold), in place.

    Each drive's amplifier clips its reference to the peak torque, as a real drive does.
    The carrier's end stops are inelastic: at a stop the position is held and the speed
    into it dropped, so the drive stays against it until its torque pulls it back.
    """
    v_ref = min(max(v_ref, -p[V_PEAK]), p[V_PEAK])
    d_ref = min(max(d_ref, -p[D_PEAK]), p[D_PEAK])
    h = p[H]
    i_v = p[IV]
    belt = p[BELT]
    period = p[PERIOD]
    disk_speed = state[D_SPEED] / belt
    z_mid, dz_mid, ddz_mid = surface_at(
        z_tab, dz_tab, ddz_tab, scale, state[D_ANGLE] / belt + 0.5 * disk_speed * period
    )
    torque = state[V_TORQUE]
    speed = state[V_SPEED]
    angle = state[V_ANGLE]
    stuck = state[V_STUCK]
    # the pin, shorter by its wear and longer by its heat: the gap the carrier must close
    gap = p[GAP] + state[WEAR] - p[EXPANSION] * state[T_SPECIMEN]
    offset = -0.5 * period + 0.5 * h  # the first sub-step's midpoint, from the period's
    force = 0.0
    force_sum = 0.0
    n = int(p[SUBSTEPS])
    lugre = p[LUGRE] != 0.0
    # a LuGre pad: the disk sub-stepped with the vertical axis, its bristles relaxing towards
    # the Stribeck curve of the period's start speed (faded as the static pair's is)
    g = 0.0
    fade = 1.0
    if lugre:
        fade = max(FADE_FLOOR, 1.0 - p[FADE] * state[T_SPECIMEN])
        g = fade * mu_scalar(disk_speed * p[RADIUS], p[MU_S], p[MU_C], p[V_S], p[DELTA], 0.0)
    d_torque = state[D_TORQUE]
    d_speed = state[D_SPEED]
    d_angle = state[D_ANGLE]
    d_stuck = state[D_STUCK]
    bristle = state[BRISTLE]
    load = state[LAGGED_LOAD]
    pad_force = 0.0
    power_sum = 0.0
    slide_sum = 0.0
    for _ in range(n):
        # the surface under the pad expanded about the period's midpoint, and the force at
        # the sub-step's midpoint: second-order accurate through the impact
        d = disk_speed * offset
        z = z_mid + d * (dz_mid + 0.5 * d * ddz_mid)
        dz = dz_mid + d * ddz_mid
        offset += h
        penetration = (angle + 0.5 * h * speed) / i_v - gap + z
        force = 0.0
        if penetration > 0.0:
            force = p[STIFF] * penetration + p[DAMP] * (speed / i_v + dz * disk_speed)
            if force < 0.0:
                force = 0.0
        force_sum += force
        torque, speed, angle, stuck = drive_substep(
            torque, v_ref, speed, angle, force / i_v, p[VCOUL], p[VJ], p[VVISC], p[VDECAY],
            p[VMEAN], h,
        )
        if angle > p[STOP_HI]:
            angle = p[STOP_HI]
            if speed > 0.0:
                speed = 0.0
        elif angle < p[STOP_LO]:
            angle = p[STOP_LO]
            if speed < 0.0:
                speed = 0.0
        if lugre:
            d_torque, d_speed, d_angle, d_stuck, bristle, load, pad_force, slide = (
                _dynamic_pad_substep(p, force, d_torque, d_ref, d_speed, d_angle, bristle,
                                     load, g, fade, h))
            power_sum += pad_force * slide
            slide_sum += force * abs(slide)
    state[V_TORQUE] = torque
    state[V_SPEED] = speed
    state[V_ANGLE] = angle
    state[V_STUCK] = stuck
    if lugre:
        state[D_TORQUE] = d_torque
        state[D_SPEED] = d_speed
        state[D_ANGLE] = d_angle
        state[D_STUCK] = d_stuck
        state[BRISTLE] = bristle
        state[LAGGED_LOAD] = load
        state[NORMAL] = force
        state[TANGENTIAL] = pad_force
        # the power the pad's force takes from the disk (what the bristles store in
        # presliding they give back), and Archard's wear over the distance slid
        power = max(power_sum / n, 0.0)
        state[WEAR] += p[WEAR_COEF] * slide_sum / n * period
        _heat(state, p, power)
        return
    lever = p[RADIUS] / belt
    if disk_speed == 0.0:
        mu = p[MU_S]
    else:
        mu = mu_scalar(disk_speed * p[RADIUS], p[MU_S], p[MU_C], p[V_S], p[DELTA], p[MU_V])
    mu *= max(FADE_FLOOR, 1.0 - p[FADE] * state[T_SPECIMEN])  # exactly 1 without fade
    mean_force = force_sum / n
    pad_limit = mu * mean_force * lever
    dt, ds, da, dstuck = drive_substep(
        state[D_TORQUE], d_ref, state[D_SPEED], state[D_ANGLE], 0.0, p[DCOUL] + pad_limit,
        p[DJ], p[DVISC], p[DDECAY], p[DMEAN], period,
    )
    state[D_TORQUE] = dt
    state[D_SPEED] = ds
    state[D_ANGLE] = da
    state[D_STUCK] = dstuck
    state[NORMAL] = force
    if ds != 0.0:
        # mu of the period's start speed: the speed changes little within 2 ms
        state[TANGENTIAL] = math.copysign(mu * force, ds)
    else:
        # at rest the pad holds its share of the stuck torque, split with the drive's own
        # friction in proportion to their limits
        total = pad_limit + p[DCOUL]
        share = dstuck * pad_limit / total if total > 0.0 else 0.0
        state[TANGENTIAL] = share / lever
    # the period's friction power and wear at its mean sliding speed; each body's
    # temperature by the exact solution of its first-order model for the period
    sliding = 0.5 * abs(disk_speed + ds / belt) * p[RADIUS]
    power = mu * mean_force * sliding
    state[WEAR] += p[WEAR_COEF] * mean_force * sliding * period
    _heat(state, p, power)


@njit(cache=True)
def _heat(state, p, power):
    """Each body's temperature by the exact solution of its first-order model for the
    period under the friction power; the period counted."""
    share = p[PARTITION]
    state[T_SPECIMEN] = state[T_SPECIMEN] * p[S_DECAY] + share * power * p[S_GAIN]
    state[T_DISK] = state[T_DISK] * p[TD_DECAY] + (1.0 - share) * power * p[TD_GAIN]
    state[T_LOAD_CELL] = (state[T_LOAD_CELL] * p[LC_DECAY]
                          + p[LC_COUPLING] * state[T_SPECIMEN] * (1.0 - p[LC_DECAY]))
    state[PERIODS] += 1.0


@njit(cache=True)
def _dynamic_pad_substep(p, force, d_torque, d_ref, d_speed, d_angle, bristle, load, g, fade,
                         h):
    """The disk drive's sub-step against a LuGre pad pressed with `force` (N), its Stribeck
    curve `g` and its viscous part faded by `fade`; returns the disk drive's (torque,
    speed, angle, stuck torque), the bristle, the lagged load, the pad's tangential force
    (N) and the track's travel speed (m/s).

    The contact is a stiff spring (sigma0 F_n, 1e6 to 1e8 N/m, against a few kilograms of
    disk at the track): its increment over the sub-step, its damping and the viscous part are
    taken at the new speed (linearly implicit), which the drive's sub-step solves as a
    larger inertia under an extra load: no rig's contact makes the step diverge. The
    increment is the bristle's own travel over the sub-step, (1 - exp(-a h)) / a of the
    track's (h at rest), as the exact update moves it: a pad that slides is not stiff."""
    lever = p[RADIUS] / p[BELT]
    sigma0 = p[SIGMA0]
    effective = 0.0  # the friction's normal force: lagged, and to the power n
    if force > 0.0:
        load = force + (load - force) * p[LOAD_DECAY]
        effective = load if p[N_EXP] == 1.0 else (
            load * (load / REFERENCE_NORMAL_FORCE_N) ** (p[N_EXP] - 1.0))
    else:
        bristle = 0.0  # lifted: the bristles unload, and the pair forgets its load
        load = 0.0
    speed = d_speed * lever
    slope = bristle_slope(bristle, speed, g, sigma0)
    # the bristle's travel over the sub-step per unit of the track's: the exact update's
    # (1 - exp(-a h)) / a, not h, so a sliding pad is not made stiffer than it is
    rate = sigma0 * abs(speed) / g
    travel = h if rate * h < 1e-9 else (1.0 - math.exp(-rate * h)) / rate
    q = (sigma0 * travel + p[SIGMA1] * travel / h) * slope * effective * lever * lever + (
        fade * p[MU_V] * effective * lever * lever)
    pad_torque = sigma0 * bristle * effective * lever + q * d_speed
    d_torque, d_speed, d_angle, d_stuck = drive_substep(
        d_torque, d_ref, d_speed, d_angle, pad_torque, p[DCOUL], p[DJ] + h * q, p[DVISC],
        p[DSUB_DECAY], p[DSUB_MEAN], h,
    )
    speed = d_speed * lever
    new_bristle = bristle_update(bristle, speed, g, sigma0, h)
    mu = (sigma0 * new_bristle + p[SIGMA1] * (new_bristle - bristle) / h
          + fade * p[MU_V] * speed)
    if effective == 0.0:
        new_bristle = 0.0
    return d_torque, d_speed, d_angle, d_stuck, new_bristle, load, mu * effective, speed


@njit(cache=True)
def advance_buffer(buf: np.ndarray, v_ref: float, d_ref: float) -> None:
    """`advance_period` on a plant buffer (`SimulatedRig.buffer`), in place."""
    z1 = _Z0 + _TABLE
    z2 = z1 + _TABLE
    advance_period(buf[:_P0], buf[_P0:_Z0], buf[_Z0:z1], buf[z1:z2], buf[z2:z2 + _TABLE],
                   buf[_P0 + SCALE], v_ref, d_ref)


def thermal_coefficients(time_constant_s: float, heat_capacity_j_per_k: float,
                         period_s: float) -> tuple[float, float]:
    """(a, b) of a lumped body's exact update over one period of constant heat input P:
    theta' = a theta + b P, from C dtheta/dt = P - theta / R with R = tau / C, so that a
    run's temperatures follow the closed form theta(t) = P R (1 - exp(-t / tau)) exactly
    at the periods, whatever the period."""
    a = math.exp(-period_s / time_constant_s)
    return a, time_constant_s / heat_capacity_j_per_k * (1.0 - a)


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
    wear_depth_m: float = 0.0
    specimen_temp_c: float = math.nan
    disk_temp_c: float = math.nan
    load_cell_temp_c: float = math.nan


class SimulatedRig:
    """Advances the physics by one controller period under constant torque references.

    Everything the compiled period needs lives in `buffer`; `state` and `_p` are views of
    it. The readings below are computed from `state` when asked, not copied every period.
    """

    def __init__(self, rig: RigConfig) -> None:
        self.config = rig
        period = rig.sampling.period_s
        n = rig.sampling.integration_substeps
        h = period / n
        v, d, fp = rig.vertical, rig.disk, rig.friction_pair
        i_v = rig.spindle_ratio_rad_per_m
        c = rig.effective_stiffness_n_per_m
        zeta = rig.suspension.damping_ratio if rig.suspension.fitted else v.contact_damping_ratio
        damping = 2.0 * zeta * math.sqrt(c * i_v**2 * v.inertia_kgm2)
        self.buffer = np.zeros(BUFFER_SIZE)
        self.state = self.buffer[:_P0]  # read by the sensors' kernel
        p = self._p = self.buffer[_P0:_Z0]
        p[VJ], p[VCOUL], p[VVISC] = v.inertia_kgm2, v.coulomb_torque_nm, v.viscous_nm_s_per_rad
        p[VDECAY], p[VMEAN] = lag_coefficients(v.torque_lag_s, h)
        p[H] = h
        p[DJ], p[DCOUL], p[DVISC] = d.inertia_kgm2, d.coulomb_torque_nm, d.viscous_nm_s_per_rad
        p[DDECAY], p[DMEAN] = lag_coefficients(d.torque_lag_s, period)
        p[PERIOD], p[IV], p[GAP] = period, i_v, v.initial_gap_mm * M_PER_MM
        p[STIFF], p[DAMP] = c, damping
        p[BELT], p[RADIUS] = d.belt_ratio, d.track_radius_m
        p[MU_S], p[MU_C], p[V_S] = fp.mu_static, fp.mu_coulomb, fp.stribeck_speed_m_s
        p[DELTA], p[MU_V], p[SUBSTEPS] = fp.exponent, fp.mu_viscous_s_per_m, n
        p[V_PEAK], p[D_PEAK] = v.peak_torque_nm, d.peak_torque_nm
        limits, margin_mm = rig.interlocks, v.end_stop_margin_mm
        p[STOP_LO] = (limits.travel_min_mm - margin_mm) * M_PER_MM * i_v
        p[STOP_HI] = (limits.travel_max_mm + margin_mm) * M_PER_MM * i_v
        self.surface = DiskSurface(d.profile_um)
        z, dz, ddz, scale = self.surface.tables
        p[SCALE] = scale
        self.buffer[_Z0:] = np.concatenate((z, dz, ddz))
        k_mm3, area_mm2 = fp.specific_wear_rate_mm3_per_n_m, fp.pin_contact_area_mm2
        p[WEAR_COEF] = k_mm3 / area_mm2 / MM_PER_M  # mm^3/(N m) / mm^2 = mm/(N m), in m
        p[EXPANSION] = fp.pin_expansion_um_per_k * M_PER_UM
        p[FADE] = fp.fade_per_k
        dyn = fp.dynamics
        p[LUGRE] = 1.0 if dyn.model == "lugre" else 0.0
        p[SIGMA0], p[SIGMA1] = dyn.sigma0_per_m, dyn.sigma1_s_per_m
        p[N_EXP] = dyn.normal_force_exponent
        p[LOAD_DECAY] = (math.exp(-h / dyn.normal_force_lag_s)
                         if dyn.normal_force_lag_s > 0.0 else 0.0)
        p[DSUB_DECAY], p[DSUB_MEAN] = lag_coefficients(d.torque_lag_s, h)
        th = rig.thermal
        p[PARTITION] = th.partition_specimen
        p[S_DECAY], p[S_GAIN] = thermal_coefficients(
            th.specimen_time_constant_s, th.specimen_heat_capacity_j_per_k, period)
        p[TD_DECAY], p[TD_GAIN] = thermal_coefficients(
            th.disk_time_constant_s, th.disk_heat_capacity_j_per_k, period)
        p[LC_DECAY] = math.exp(-period / th.load_cell_time_constant_s)
        p[LC_COUPLING] = th.load_cell_coupling
        self._ambient_c = th.ambient_temp_c
        self._i_v = i_v
        self._belt = d.belt_ratio

    def advance(self, vertical_torque_ref_nm: float, disk_torque_ref_nm: float) -> None:
        """One controller period T: the torque references are held (zero-order hold)."""
        advance_buffer(self.buffer, vertical_torque_ref_nm, disk_torque_ref_nm)

    @property
    def periods(self) -> int:
        """Periods advanced since the start: the simulated rig's clock."""
        return int(self.state.item(PERIODS))

    @property
    def normal_force_n(self) -> float:
        return self.state.item(NORMAL)

    @property
    def tangential_force_n(self) -> float:
        return self.state.item(TANGENTIAL)

    @property
    def vertical_angle_rad(self) -> float:
        return self.state.item(V_ANGLE)

    @property
    def vertical_speed_rad_s(self) -> float:
        return self.state.item(V_SPEED)

    @property
    def disk_motor_angle_rad(self) -> float:
        return self.state.item(D_ANGLE)

    @property
    def disk_motor_speed_rad_s(self) -> float:
        return self.state.item(D_SPEED)

    @property
    def in_contact(self) -> bool:
        return self.state.item(NORMAL) > 0.0

    def truth(self) -> PlantTruth:
        return PlantTruth(
            normal_force_n=self.normal_force_n,
            tangential_force_n=self.tangential_force_n,
            carrier_travel_m=self.vertical_angle_rad / self._i_v,
            vertical_speed_rad_s=self.vertical_speed_rad_s,
            disk_angle_rad=self.disk_motor_angle_rad / self._belt,
            disk_speed_rad_s=self.disk_motor_speed_rad_s / self._belt,
            in_contact=self.in_contact,
            wear_depth_m=self.state.item(WEAR),
            specimen_temp_c=self._ambient_c + self.state.item(T_SPECIMEN),
            disk_temp_c=self._ambient_c + self.state.item(T_DISK),
            load_cell_temp_c=self._ambient_c + self.state.item(T_LOAD_CELL),
        )
