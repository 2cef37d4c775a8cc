"""Encoders and load cell (controller.sim.sensors): what the controllers are allowed to see."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.sim.plant import D_ANGLE, NORMAL, TANGENTIAL, V_ANGLE, SimulatedRig
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.controller.sim.sensors import SensorSuite, read_encoder

QUIET = {"interlocks": {"load_cell_frozen_periods": 0}}
"""A noise-free load cell needs the frozen-cell interlock off (it would read as stuck)."""

T = 0.002


def state_of(plant: SimulatedRig) -> np.ndarray:
    """The plant's state vector (public `state`; `_state` in earlier versions)."""
    return plant.state if hasattr(plant, "state") else plant._state


def fake_plant(normal=0.0, tangential=0.0, vertical_angle=0.0, disk_motor_angle=0.0):
    """A plant showing the given true forces and angles (set, not simulated)."""
    plant = SimulatedRig(RigConfig())
    s = state_of(plant)
    s[NORMAL], s[TANGENTIAL], s[V_ANGLE], s[D_ANGLE] = (
        normal, tangential, vertical_angle, disk_motor_angle)
    return plant


def encoder(counts_per_rev: float):
    """read(true_angle) -> (counts, angle, speed), keeping the counts between reads as the
    sensor suite does."""
    step = 2 * math.pi / counts_per_rev
    previous = [0.0]

    def read(true_angle_rad: float) -> tuple[int, float, float]:
        counts, angle, speed = read_encoder(true_angle_rad, step, previous[0], T)
        previous[0] = float(counts)
        return counts, angle, speed

    return read


# ------------------------------------------------------------------ encoder


@pytest.mark.parametrize("counts_per_rev", [2e6, 5e6, 1000.0])
def test_encoder_angle_is_a_whole_count_at_or_below_the_truth(counts_per_rev):
    step = 2 * math.pi / counts_per_rev
    read = encoder(counts_per_rev)
    rng = np.random.default_rng(3)
    for truth in rng.uniform(-200.0, 200.0, 2000):
        counts, angle, _ = read(float(truth))
        assert angle == counts * step
        assert isinstance(counts, int)
        below = truth - angle
        assert -1e-12 * abs(truth) <= below < step * (1 + 1e-9)


def test_encoder_quantisation_is_visible():
    read = encoder(1000.0)  # 6.28 mrad a count
    step = 2 * math.pi / 1000
    counts, angle, _ = read(2.5 * step)
    assert counts == 2 and angle == pytest.approx(2 * step, rel=1e-15)
    assert read(-0.5 * step)[0] == -1  # floor, not truncation towards zero
    assert read(0.999 * step)[0] == 0


def test_encoder_speed_is_the_count_difference_over_the_period():
    counts_per_rev = 2e6
    step = 2 * math.pi / counts_per_rev
    read = encoder(counts_per_rev)
    c0, _, _ = read(1.0)
    counts, _, speed = read(1.0 + 50.0 * T)  # 50 rad/s for one period
    assert speed == (counts - c0) * step / T
    assert speed == pytest.approx(50.0, abs=step / T)  # one count: 1.6 mrad/s
    # a constant speed well below one count per period reads 0 or one count per period
    read2 = encoder(1000.0)
    seen = set()
    for k in range(1000):
        speed2 = read2(k * 0.1 * T)[2]  # 0.1 rad/s = 0.032 counts per period
        seen.add(round(speed2 * T / (2 * math.pi / 1000)))
    assert seen == {0, 1}
    # a standing encoder reads exactly zero speed
    assert read(1.0 + 50.0 * T)[2] == 0.0


def test_suite_encoders_follow_the_plant():
    rig = RigConfig()
    plant = SimulatedRig(rig)
    sensors = SensorSuite(rig, seed=1)
    sensors.read(plant)
    state_of(plant)[V_ANGLE] = 0.3
    state_of(plant)[D_ANGLE] = 3.0 * 2.0  # disk at 2 rad (belt 3)
    plant.advance(0.0, 0.0)  # both at rest: the state stays put
    m = sensors.read(plant)
    v_step = 2 * math.pi / 2e6
    d_step = 2 * math.pi / 5e6
    m_step = 2 * math.pi / 2e6
    assert 0.0 <= 0.3 - m.vertical_angle_rad < v_step
    assert m.vertical_speed_rad_s == pytest.approx(0.3 / T, abs=v_step / T)
    assert 0.0 <= 2.0 - m.disk_angle_rad < d_step * (1 + 1e-9)
    assert m.disk_speed_rad_s == pytest.approx(2.0 / T, abs=d_step / T)
    assert m.disk_motor_speed_rad_s == pytest.approx(6.0 / T, abs=m_step / T)
    m = sensors.read(plant)
    assert (m.vertical_speed_rad_s, m.disk_speed_rad_s, m.disk_motor_speed_rad_s) == (0, 0, 0)


def test_disk_encoders_read_a_turning_disk():
    rig = RigConfig()
    plant = SimulatedRig(rig)
    sensors = SensorSuite(rig, seed=1)
    for _ in range(200):
        plant.advance(0.0, 3.0)
        m = sensors.read(plant)
    w_motor = plant.disk_motor_speed_rad_s
    # the difference quotient is the mean speed over the last period (T/2 lag)
    assert m.disk_motor_speed_rad_s == pytest.approx(w_motor, rel=0.01)
    assert m.disk_speed_rad_s == pytest.approx(w_motor / 3.0, rel=0.01)
    assert m.disk_angle_rad == pytest.approx(plant.disk_motor_angle_rad / 3.0, abs=2e-6)


# ------------------------------------------------------------------ load cell


def test_load_cell_noise_statistics():
    rig = RigConfig()  # 0.3 N RMS on each channel
    sensors = SensorSuite(rig, seed=12345)
    plant = fake_plant(normal=150.0, tangential=-40.0)
    n = 20_000  # crosses several of the suite's 8192-draw blocks
    fn = np.empty(n)
    ft = np.empty(n)
    for k in range(n):
        m = sensors.read(plant)
        # less the channels' zero offsets (+0.6 N and -0.4 N: what a tare measures)
        fn[k] = m.normal_force_n - 150.0 - rig.load_cell.normal_offset_n
        ft[k] = m.tangential_force_n + 40.0 - rig.load_cell.tangential_offset_n
    for e in (fn, ft):
        assert abs(e.mean()) < 0.02
        assert math.sqrt(np.mean(e**2)) == pytest.approx(0.3, rel=0.10)
        assert np.abs(e).max() < 0.3 * 6  # Gaussian, not a few wild values
    # the channels are independent, and the noise is white
    assert abs(np.corrcoef(fn, ft)[0, 1]) < 0.05
    assert abs(np.corrcoef(fn[:-1], fn[1:])[0, 1]) < 0.05


def test_zero_noise_reads_the_true_forces():
    rig = load_rig({**QUIET, "load_cell": {"noise_n": 0, "normal_offset_n": 0.0,
                                  "tangential_offset_n": 0.0}})
    sensors = SensorSuite(rig, seed=0)
    m = sensors.read(fake_plant(normal=123.456, tangential=-7.5))
    assert (m.normal_force_n, m.tangential_force_n) == (123.456, -7.5)


@pytest.mark.parametrize(
    ("normal", "tangential", "expected"),
    [
        (5000.0, 1000.0, (2000.0, 600.0)),
        (-5000.0, -1000.0, (-2000.0, -600.0)),
        (1999.0, 599.0, (1999.0, 599.0)),
    ],
)
def test_readings_clip_at_the_ranges(normal, tangential, expected):
    rig = load_rig({**QUIET, "load_cell": {"noise_n": 0, "normal_offset_n": 0.0,
                                  "tangential_offset_n": 0.0}})
    m = SensorSuite(rig, seed=0).read(fake_plant(normal, tangential))
    assert (m.normal_force_n, m.tangential_force_n) == expected


def test_noisy_readings_never_leave_the_range():
    rig = load_rig({"load_cell": {"noise_n": 50.0, "normal_range_n": 1000.0,
                                  "tangential_range_n": 300.0}})
    sensors = SensorSuite(rig, seed=4)
    plant = fake_plant(normal=990.0, tangential=-295.0)
    fn, ft = [], []
    for _ in range(2000):
        m = sensors.read(plant)
        fn.append(m.normal_force_n)
        ft.append(m.tangential_force_n)
    assert max(fn) == 1000.0 and min(ft) == -300.0  # clipped, and often
    assert min(fn) < 990.0 and max(ft) > -295.0  # but the noise is there below the range
    assert max(ft) <= 300.0


def _readings(seed: int, n: int = 500) -> list[tuple[float, float]]:
    sensors = SensorSuite(RigConfig(), seed=seed)
    plant = fake_plant(normal=100.0, tangential=10.0)
    out = []
    for _ in range(n):
        m = sensors.read(plant)
        out.append((m.normal_force_n, m.tangential_force_n))
    return out


def test_same_seed_same_readings_different_seed_different():
    a = _readings(42)
    assert a == _readings(42)
    b = _readings(43)
    assert sum(x != y for x, y in zip(a, b, strict=True)) == len(a)


def test_compiled_sensor_kernel_matches_its_source():
    """The compiled reading (numba, cache=True) must agree with its Python source; the cache
    does not see edits elsewhere (e.g. the plant's state indices it reads)."""
    from tribo.controller.sim import sensors as sensors_module

    measure = getattr(sensors_module, "measure", None)
    rig = RigConfig()
    if measure is None or not hasattr(SensorSuite(rig, seed=0), "_cfg"):
        pytest.skip("this sensors module has no compiled kernel")
    plant = fake_plant(normal=321.0, tangential=-12.0, vertical_angle=2.7, disk_motor_angle=9.1)
    a, b = SensorSuite(rig, seed=9), SensorSuite(rig, seed=9)
    counts, lag = np.zeros(3), np.zeros(3)
    state = state_of(plant)
    out = measure.py_func(state, a._cfg, counts, a._noise, lag, a._temp_noise, 0)
    m = b.read(plant)
    expected = [m.normal_force_n, m.tangential_force_n, m.vertical_angle_rad,
                m.vertical_speed_rad_s, m.disk_motor_angle_rad, m.disk_motor_speed_rad_s,
                m.disk_angle_rad, m.disk_speed_rad_s, m.specimen_temp_c, m.disk_temp_c,
                m.load_cell_temp_c]
    assert list(out) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert m.disk_motor_angle_rad == pytest.approx(9.1, abs=2 * math.pi / 2e6)
    assert m.normal_force_n == pytest.approx(321.0, abs=2.0)


def test_the_engines_one_call_period_is_advance_then_read_bit_for_bit():
    """The engine advances the plant and takes the next readings in one compiled call; it
    must give exactly what plant.advance() then read() give."""
    rig = RigConfig()
    fused, separate = (SimulatedRig(rig), SensorSuite(rig, seed=5)), (
        SimulatedRig(rig), SensorSuite(rig, seed=5))
    rng = np.random.default_rng(2)
    torques = np.column_stack([0.3 + 0.2 * rng.standard_normal(3000),  # lowers into contact
                               10.0 * np.sin(np.arange(3000) / 200.0)])  # the disk reverses
    peak = 0.0
    for v, d in torques.tolist():
        plant, sensors = fused
        readings = sensors.advance_and_sample(plant, v, d)
        m = sensors.publish(readings)
        plant2, sensors2 = separate
        plant2.advance(v, d)
        m2 = sensors2.read(plant2)
        assert m == m2
        assert state_of(plant).tobytes() == state_of(plant2).tobytes()
        peak = max(peak, plant.normal_force_n)
    assert peak > 100.0  # the specimen was pressed onto the turning disk
