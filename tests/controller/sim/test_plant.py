"""The simulated rig (controller.sim.plant) and the disk surface it reads (controller.sim.surface).

The carrier and the disk are placed by writing the plant's state vector (indices from
controller.sim.plant); every expectation is a closed form of the reference rig written out here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.sim.plant import (
    D_ANGLE,
    D_SPEED,
    D_TORQUE,
    V_ANGLE,
    V_SPEED,
    V_TORQUE,
    SimulatedRig,
)
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.controller.sim.surface import TABLE_POINTS, DiskSurface, surface_at
from tribo.controller.sim.truth import ProfileHarmonic
from tribo.controller.stribeck import stribeck_mu

QUIET = {"interlocks": {"load_cell_frozen_periods": 0}}
"""A noise-free load cell needs the frozen-cell interlock off (it would read as stuck)."""

# reference rig (docs/reference-rig.md), restated so the tests do not trust the rig file
T = 0.002
I_V = 2 * math.pi * 1e3  # rad/m
J_V = 2e-4
C_SP = 1e7
C_LS = 1e5
GAP = 0.5e-3
MC_V = 0.05
J_R = 8e-3
MC_R = 0.1
VISC_R = 2e-4
BELT = 3.0
RADIUS = 0.1
MU_S, MU_C, V_S = 0.45, 0.35, 0.05
M_EQ = I_V**2 * J_V  # reflected carrier mass, ~7900 kg
OMEGA0 = math.sqrt(C_SP / M_EQ)  # vertical mode, ~35.6 rad/s

FLAT = {"disk": {"profile_um": []}}
FREE = {"coulomb_torque_nm": 0.0, "viscous_nm_s_per_rad": 0.0, "contact_damping_ratio": 0.0}


def state_of(plant: SimulatedRig) -> np.ndarray:
    """The plant's state vector (public `state`; `_state` in earlier versions)."""
    return plant.state if hasattr(plant, "state") else plant._state


RIGID_PIN = {"specific_wear_rate_mm3_per_n_m": 0.0, "pin_expansion_um_per_k": 0.0}
"""The mechanics alone: a pin that neither wears nor lengthens with its heat (both are
tested in test_thermal_and_wear.py)."""


def rig_with(**sections) -> RigConfig:
    sections["friction_pair"] = {**RIGID_PIN, **sections.get("friction_pair", {})}
    return load_rig(sections)


def place(plant: SimulatedRig, *, travel_m: float, speed_m_s: float = 0.0,
          torque_nm: float = 0.0, disk_angle_rad: float = 0.0, disk_speed_rad_s: float = 0.0,
          disk_torque_nm: float = 0.0) -> None:
    """Carrier at a travel (metres down from the start) and disk at an angle and speed."""
    s = state_of(plant)
    s[V_ANGLE] = travel_m * I_V
    s[V_SPEED] = speed_m_s * I_V
    s[V_TORQUE] = torque_nm
    s[D_ANGLE] = disk_angle_rad * BELT
    s[D_SPEED] = disk_speed_rad_s * BELT
    s[D_TORQUE] = disk_torque_nm


def press(plant: SimulatedRig, force_n: float, stiffness: float = C_SP) -> float:
    """Carrier pressed into a flat disk and held there by the matching torque; returns it."""
    torque = force_n / I_V
    place(plant, travel_m=GAP + force_n / stiffness, torque_nm=torque)
    return torque


def zero_crossing_frequency(signal: np.ndarray, dt: float) -> float:
    """Angular frequency from the linearly interpolated zero crossings of signal - mean."""
    y = signal - signal.mean()
    t = np.arange(len(y)) * dt
    i = np.nonzero(np.sign(y[:-1]) != np.sign(y[1:]))[0]
    tc = t[i] - y[i] * dt / (y[i + 1] - y[i])
    half_periods = len(tc) - 1
    assert half_periods >= 6
    return math.pi * half_periods / (tc[-1] - tc[0])


def free_oscillation(substeps: int, periods: int = 1000, suspension: bool = False) -> np.ndarray:
    """Frictionless, undamped carrier oscillating about 500 N under its constant torque."""
    rig = rig_with(
        vertical=FREE, disk={"profile_um": []}, sampling={"integration_substeps": substeps},
        suspension={"fitted": suspension, "damping_ratio": 0.0},
    )
    c = rig.effective_stiffness_n_per_m
    plant = SimulatedRig(rig)
    torque = press(plant, 500.0, c)
    state_of(plant)[V_ANGLE] += 200.0 / c * I_V  # 200 N above the equilibrium, released
    forces = []
    for _ in range(periods):
        plant.advance(torque, 0.0)
        forces.append(plant.normal_force_n)
    return np.array(forces)


def impact_peak(substeps: int, vertical: dict | None = None) -> float:
    """Carrier 10 um above a flat disk moving down at 5.5 mm/s, under zero torque."""
    rig = rig_with(vertical=vertical or {}, disk={"profile_um": []},
                   sampling={"integration_substeps": substeps})
    plant = SimulatedRig(rig)
    place(plant, travel_m=GAP - 10e-6, speed_m_s=5.5e-3)
    peak = 0.0
    for _ in range(100):
        plant.advance(0.0, 0.0)
        peak = max(peak, plant.normal_force_n)
    return peak


# ================================================================== surface


def reference_surface() -> DiskSurface:
    return DiskSurface(RigConfig().disk.profile_um)


def test_reference_profile_is_about_40_um_peak_to_peak():
    ptp = reference_surface().peak_to_peak_m()
    assert 38e-6 <= ptp <= 46e-6
    # an independent evaluation of the harmonics: 20, 4, 2 um of orders 1, 2, 3
    th = np.linspace(0, 2 * np.pi, 100_000, endpoint=False)
    z = (20 * np.sin(th + 0.3) + 4 * np.sin(2 * th + 1.1) + 2 * np.sin(3 * th - 0.7)) * 1e-6
    assert ptp == pytest.approx(z.max() - z.min(), rel=1e-4)


def test_derivatives_are_the_harmonic_sum():
    surf = DiskSurface([ProfileHarmonic(harmonic=2, amplitude_um=5.0, phase_rad=0.4)])
    z, dz, ddz = surf.derivatives(0.7)
    arg = 2 * 0.7 + 0.4
    assert z == pytest.approx(5e-6 * math.sin(arg), rel=1e-14)
    assert dz == pytest.approx(1e-5 * math.cos(arg), rel=1e-14)
    assert ddz == pytest.approx(-2e-5 * math.sin(arg), rel=1e-14)
    assert surf.height_and_slope(0.7) == (z, dz)


def test_flat_profile_is_zero_everywhere():
    surf = DiskSurface([])
    for a in (-3.0, 0.0, 1.0, 40.0):
        assert surf.lookup(a) == (0.0, 0.0, 0.0)
    assert surf.peak_to_peak_m() == 0.0


def _lookup_angles() -> list[float]:
    rng = np.random.default_rng(7)
    angles = rng.uniform(-50.0, 50.0, 200).tolist()  # negative and beyond 2 pi
    angles += [0.0, 2 * math.pi, -2 * math.pi, 1e4 + 0.123, -1e-17, 2 * math.pi * (1 - 1e-17)]
    return angles


@pytest.mark.parametrize("angle", _lookup_angles())
def test_surface_table_matches_the_harmonics(angle):
    surf = reference_surface()
    z, dz, ddz, scale = surf.tables
    exact = surf.derivatives(angle)
    got = surface_at(z, dz, ddz, scale, angle)
    # linear interpolation over 8192 points: height 4e-12 m, slope 8e-12 m/rad, curvature
    # 2e-11 m/rad^2 at most for this profile; 1e-10 m is 1e-5 of the 20 um amplitude
    for g, e in zip(got, exact, strict=True):
        assert g == pytest.approx(e, abs=1e-10)
    assert surf.lookup(angle) == got


def test_angle_that_rounds_to_the_table_end():
    surf = reference_surface()
    z, dz, ddz, scale = surf.tables
    angle = -1e-17
    assert (angle * scale) % TABLE_POINTS == TABLE_POINTS  # the premise: it rounds to the end
    got = surface_at(z, dz, ddz, scale, angle)
    exact = surf.derivatives(0.0)
    for g, e in zip(got, exact, strict=True):
        assert g == pytest.approx(e, abs=1e-12)


# ================================================================== contact, statics


@pytest.mark.parametrize("force", [20.0, 200.0, 1000.0, 1900.0])
def test_static_force_is_stiffness_times_penetration(force):
    plant = SimulatedRig(rig_with(load_cell={"noise_n": 0}, **QUIET, **FLAT))
    torque = press(plant, force)
    for _ in range(20):
        plant.advance(torque, 0.0)
        assert plant.normal_force_n == pytest.approx(force, rel=1e-9)
        assert plant.in_contact
        assert plant.vertical_speed_rad_s == 0.0  # held exactly by the matching torque
    truth = plant.truth()
    assert truth.carrier_travel_m == pytest.approx(GAP + force / C_SP, rel=1e-12)
    assert truth.normal_force_n == plant.normal_force_n
    assert truth.in_contact


def test_static_force_on_the_reference_profile_follows_the_surface_height():
    """Height is positive towards the specimen: a higher surface presses harder."""
    plant = SimulatedRig(RigConfig())
    surf = reference_surface()
    travel = GAP + 50e-6
    for theta in (0.0, 1.0, 2.5, 4.0, 5.5):
        # disk at rest, carrier held still by a torque equal to the expected load
        z = surf.derivatives(theta)[0]
        expected = C_SP * (travel - GAP + z)
        place(plant, travel_m=travel, torque_nm=expected / I_V, disk_angle_rad=theta)
        plant.advance(expected / I_V, 0.0)
        assert plant.normal_force_n == pytest.approx(expected, abs=1e-3)  # 1e-10 m of table
        assert plant.vertical_speed_rad_s == 0.0


def test_suspension_force_is_the_series_stiffness():
    c_eff = C_SP * C_LS / (C_SP + C_LS)  # 99 010 N/m
    rig = rig_with(suspension={"fitted": True}, **FLAT)
    assert rig.effective_stiffness_n_per_m == pytest.approx(c_eff, rel=1e-12)
    plant = SimulatedRig(rig)
    for penetration in (0.5e-3, 1e-3, 2e-3):
        place(plant, travel_m=GAP + penetration, torque_nm=c_eff * penetration / I_V)
        plant.advance(c_eff * penetration / I_V, 0.0)
        assert plant.normal_force_n == pytest.approx(c_eff * penetration, rel=1e-9)
    assert plant.normal_force_n == pytest.approx(198.02, abs=0.01)


def test_force_is_zero_above_the_surface():
    plant = SimulatedRig(rig_with(**FLAT))
    for travel in (0.0, GAP - 1e-6, GAP - 1e-9):
        place(plant, travel_m=travel)
        plant.advance(0.0, 0.0)
        assert plant.normal_force_n == 0.0
        assert not plant.in_contact
        assert plant.vertical_angle_rad == travel * I_V  # nothing pushes it: stuck


def test_contact_never_pulls_a_carrier_moving_away_fast():
    """Penetrating, but receding so fast that c*delta + d*rate < 0: the force is 0, not < 0."""
    rig = rig_with(vertical={"contact_damping_ratio": 0.5}, **FLAT)
    d = 2 * 0.5 * math.sqrt(C_SP * M_EQ)  # 2.8e5 N s/m
    plant = SimulatedRig(rig)
    v0 = -5e-3  # m/s, upwards
    assert C_SP * 20e-6 + d * v0 < 0.0  # the premise: a spring-damper would pull
    place(plant, travel_m=GAP + 20e-6, speed_m_s=v0)
    w0 = state_of(plant)[V_SPEED]
    plant.advance(0.0, 0.0)
    assert plant.truth().carrier_travel_m > GAP  # still below the surface
    assert plant.normal_force_n == 0.0
    assert not plant.in_contact
    # no pull on the drive either: only its own friction slowed it (Coulomb + viscous)
    expected = w0 + T * (MC_V - 1e-5 * w0) / J_V
    assert plant.vertical_speed_rad_s == pytest.approx(expected, rel=1e-6)


def test_bouncing_carrier_force_is_never_negative():
    plant = SimulatedRig(rig_with(vertical=FREE, **FLAT))
    place(plant, travel_m=GAP - 5e-6, speed_m_s=20e-3)
    lifted = touched = 0
    for _ in range(400):
        plant.advance(0.0, 0.0)
        f = plant.normal_force_n
        assert f >= 0.0
        assert plant.in_contact == (f > 0.0)
        if plant.truth().carrier_travel_m < GAP - 1e-9:
            assert f == 0.0
            lifted += 1
        if f > 0.0:
            touched += 1
    # an undamped elastic impact: it touches, rebounds with its speed, and flies off
    assert touched >= 10 and lifted >= 300
    assert plant.truth().vertical_speed_rad_s / I_V == pytest.approx(-20e-3, rel=1e-3)


def test_contact_damping_follows_the_penetration_rate_on_a_turning_disk():
    """Carrier held fixed over the turning reference disk: F = c (x - gap + z) + d z' w."""
    zeta = 0.5  # heavy damping, so that the rate term is large
    d = 2 * zeta * math.sqrt(C_SP * M_EQ)
    # a large friction holds the carrier still
    rig = rig_with(vertical={"coulomb_torque_nm": 5.0, "contact_damping_ratio": zeta})
    plant = SimulatedRig(rig)
    surf = reference_surface()
    travel = GAP + 60e-6
    w = 10.0  # disk rad/s
    theta0 = 0.4
    # one period only: the pad friction slows the disk by a fraction of a percent
    place(plant, travel_m=travel, torque_nm=0.0, disk_angle_rad=theta0, disk_speed_rad_s=w)
    plant.advance(0.0, 0.0)
    theta = theta0 + w * (T - T / 16)  # the last sub-step's midpoint
    z, dz, _ = surf.derivatives(theta)
    expected = C_SP * (travel - GAP + z) + d * dz * w
    assert abs(d * dz * w) > 20.0  # the damping term is visible
    assert plant.normal_force_n == pytest.approx(expected, abs=0.02)
    assert plant.vertical_speed_rad_s == 0.0


# ================================================================== vertical dynamics


def test_vertical_mode_frequency():
    f = free_oscillation(8)
    omega = zero_crossing_frequency(f, T)
    assert OMEGA0 == pytest.approx(35.59, abs=0.01)
    assert omega == pytest.approx(OMEGA0, rel=0.01)
    # undamped: amplitude 200 N about 500 N, kept over the whole run
    assert f.max() == pytest.approx(700.0, abs=2.0)
    assert f.min() == pytest.approx(300.0, abs=2.0)


def test_suspended_vertical_mode_frequency():
    f = free_oscillation(8, periods=3000, suspension=True)
    c_eff = C_SP * C_LS / (C_SP + C_LS)
    omega = zero_crossing_frequency(f, T)
    assert omega == pytest.approx(math.sqrt(c_eff / M_EQ), rel=0.01)  # 3.54 rad/s


def test_vertical_mode_frequency_has_the_verlet_accuracy():
    """Position Verlet: frequency error (Omega h)^2 / 24 = 3e-6 at 8 sub-steps.

    Regression: a drive that dwelt one sub-step at every speed reversal made the error
    first order in h (-0.25 % at 8 sub-steps, -1.9 % at 1)."""
    omega = zero_crossing_frequency(free_oscillation(8), T)
    assert omega == pytest.approx(OMEGA0, rel=5e-4)
    omega1 = zero_crossing_frequency(free_oscillation(1), T)
    assert omega1 == pytest.approx(OMEGA0, rel=2e-3)  # (Omega T)^2 / 24 = 2e-4


def test_integration_substeps_change_the_frequency_by_less_than_1_percent():
    w8 = zero_crossing_frequency(free_oscillation(8), T)
    w16 = zero_crossing_frequency(free_oscillation(16), T)
    assert w16 == pytest.approx(w8, rel=0.01)


def test_impact_peak_force():
    # frictionless, undamped: all kinetic energy into the spring, F = v sqrt(c m)
    free = impact_peak(8, FREE)
    assert free == pytest.approx(5.5e-3 * math.sqrt(C_SP * M_EQ), rel=0.005)  # 1545 N
    # the reference rig (2 % damping, 0.05 N m = 314 N of Coulomb friction) less
    ref = impact_peak(8)
    assert 1000.0 < ref < free


def test_integration_substeps_change_the_impact_peak_by_less_than_1_percent():
    assert impact_peak(16) == pytest.approx(impact_peak(8), rel=0.01)


def test_lifted_carrier_moves_down_under_a_torque_beyond_its_friction():
    plant = SimulatedRig(rig_with(vertical={"initial_gap_mm": 50.0}, **FLAT))
    plant.advance(0.04, 0.0)  # below the 0.05 N m Coulomb friction: stays
    assert plant.vertical_angle_rad == 0.0 and plant.vertical_speed_rad_s == 0.0
    for _ in range(50):
        plant.advance(0.5, 0.0)
    # 0.1 s later, the lag long past: w ~ (M - Mc) (t - tau) / J
    assert plant.vertical_speed_rad_s == pytest.approx(0.45 * (0.1 - 0.0022) / J_V, rel=0.01)
    assert plant.normal_force_n == 0.0


def test_vertical_torque_is_clipped_to_the_peak_torque():
    plant = SimulatedRig(rig_with(vertical={"initial_gap_mm": 50.0}, **FLAT))
    for _ in range(20):
        plant.advance(100.0, 0.0)
    assert state_of(plant)[V_TORQUE] == pytest.approx(1.5, rel=1e-6)
    w1 = plant.vertical_speed_rad_s
    plant.advance(100.0, 0.0)
    expected = (1.5 - MC_V - 1e-5 * w1) / J_V  # ~7236 rad/s^2
    assert (plant.vertical_speed_rad_s - w1) / T == pytest.approx(expected, rel=1e-3)


# ================================================================== disk dynamics


def test_lifted_disk_accelerates_at_torque_over_inertia():
    plant = SimulatedRig(RigConfig())
    m = 5.0
    speeds = []
    for _ in range(100):
        plant.advance(0.0, m)
        speeds.append(plant.disk_motor_speed_rad_s)
    w_mid = 0.5 * (speeds[49] + speeds[99])
    accel = (speeds[99] - speeds[49]) / (50 * T)
    assert accel == pytest.approx((m - MC_R - VISC_R * w_mid) / J_R, rel=2e-3)  # 612 rad/s^2
    assert plant.tangential_force_n == 0.0  # no contact, no pad friction
    truth = plant.truth()
    assert truth.disk_speed_rad_s == pytest.approx(speeds[-1] / BELT, rel=1e-12)
    assert truth.disk_angle_rad == pytest.approx(plant.disk_motor_angle_rad / BELT, rel=1e-12)


def test_disk_torque_is_clipped_to_the_peak_torque():
    plant = SimulatedRig(RigConfig())
    for _ in range(20):
        plant.advance(0.0, -100.0)
    assert state_of(plant)[D_TORQUE] == pytest.approx(-30.0, rel=1e-6)
    w1 = plant.disk_motor_speed_rad_s
    plant.advance(0.0, -100.0)
    expected = (-30.0 + MC_R - VISC_R * w1) / J_R
    assert (plant.disk_motor_speed_rad_s - w1) / T == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("sliding_m_s", [0.01, 0.05, 0.2, 1.0, -0.05])
def test_pad_friction_at_constant_disk_speed(sliding_m_s):
    f_v = 200.0
    w_disk = sliding_m_s / RADIUS
    mu = stribeck_mu(sliding_m_s, MU_S, MU_C, V_S, 1.0, 0.0)
    # the motor torque that balances drive friction and the pad's F_t R / i_bd
    w_motor = w_disk * BELT
    balance = math.copysign(MC_R + mu * f_v * RADIUS / BELT, w_motor) + VISC_R * w_motor
    plant = SimulatedRig(rig_with(load_cell={"noise_n": 0}, **QUIET, **FLAT))
    v_torque = press(plant, f_v)
    place(plant, travel_m=GAP + f_v / C_SP, torque_nm=v_torque, disk_speed_rad_s=w_disk,
          disk_torque_nm=balance)
    for _ in range(50):
        plant.advance(v_torque, balance)
        assert plant.normal_force_n == pytest.approx(f_v, rel=1e-9)
        assert plant.tangential_force_n == pytest.approx(math.copysign(mu * f_v, w_disk),
                                                         rel=1e-3)
    # the balance holds the speed: the pad's torque at the motor is F_t R / i_bd
    assert plant.disk_motor_speed_rad_s == pytest.approx(w_motor, rel=1e-6)


def test_disk_held_by_the_pad_at_rest():
    f_v = 200.0
    pad_limit = MU_S * f_v * RADIUS / BELT  # 3 N m at the motor
    plant = SimulatedRig(rig_with(**FLAT))
    v_torque = press(plant, f_v)
    place(plant, travel_m=GAP + f_v / C_SP, torque_nm=v_torque, disk_torque_nm=2.0)
    for _ in range(20):
        plant.advance(v_torque, 2.0)
        assert plant.disk_motor_speed_rad_s == 0.0
        assert plant.disk_motor_angle_rad == 0.0
    # the pad holds its share of the 2 N m, in proportion to the friction limits
    share = 2.0 * pad_limit / (pad_limit + MC_R)
    assert plant.tangential_force_n == pytest.approx(share * BELT / RADIUS, rel=1e-9)  # 58 N
    assert abs(plant.tangential_force_n) <= MU_S * f_v
    # beyond pad and drive friction it breaks away
    for _ in range(5):
        start = plant.disk_motor_speed_rad_s
        plant.advance(v_torque, 4.0)
    assert start > 0.0
    # sliding: mu of the period's start speed
    mu = stribeck_mu(start / BELT * RADIUS, MU_S, MU_C, V_S, 1.0, 0.0)
    assert plant.tangential_force_n == pytest.approx(mu * f_v, rel=1e-9)


def test_tangential_force_never_exceeds_static_friction_at_a_reversal():
    """Regression: the reversing disk was reported stuck with the full net torque, which the
    at-rest branch turned into 288 N of friction at 200 N (mu = 1.44)."""
    f_v = 200.0
    plant = SimulatedRig(rig_with(load_cell={"noise_n": 0}, **QUIET, **FLAT))
    v_torque = press(plant, f_v)
    # turning backwards slowly, a large forward torque reverses it
    place(plant, travel_m=GAP + f_v / C_SP, torque_nm=v_torque, disk_speed_rad_s=-1.0,
          disk_torque_nm=10.0)
    worst = 0.0
    for _ in range(10):
        plant.advance(v_torque, 10.0)
        worst = max(worst, abs(plant.tangential_force_n))
    assert plant.disk_motor_speed_rad_s > 0.0  # it did reverse
    assert worst <= MU_S * f_v * (1 + 1e-9)


# ================================================================== compiled kernel


@pytest.mark.parametrize("model", ["static", "lugre"])
def test_compiled_plant_kernel_matches_its_source(model):
    """numba's cache=True does not see edits to the functions advance_period calls from
    other files (drive_substep, surface_at, mu_scalar, the LuGre bristle): its cached
    machine code can keep the old physics. The compiled kernel must agree with its own
    Python source, for both friction models."""
    from tribo.controller.sim.plant import advance_period

    # reference profile; frictionless carrier: reversals
    rig = rig_with(vertical=FREE, friction_pair={"dynamics": {"model": model}})
    compiled, source = SimulatedRig(rig), SimulatedRig(rig)
    for plant in (compiled, source):
        torque = press(plant, 500.0)
        state_of(plant)[V_ANGLE] += 200.0 / C_SP * I_V
        place(plant, travel_m=state_of(plant)[V_ANGLE] / I_V, torque_nm=torque,
              disk_speed_rad_s=-0.5, disk_torque_nm=10.0)  # the disk reverses too
    z, dz, ddz, scale = source.surface.tables
    for _ in range(150):
        compiled.advance(torque, 10.0)
        advance_period.py_func(state_of(source), source._p, z, dz, ddz, scale, torque, 10.0)
    assert np.allclose(state_of(compiled), state_of(source), rtol=1e-9, atol=1e-9), (
        "the compiled plant kernel differs from plant.py/drive.py: a stale numba cache? "
        "delete controller/__pycache__/*.nbi and *.nbc"
    )
