"""The simulated rig's lumped thermal model and its Archard wear, against their closed forms:
a specimen and a disk heated by the friction power mu F_n v rise as P R (1 - exp(-t/tau))
and relax as exp(-t/tau); the pin wears by k F s / A; the thermocouples lag and flicker;
the load cell's zero drifts with its own temperature."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.sim.plant import SimulatedRig, thermal_coefficients
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.sim.sensors import SensorSuite
from tribo.controller.units import MM_PER_M, RPM_TO_RAD_S

PERIOD_S = 0.002


def rig(**thermal) -> RigConfig:
    """Short time constants; a heavy vertical motor, so that the carrier the test places
    stays put within a period (the force, and so the heat input, the same every period)."""
    return RigConfig(thermal={"specimen_time_constant_s": 4.0, "disk_time_constant_s": 10.0,
                              "load_cell_time_constant_s": 6.0, **thermal},
                     vertical={"inertia_kgm2": 1.0}, disk={"profile_um": []},
                     friction_pair={"specific_wear_rate_mm3_per_n_m": 1e-4,
                                    "pin_contact_area_mm2": 10.0,
                                    "pin_expansion_um_per_k": 0.0})


def pressed_and_turning(plant: SimulatedRig, force_n: float, rpm: float) -> None:
    """The plant held at a normal force and a disk speed: the carrier's penetration set
    directly (angle = (gap + force / c) i_v) and the disk's motor speed imposed, so that the
    heat input is the same every period."""
    from tribo.controller.sim.plant import D_SPEED, V_ANGLE, WEAR

    cfg = plant.config
    i_v = cfg.spindle_ratio_rad_per_m
    gap = cfg.vertical.initial_gap_mm / MM_PER_M + plant.state[WEAR]
    plant.state[V_ANGLE] = (gap + force_n / cfg.effective_stiffness_n_per_m) * i_v
    plant.state[D_SPEED] = rpm * RPM_TO_RAD_S * cfg.disk.belt_ratio


def heat(plant: SimulatedRig, periods: int, force_n: float, rpm: float) -> list:
    """The truth after each period, and the period's mean sliding speed (the disk slows
    within a period under the pad's friction: the mean of its start and end speed)."""
    out = []
    start = rpm * RPM_TO_RAD_S * plant.config.disk.track_radius_m
    for _ in range(periods):
        pressed_and_turning(plant, force_n, rpm)
        plant.advance(0.0, 0.0)
        truth = plant.truth()
        out.append((truth, 0.5 * (start + truth.disk_speed_rad_s
                                  * plant.config.disk.track_radius_m)))
    return out


def test_the_exact_update_is_the_closed_form_at_every_period():
    a, b = thermal_coefficients(4.0, 100.0, PERIOD_S)
    theta, power_w = 0.0, 7.0
    for k in range(1, 5001):
        theta = a * theta + b * power_w
        if k % 1000 == 0:
            closed = power_w * 4.0 / 100.0 * (1 - math.exp(-k * PERIOD_S / 4.0))
            assert theta == pytest.approx(closed, rel=1e-9)


def test_temperatures_rise_with_the_friction_power_and_relax_with_their_time_constants():
    cfg = rig(specimen_heat_capacity_j_per_k=10.0)
    plant = SimulatedRig(cfg)
    th, radius = cfg.thermal, cfg.disk.track_radius_m
    force_n, rpm = 200.0, 60.0
    states = heat(plant, 2500, force_n, rpm)  # 5 s
    truth, v = states[-1]
    assert v == pytest.approx(rpm * RPM_TO_RAD_S * radius, rel=0.02)
    mu = abs(truth.tangential_force_n) / truth.normal_force_n
    power_w = mu * truth.normal_force_n * v
    assert truth.normal_force_n == pytest.approx(force_n, rel=0.01)
    assert power_w == pytest.approx(cfg.friction_pair.mu_coulomb * force_n * v, rel=0.02)
    t = 2500 * PERIOD_S
    for rise, share, tau, cap in (
            (truth.specimen_temp_c, th.partition_specimen, th.specimen_time_constant_s,
             th.specimen_heat_capacity_j_per_k),
            (truth.disk_temp_c, 1 - th.partition_specimen, th.disk_time_constant_s,
             th.disk_heat_capacity_j_per_k)):
        closed = share * power_w * tau / cap * (1 - math.exp(-t / tau))
        assert rise - th.ambient_temp_c == pytest.approx(closed, rel=0.01)
    assert truth.specimen_temp_c - th.ambient_temp_c > 5.0  # a real rise, 6.2 K here
    # lifted and stopped: no power, every body relaxes by its own time constant
    hot = truth
    for _ in range(1500):  # 3 s
        plant.state[:2] = 0.0
        from tribo.controller.sim.plant import D_SPEED, V_ANGLE
        plant.state[V_ANGLE] = 0.0
        plant.state[D_SPEED] = 0.0
        plant.advance(0.0, 0.0)
    cool = plant.truth()
    assert cool.normal_force_n == 0.0
    for before, after, tau in ((hot.specimen_temp_c, cool.specimen_temp_c,
                                th.specimen_time_constant_s),
                               (hot.disk_temp_c, cool.disk_temp_c, th.disk_time_constant_s)):
        ratio = (after - th.ambient_temp_c) / (before - th.ambient_temp_c)
        assert ratio == pytest.approx(math.exp(-3.0 / tau), rel=1e-6)
    # the load cell follows its share of the specimen's rise, slower: warmer than ambient,
    # below its share of the specimen
    assert th.ambient_temp_c < cool.load_cell_temp_c
    assert cool.load_cell_temp_c - th.ambient_temp_c < th.load_cell_coupling * (
        hot.specimen_temp_c - th.ambient_temp_c)


def test_the_pin_wears_by_archard_and_the_gap_grows_by_it():
    cfg = rig(specimen_time_constant_s=1e6)
    plant = SimulatedRig(cfg)
    force_n, rpm = 300.0, 120.0
    states = heat(plant, 5000, force_n, rpm)  # 10 s
    fp = cfg.friction_pair
    work = sum(t.normal_force_n * v * PERIOD_S for t, v in states)  # F s, N m
    expected_mm = fp.specific_wear_rate_mm3_per_n_m * work / fp.pin_contact_area_mm2
    assert states[-1][0].wear_depth_m * MM_PER_M == pytest.approx(expected_mm, rel=1e-3)
    assert states[-1][0].normal_force_n == pytest.approx(force_n, rel=0.01)
    assert expected_mm > 0.005  # 5 um: well above the encoder's resolution


def test_without_wear_or_fade_the_friction_is_the_stribeck_curves():
    cfg = RigConfig(friction_pair={"specific_wear_rate_mm3_per_n_m": 0.0}, disk={"profile_um": []})
    plant = SimulatedRig(cfg)
    truth = heat(plant, 500, 100.0, 30.0)[-1][0]
    assert truth.wear_depth_m == 0.0
    from tribo.controller.stribeck import mu_scalar
    fp = cfg.friction_pair
    v = 30.0 * RPM_TO_RAD_S * cfg.disk.track_radius_m
    mu = mu_scalar(v, fp.mu_static, fp.mu_coulomb, fp.stribeck_speed_m_s, fp.exponent,
                   fp.mu_viscous_s_per_m)
    assert abs(truth.tangential_force_n) / truth.normal_force_n == pytest.approx(mu, rel=1e-12)


def test_a_fading_pair_loses_friction_as_the_specimen_heats():
    cfg = RigConfig(friction_pair={"fade_per_k": 0.01},
                    thermal={"specimen_heat_capacity_j_per_k": 2.0})
    plant = SimulatedRig(cfg)
    states = heat(plant, 5000, 300.0, 120.0)
    first, last = states[10][0], states[-1][0]
    mu_first = abs(first.tangential_force_n) / first.normal_force_n
    mu_last = abs(last.tangential_force_n) / last.normal_force_n
    rise = last.specimen_temp_c - cfg.thermal.ambient_temp_c
    assert rise > 10.0
    # mu of the last period was set by the temperature at its start
    assert mu_last / mu_first == pytest.approx(max(0.2, 1 - 0.01 * rise), abs=0.01)


def test_thermocouples_lag_and_flicker_and_the_cell_drifts_with_its_heat():
    cfg = rig(thermocouple_lag_s=0.5, thermocouple_noise_c=0.05, normal_drift_n_per_k=2.0,
              load_cell_time_constant_s=0.5, load_cell_coupling=1.0,
              specimen_time_constant_s=1e6, specimen_heat_capacity_j_per_k=5.0)
    plant = SimulatedRig(cfg)
    sensors = SensorSuite(cfg, seed=3)
    readings, truths = [], []
    for _ in range(3000):
        pressed_and_turning(plant, 200.0, 60.0)
        reading = sensors.read(plant)
        readings.append((reading.specimen_temp_c, reading.normal_force_n))
        truths.append(plant.truth())
        plant.advance(0.0, 0.0)
    temps = np.array([r[0] for r in readings])
    true = np.array([t.specimen_temp_c for t in truths])
    # a ramp read through a 0.5 s lag: behind by slope x lag, within the noise
    slope = (true[-1] - true[-1001]) / 2.0
    assert slope > 1.0
    lagging = true[-1000:] - temps[-1000:]
    assert np.mean(lagging) == pytest.approx(slope * 0.5, rel=0.05)
    assert np.std(np.diff(temps[-1000:])) == pytest.approx(0.05 * math.sqrt(2), rel=0.1)
    # the load cell at its share of the rise: its normal channel moved by the drift
    lc_rise = np.array([t.load_cell_temp_c for t in truths]) - cfg.thermal.ambient_temp_c
    force_err = np.array([r[1] for r in readings]) - [t.normal_force_n for t in truths]
    assert lc_rise[-1] > 5.0
    drift = force_err[-1000:] - cfg.load_cell.normal_offset_n
    assert np.mean(drift) == pytest.approx(2.0 * np.mean(lc_rise[-1000:]), abs=0.05)
