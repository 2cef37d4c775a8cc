"""Discrete PI with output limit and conditional-integration anti-windup (controller.pi)."""

from __future__ import annotations

import pytest

from tribo.controller.pi import DiscretePI

T = 0.002


def test_proportional_part_acts_at_once():
    pi = DiscretePI(gain=2.0, integral_time_s=0.1, period_s=T, limit=100.0)
    assert pi.update(1.5) == pytest.approx(3.0, rel=1e-15)  # K e, the integral still 0
    assert pi.output == pytest.approx(3.0, rel=1e-15)


def test_integral_part_doubles_the_step_response_after_the_integral_time():
    k, ti = 2.0, 0.1
    pi = DiscretePI(gain=k, integral_time_s=ti, period_s=T, limit=100.0)
    outputs = [pi.update(1.0) for _ in range(101)]
    # u[n] = K e + n K T / T_i e: rises 0.04 per period
    for n, u in enumerate(outputs):
        assert u == pytest.approx(k * (1.0 + n * T / ti), rel=1e-12)
    assert outputs[50] == pytest.approx(2 * k, rel=1e-12)  # doubled after T_i = 50 periods
    assert pi.integral == pytest.approx(k * 101 * T / ti, rel=1e-12)


def test_integral_holds_at_zero_error_and_extra_adds_to_the_output():
    pi = DiscretePI(gain=1.0, integral_time_s=0.01, period_s=T, limit=10.0)
    for _ in range(10):
        pi.update(1.0)
    held = pi.integral
    assert held == pytest.approx(10 * 0.2, rel=1e-12)
    assert pi.update(0.0) == pytest.approx(held, rel=1e-15)
    assert pi.update(0.0, extra=0.5) == pytest.approx(held + 0.5, rel=1e-15)
    assert pi.integral == held


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_output_is_clamped_to_the_limit(sign):
    pi = DiscretePI(gain=10.0, integral_time_s=0.1, period_s=T, limit=1.5)
    assert pi.update(sign * 1.0) == sign * 1.5
    assert pi.update(sign * 0.1) == pytest.approx(sign * 1.0, rel=1e-12)  # inside: not clipped
    assert pi.update(0.0, extra=sign * 5.0) == sign * 1.5  # the extra is limited too
    assert pi.output == sign * 1.5


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_long_saturation_leaves_no_wound_up_integral(sign):
    k, ti, lim = 1.0, 0.01, 1.0
    pi = DiscretePI(gain=k, integral_time_s=ti, period_s=T, limit=lim)
    # a moderate error: the integral brings the output to the limit, then 5000 periods (10 s)
    # saturated; a plain PI would integrate to 0.1 * 0.5 * 5000 = 250
    for _ in range(5000):
        u = pi.update(sign * 0.5)
    assert u == sign * lim
    assert abs(pi.integral) <= lim  # held where saturation began (about 0.5 + 0.05)
    assert abs(pi.integral) == pytest.approx(0.55, abs=0.06)
    # the error reverses: the output leaves the limit in the very first period
    u = pi.update(-sign * 0.1)
    assert abs(u) < lim
    assert u == pytest.approx(sign * (abs(pi.integral) + 0.1 * 0.2 - 0.1), abs=1e-12)


def test_saturation_from_the_first_period_integrates_nothing():
    pi = DiscretePI(gain=1.0, integral_time_s=0.01, period_s=T, limit=1.0)
    for _ in range(1000):
        assert pi.update(5.0) == 1.0
    assert pi.integral == 0.0
    assert pi.update(-0.5) == pytest.approx(-0.5, rel=1e-15)


def test_saturated_integral_unwinds_while_the_error_opposes_the_limit():
    pi = DiscretePI(gain=1.0, integral_time_s=0.01, period_s=T, limit=1.0)
    pi.integral = 3.0  # wound up beyond the limit, e.g. set by a caller
    # still saturated (raw = 3 - 0.5 > 1), but the error is negative: it integrates down
    assert pi.update(-0.5) == 1.0
    assert pi.integral == pytest.approx(3.0 - 0.1, rel=1e-12)
    # a positive error at the upper limit is not integrated
    pi.update(0.5)
    assert pi.integral == pytest.approx(2.9, rel=1e-12)
