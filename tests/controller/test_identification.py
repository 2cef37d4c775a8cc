"""The identification math alone (`controller.identification`): synthetic start and stop
curves of a known drive, a synthetic loading curve, and the model a run's records give."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.identification import (
    SpeedCurve,
    downsample,
    fit_loading_curve,
    identify_drive,
    initial_delay,
    measured_from_steps,
)
from tribo.controller.model import MeasuredParameters

PERIOD_S = 0.002


def drive_curves(inertia: float, coulomb: float, viscous: float, lag: float, torque: float,
                 low: float, high: float, noise: float = 0.0, seed: int = 0
                 ) -> tuple[SpeedCurve, SpeedCurve]:
    """A drive (first-order torque lag, Coulomb friction that sticks at rest, viscous
    friction) started by a torque step at t = 0 until 1.05 high, then coasting below
    0.95 low, integrated at T/200; its speed measured as the angle's difference over each
    period T, plus white noise."""
    h = PERIOD_S / 200
    rng = np.random.default_rng(seed)
    m = w = angle = 0.0
    ref = torque
    samples: list[list[tuple[float, float]]] = [[(0.0, 0.0)], []]
    phase, t0, last_angle, k = 0, 0.0, 0.0, 0
    while True:
        for _ in range(200):
            m += (ref - m) * (1 - math.exp(-h / lag))
            net = m - viscous * w
            if w == 0.0 and abs(net) <= coulomb:
                continue
            w_new = w + h * (net - math.copysign(coulomb, w if w else net)) / inertia
            if w > 0.0 and w_new < 0.0:
                w_new = 0.0
            angle += 0.5 * (w + w_new) * h
            w = w_new
        k += 1
        t = k * PERIOD_S
        measured = (angle - last_angle) / PERIOD_S + noise * rng.standard_normal()
        last_angle = angle
        samples[phase].append((t - t0, measured))
        if phase == 0 and measured > 1.05 * high:
            phase, t0, ref = 1, t, 0.0
            samples[1].append((0.0, measured))
        elif phase == 1 and measured < 0.95 * low or t > 60.0:
            break
    start, stop = (np.array(s) for s in samples)
    return (SpeedCurve(start[:, 0], start[:, 1], torque), SpeedCurve(stop[:, 0], stop[:, 1], 0.0))


@pytest.mark.parametrize("inertia, coulomb, viscous, lag, torque, low, high", [
    (2e-4, 0.05, 1e-5, 0.002, 0.2, 10.0, 100.0),  # the reference vertical drive
    (8e-3, 0.1, 2e-4, 0.002, 2.0, 5.0, 30.0),  # the reference disk drive
    (1e-4, 0.1, 0.0, 0.004, 0.2, 10.0, 100.0),  # half the torque held by friction at first
    (1.6e-2, 0.05, 5e-4, 0.001, 2.0, 5.0, 30.0),
])
def test_recovers_a_known_drive(inertia, coulomb, viscous, lag, torque, low, high):
    start, stop = drive_curves(inertia, coulomb, viscous, lag, torque, low, high)
    result = identify_drive([start], [stop], (low, high), PERIOD_S, lag_guess_s=0.002)
    print(f"\nJ {result.inertia_kgm2:.5g} M_c {result.coulomb_torque_nm:.5g} b "
          f"{result.viscous_nm_s_per_rad:.3g} T_m {result.torque_lag_s * 1e3:.3f} ms delay "
          f"{result.initial_delay_s * 1e3:.3f} ms")
    assert result.inertia_kgm2 == pytest.approx(inertia, rel=0.005)
    assert result.coulomb_torque_nm == pytest.approx(coulomb, rel=0.01)
    assert result.viscous_nm_s_per_rad == pytest.approx(viscous, abs=0.05 * viscous + 5e-6)
    assert result.torque_lag_s == pytest.approx(lag, abs=1e-4)
    # the delay is T/2 + T_m (1 - ln(1 - M_c/M)): the stuck start lengthens it
    expected_delay = PERIOD_S / 2 + lag * (1 - math.log(1 - coulomb / torque))
    assert result.initial_delay_s == pytest.approx(expected_delay, abs=1e-4)
    assert result.inertia_spread_pct < 0.5


def test_noise_averages_out_over_repeats():
    curves = [drive_curves(8e-3, 0.1, 2e-4, 0.002, 2.0, 5.0, 30.0, noise=0.02, seed=s)
              for s in range(3)]
    result = identify_drive([c[0] for c in curves], [c[1] for c in curves], (5.0, 30.0),
                            PERIOD_S, 0.002)
    assert result.cycles == 3
    assert result.inertia_kgm2 == pytest.approx(8e-3, rel=0.02)
    assert result.coulomb_torque_nm == pytest.approx(0.1, rel=0.05)
    assert result.torque_lag_s == pytest.approx(0.002, abs=5e-4)
    assert result.start_fit_rms_rad_s == pytest.approx(0.02, rel=0.3)


def test_a_curve_short_of_the_range_is_refused_saying_what_to_change():
    start, stop = drive_curves(2e-4, 0.05, 1e-5, 0.002, 0.2, 10.0, 100.0)
    short = SpeedCurve(stop.time_s[:5], stop.speed_rad_s[:5], 0.0)
    with pytest.raises(ValueError, match="widen speed_range_rad_s or lower torque_nm"):
        identify_drive([start], [short], (10.0, 100.0), PERIOD_S, 0.002)
    with pytest.raises(ValueError, match="as many stop curves"):
        identify_drive([start], [], (10.0, 100.0), PERIOD_S, 0.002)


def test_initial_delay_of_the_paper():
    """Fig. 10: about 3 ms of delay, T/2 of it the speed measurement's: T_m about 2 ms."""
    start, _ = drive_curves(2e-4, 0.002, 0.0, 0.002, 0.2, 10.0, 100.0)
    delay, lag, (slope, _) = initial_delay(start, PERIOD_S, 0.002, 0.002)
    assert delay == pytest.approx(0.003, abs=5e-5)
    assert lag == pytest.approx(0.002, abs=5e-5)
    assert slope == pytest.approx(0.198 / 2e-4, rel=1e-3)


def test_drive_plot_is_json_ready_and_short():
    start, stop = drive_curves(8e-3, 0.1, 2e-4, 0.002, 2.0, 5.0, 30.0)
    plot = identify_drive([start], [stop], (5.0, 30.0), PERIOD_S, 0.002).plot
    assert len(stop.time_s) > 200 and len(plot["stop_time_s"]) == 200
    assert all(isinstance(x, float) and math.isfinite(x) for v in plot.values() for x in v)
    for a, b in (("start_time_s", "start_speed_rad_s"), ("stop_fit_time_s",
                                                         "stop_fit_speed_rad_s"),
                 ("friction_speed_rad_s", "friction_torque_nm"),
                 ("delay_fit_time_s", "delay_fit_speed_rad_s")):
        assert len(plot[a]) == len(plot[b]), a


def test_downsample_keeps_the_ends():
    values = np.arange(1001.0)
    out = downsample(values, 100)
    assert len(out) == 100 and out[0] == 0.0 and out[-1] == 1000.0
    assert downsample([1, 2]) == [1.0, 2.0]


# --------------------------------------------------------------------------- loading curve


def test_loading_curve_slope_is_the_stiffness_whatever_the_damping_offset():
    c, v_damping_n = 1e7, 2.0
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 2e-5, 500)
    load = c * x + v_damping_n + 0.3 * rng.standard_normal(x.size)
    unload = c * x[::-1] - v_damping_n + 0.3 * rng.standard_normal(x.size)
    fit = fit_loading_curve(x, load, x[::-1], unload, (100.0, 190.0))
    assert fit.stiffness_n_per_m == pytest.approx(c, rel=0.005)
    assert fit.residual_rms_n == pytest.approx(0.3, rel=0.2)
    assert fit.figures()["effective_stiffness_n_per_m"] == fit.stiffness_n_per_m
    assert len(fit.plot["loading_fit_travel_mm"]) == 2
    with pytest.raises(ValueError, match="lower speed_mm_s"):
        fit_loading_curve(x[:3], load[:3], x, unload, (100.0, 190.0))


# --------------------------------------------------------------------------- the model


BASE = MeasuredParameters.nominal(suspension_fitted=False)
DRIVE = {"identified": True, "inertia_kgm2": 3e-4, "torque_lag_s": 0.0025,
         "coulomb_torque_nm": 0.07, "viscous_nm_s_per_rad": -1e-7}


def test_measured_from_steps_takes_each_value_from_its_step():
    steps = [
        {"type": "tare", "figures": {"identified": True, "normal_offset_n": 0.61,
                                     "tangential_offset_n": -0.39}},
        {"type": "identify_drive", "figures": {**DRIVE, "axis": "vertical"}},
        {"type": "identify_drive", "figures": {**DRIVE, "axis": "disk", "inertia_kgm2": 9e-3}},
        {"type": "touchdown", "figures": {"force_ref_n": 50.0}},
        {"type": "loading_curve", "figures": {"identified": True, "suspension_fitted": True,
                                              "effective_stiffness_n_per_m": 9.9e4}},
        {"type": "safe_stop", "figures": {}},
    ]
    m = measured_from_steps(steps, BASE)
    assert m is not None and m.source == "identified"
    assert m.vertical.inertia_kgm2 == 3e-4 and m.vertical.torque_lag_s == 0.0025
    assert m.vertical.viscous_nm_s_per_rad == 0.0  # a fit's -1e-7 is no friction at all
    assert m.disk.inertia_kgm2 == 9e-3 and m.disk.coulomb_torque_nm == 0.07
    assert m.vertical.effective_stiffness_n_per_m == 9.9e4 and m.suspension.fitted is True
    assert (m.load_cell.normal_offset_n, m.load_cell.tangential_offset_n) == (0.61, -0.39)


def test_what_a_run_did_not_measure_is_kept_from_the_base():
    steps = [{"type": "identify_drive", "figures": {**DRIVE, "axis": "disk"}}]
    m = measured_from_steps(steps, BASE)
    assert m.vertical == BASE.vertical and m.load_cell == BASE.load_cell
    assert m.suspension == BASE.suspension
    assert m.disk.inertia_kgm2 == 3e-4


@pytest.mark.parametrize("steps", [
    [],
    [{"type": "touchdown", "figures": {}}],
    [{"type": "identify_drive", "figures": {**DRIVE, "axis": "disk", "identified": False}}],
    [{"type": "identify_drive", "figures": {**DRIVE, "axis": "disk"}, "error": "aborted"}],
    [{"type": "identify_drive", "figures": {**DRIVE, "axis": "disk", "inertia_kgm2": None}}],
    [{"type": "identify_drive", "figures": {**DRIVE, "axis": "disk",
                                            "inertia_kgm2": float("nan")}}],
    [{"type": "tare", "figures": {"identified": True, "normal_offset_n": 0.5}}],
    [{"type": "tare", "figures": {"identified": True, "normal_offset_n": 0.5,
                                  "tangential_offset_n": 0.1}}],  # a tare commissions nothing
    [{"type": "loading_curve", "figures": {"identified": False,
                                           "effective_stiffness_n_per_m": 1e7}}],
])
def test_no_completed_identification_gives_none(steps):
    assert measured_from_steps(steps, BASE) is None


def test_a_value_outside_the_model_ranges_is_refused():
    steps = [{"type": "identify_drive", "figures": {**DRIVE, "axis": "disk",
                                                    "inertia_kgm2": 50.0}}]
    with pytest.raises(ValueError, match="inertia_kgm2"):
        measured_from_steps(steps, BASE)
