"""The servo drive sub-step (controller.sim.drive) against closed forms written out here."""

from __future__ import annotations

import math

import pytest

from tribo.controller.sim.drive import drive_substep, lag_coefficients

# reference rig vertical drive (docs/reference-rig.md), restated so the tests stand alone
J = 2e-4  # kg m^2
TAU = 0.002  # torque lag T_m, s
MC = 0.05  # Coulomb torque, N m
H = 0.002 / 8  # plant sub-step, s
DECAY, MEAN = lag_coefficients(TAU, H)


def step(torque, ref, speed, angle, *, load=0.0, coulomb=MC, inertia=J, viscous=0.0, h=H):
    decay, mean = lag_coefficients(TAU, h)
    return drive_substep(
        float(torque), float(ref), float(speed), float(angle), float(load), float(coulomb),
        float(inertia), float(viscous), decay, mean, float(h),
    )


def analytic_speed(t: float, m: float, mc: float, inertia: float, tau: float) -> float:
    """Speed of a drive starting at rest, torque 0, reference m > mc applied at t = 0.

    Stuck until the lagged torque m (1 - exp(-t/tau)) reaches mc at t0, then
    J dw/dt = m (1 - exp(-t/tau)) - mc, no viscous friction.
    """
    t0 = -tau * math.log(1.0 - mc / m)
    if t <= t0:
        return 0.0
    return ((m - mc) * (t - t0) - m * tau * (math.exp(-t0 / tau) - math.exp(-t / tau))) / inertia


# ------------------------------------------------------------------ torque loop lag


def test_lag_coefficients_are_the_exact_first_order_update():
    decay, mean = lag_coefficients(0.002, 0.0005)
    assert decay == pytest.approx(math.exp(-0.25), rel=1e-15)
    # mean of 1 - exp(-t/tau) over [0, h] is 1 - (tau/h)(1 - exp(-h/tau)): mean factor
    assert mean == pytest.approx(4.0 * (1.0 - math.exp(-0.25)), rel=1e-15)
    # for a sub-step much shorter than the lag the mean is the midpoint value
    _, fine = lag_coefficients(1.0, 1e-3)
    assert fine == pytest.approx(1.0 - 0.5e-3, abs=2e-7)


def test_torque_reaches_63_2_percent_after_one_time_constant():
    torque = 0.0
    for _ in range(round(TAU / H)):  # exactly one time constant
        # huge Coulomb friction: the drive stays stuck, only the torque loop is tested
        torque, speed, angle, _ = step(torque, 1.0, 0.0, 0.0, coulomb=100.0)
        assert speed == 0.0 and angle == 0.0
    assert torque == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    assert torque == pytest.approx(0.632, abs=5e-4)


def test_torque_lag_is_independent_of_the_sub_step():
    """Exact integration: 1 step of 2 ms and 16 steps of 125 us give the same torque."""
    coarse, *_ = step(0.2, -0.7, 0.0, 0.0, coulomb=100.0, h=0.002)
    fine = 0.2
    for _ in range(16):
        fine, *_ = step(fine, -0.7, 0.0, 0.0, coulomb=100.0, h=0.002 / 16)
    assert fine == pytest.approx(coarse, rel=1e-12)
    assert coarse == pytest.approx(-0.7 + 0.9 * math.exp(-1.0), rel=1e-12)


def test_stuck_torque_is_the_sub_step_mean_of_the_lagged_torque():
    _, _, _, stuck = step(0.0, 1.0, 0.0, 0.0, coulomb=100.0)
    expected_mean = 1.0 - TAU / H * (1.0 - math.exp(-H / TAU))  # mean of 1 - e^(-t/tau)
    assert stuck == pytest.approx(expected_mean, rel=1e-12)


# ------------------------------------------------------------------ stiction


@pytest.mark.parametrize("torque", [0.0, 0.03, -0.049, 0.05, -0.05])
def test_torque_within_coulomb_friction_leaves_the_drive_at_rest_exactly(torque):
    t, angle = torque, 1.234
    for _ in range(200):
        t, speed, new_angle, stuck = step(t, torque, 0.0, angle)
        assert speed == 0.0
        assert new_angle == angle  # bit-exact: no creep
        assert stuck == pytest.approx(torque, abs=1e-15)


def test_stuck_torque_is_the_net_of_motor_and_load_torque():
    t, speed, angle, stuck = step(0.06, 0.06, 0.0, -2.0, load=0.03)
    assert (speed, angle) == (0.0, -2.0)
    assert stuck == pytest.approx(0.03, abs=1e-15)
    # a load alone (motor torque 0) that the friction can hold is held too
    _, speed, angle, stuck = step(0.0, 0.0, 0.0, 0.5, load=-0.04)
    assert (speed, angle, stuck) == (0.0, 0.5, pytest.approx(0.04, abs=1e-15))


def test_load_beyond_the_friction_drives_the_drive_backwards():
    _, speed, angle, stuck = step(0.0, 0.0, 0.0, 0.0, load=0.15)
    assert stuck == 0.0
    assert speed == pytest.approx(-H * (0.15 - MC) / J, rel=1e-12)
    assert angle == pytest.approx(0.5 * speed * H, rel=1e-12)


def test_break_away_just_above_the_friction():
    _, speed, angle, stuck = step(0.051, 0.051, 0.0, 0.0)
    assert stuck == 0.0
    assert speed == pytest.approx(H * 0.001 / J, rel=1e-9)
    assert angle == pytest.approx(0.5 * speed * H, rel=1e-12)


# ------------------------------------------------------------------ acceleration


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_acceleration_after_the_lag_matches_the_analytic_response(sign):
    m = 0.5 * sign
    torque = speed = angle = 0.0
    speeds = []
    for _ in range(160):  # 40 ms = 20 torque lags
        torque, speed, angle, _ = step(torque, m, speed, angle)
        speeds.append(speed)
    t_end = 160 * H
    expected = sign * analytic_speed(t_end, 0.5, MC, J, TAU)
    # (M - Mc)(t - t0) / J less the lag's M tau (1 - Mc/M) / J: 89.5 - 4.5 rad/s
    assert expected == pytest.approx(sign * 85.03, rel=1e-3)
    assert speed == pytest.approx(expected, rel=0.01)
    # late acceleration is (M - Mc) / J = 2250 rad/s^2
    accel = (speeds[-1] - speeds[-41]) / (40 * H)
    assert accel == pytest.approx(sign * (0.5 - MC) / J, rel=0.01)
    # the angle is the integral of the speed
    t = [(k + 1) * H for k in range(160)]
    expected_angle = sum(
        0.5 * (analytic_speed(a - H, 0.5, MC, J, TAU) + analytic_speed(a, 0.5, MC, J, TAU)) * H
        for a in t
    )
    assert angle == pytest.approx(sign * expected_angle, rel=0.01)


def test_whole_response_follows_the_analytic_lag_response():
    torque = speed = angle = 0.0
    for k in range(1, 161):
        torque, speed, angle, _ = step(torque, 0.5, speed, angle)
        if k >= 8:  # beyond one lag the speed is large enough for a relative check
            assert speed == pytest.approx(analytic_speed(k * H, 0.5, MC, J, TAU), rel=0.01)


def test_viscous_friction_gives_the_steady_speed():
    viscous = 1e-2  # mechanical time constant J / viscous = 20 ms
    torque, speed, angle = 0.5, 0.0, 0.0
    for _ in range(round(0.5 / H)):  # 25 time constants
        torque, speed, angle, _ = step(torque, 0.5, speed, angle, viscous=viscous)
    assert speed == pytest.approx((0.5 - MC) / viscous, rel=1e-4)


# ------------------------------------------------------------------ stopping


@pytest.mark.parametrize("v0", [10.0, -10.0])
def test_coasting_drive_stops_at_exactly_zero_without_chatter(v0):
    torque, speed, angle = 0.0, v0, 0.0
    decel = MC / J  # 250 rad/s^2
    stop_k = None
    for k in range(1, 2001):
        torque, speed, angle, stuck = step(torque, 0.0, speed, angle)
        if stop_k is None:
            assert speed * v0 >= 0.0  # never reverses
            if speed == 0.0:
                stop_k, stop_angle = k, angle
        else:
            assert speed == 0.0  # stays exactly at rest: no chatter about zero
            assert angle == stop_angle
            assert stuck == 0.0  # nothing left to hold
    assert stop_k is not None
    assert stop_k * H == pytest.approx(abs(v0) / decel, abs=1.01 * H)  # 40 ms
    # constant deceleration, the stop located within its sub-step: the distance is exact
    assert stop_angle == pytest.approx(v0 * abs(v0) / (2.0 * decel), rel=1e-9)  # 0.2 rad


def test_stopped_drive_reports_the_torque_it_holds():
    # decelerates through zero under a torque the friction can hold: stuck, holding it
    _, speed, _, stuck = step(-0.03, -0.03, 1e-3, 0.0)
    assert speed == 0.0
    assert stuck == pytest.approx(-0.03, abs=1e-15)


def test_reversal_under_a_torque_beyond_the_friction_does_not_dwell_at_zero():
    """Regression: the drive used to stop for the rest of the sub-step at every reversal
    (one sub-step of dwell, stuck torque beyond the friction limit reported)."""
    v0 = 1e-3  # rad/s, moving forward, about to be reversed by -1 N m
    torque, speed, angle, stuck = step(-1.0, -1.0, v0, 0.0)
    t_stop = v0 * J / (1.0 + MC)  # decelerating with motor and friction together
    expected = -(H - t_stop) * (1.0 - MC) / J  # then accelerating backwards: -1.19 rad/s
    assert speed == pytest.approx(expected, rel=1e-9)
    assert stuck == 0.0
    assert abs(stuck) <= MC
    # forwards 0.5 v0 t_stop, then backwards 0.5 |speed| (h - t_stop)
    assert angle == pytest.approx(0.5 * v0 * t_stop + 0.5 * expected * (H - t_stop), rel=1e-9)


@pytest.mark.parametrize("v0", [0.1, -0.1])
def test_frictionless_reversal_is_a_smooth_turn(v0):
    """Without friction a reversal is no event: the speed passes through zero linearly."""
    torque = -math.copysign(0.2, v0)
    _, speed, angle, _ = step(torque, torque, v0, 0.0, coulomb=0.0)
    assert speed * v0 < 0.0  # it did turn within the sub-step: 0.1 -> -0.15 rad/s
    assert speed == pytest.approx(v0 + H * torque / J, rel=1e-12)
    assert angle == pytest.approx(v0 * H + 0.5 * torque / J * H**2, rel=1e-9)

