"""The learning feedforward's algorithm (controller.harmonic_learning) on loops written
here: its window against the disk's speed, its convergence on a linear loop at the rate its
gain sets, a disk-synchronous disturbance told apart, the bound on its command."""

from __future__ import annotations

import cmath
import math

import pytest

from tribo.controller.harmonic_learning import (
    CONVERGED_PCT,
    MAX_WINDOW_S,
    WINDOW_S,
    HarmonicLearning,
    learning_window,
)

T_S = 0.002


@pytest.mark.parametrize("frequency_hz,rpm,harmonics,window_s", [
    (5.0, 0.0, (), WINDOW_S),            # a disk at rest: no unevenness
    (5.0, 300.0, (2,), WINDOW_S),         # the disk's own 5 Hz: steady in a window
    (5.0, 30.0, (1, 2), 2.0),             # a revolution
    (0.4, 30.0, (1, 2), 10.0),            # the beat against the disk's 0.5 Hz
    (1.0, 30.0, (1,), 2.0),               # twice a revolution: steady in a window
    (0.45, 30.0, (2,), 2.0),              # a beat of 20 s against 0.5 Hz: not told apart
    (5.0, 3.0, (), WINDOW_S),             # a revolution in 20 s: a drift in a window
])
def test_the_window_tells_the_harmonic_from_the_unevenness(frequency_hz, rpm, harmonics,
                                                          window_s):
    assert learning_window(frequency_hz, rpm) == (harmonics, pytest.approx(window_s))
    assert learning_window(frequency_hz, rpm)[1] <= MAX_WINDOW_S * (1 + 1e-9)


def run_loop(learning: HarmonicLearning, periods: int, gain: complex,
             disturbance_n: float = 0.0, disk_hz: float = 0.0) -> None:
    """A linear loop of complex gain `gain` at the learning's frequency, delayed by nothing
    (its output the command's sine scaled and shifted), plus a disturbance synchronous
    with a disk turning at `disk_hz` (its own frequency and twice it)."""
    omega = learning.omega
    for k in range(round(periods / learning.frequency_hz / T_S)):
        t = k * T_S
        command = learning.offset(t)
        # the loop's output: gain applied to the command's complex amplitude
        out = 200.0 + (gain * learning.command * cmath.exp(1j * omega * t)).imag
        angle = 2 * math.pi * disk_hz * t
        out += disturbance_n * (math.sin(angle) + 0.5 * math.cos(2 * angle + 0.3))
        assert math.isfinite(command)
        learning.add(t, out, angle)


@pytest.mark.parametrize("learn_gain", [0.3, 0.5, 1.0])
def test_a_linear_loop_converges_at_the_rate_its_gain_sets(learn_gain):
    """A loop that keeps 80 % at -37 degrees: the error shrinks by (1 - g) a window, from
    its first window's (the loop's own error) on."""
    learning = HarmonicLearning(50.0, 5.0, learn_gain, 400.0)
    loop = cmath.rect(0.8, math.radians(-37))
    run_loop(learning, 60, loop)
    errors = [w.error_pct for w in learning.windows]
    assert errors[0] == pytest.approx(100 * abs(loop - 1), rel=1e-6)
    for before, after in zip(errors[:4], errors[1:5], strict=True):
        if before > 1e-6:
            # (a window's last sample is made with the command before it: 0.3 % at most)
            assert after == pytest.approx((1 - learn_gain) * before, rel=0.01, abs=0.5)
    assert learning.windows[-1].converged
    assert abs(learning.command * loop - 50.0) < 0.01 * 50.0


def test_a_disk_synchronous_disturbance_is_told_apart():
    """+-40 N at the disk's revolution and twice it (30 rpm), the harmonic at 2 Hz: the
    gain measured each window is the loop's, and it converges as without it."""
    learning = HarmonicLearning(50.0, 2.0, 0.5, 400.0, disk_rpm=30.0)
    assert learning.window_periods == 4  # a revolution, 2 s
    loop = cmath.rect(0.8, math.radians(-37))
    run_loop(learning, 60, loop, disturbance_n=40.0, disk_hz=0.5)
    errors = [w.error_pct for w in learning.windows]
    assert errors[0] == pytest.approx(100 * abs(loop - 1), rel=1e-3)
    assert errors[-1] < 0.1


def test_a_loop_that_cannot_follow_saturates_and_says_so():
    """A loop that keeps 10 %: the command stops at its bound (here 150 N, 3 times the
    amplitude), the windows say they were saturated, the error stays bounded."""
    learning = HarmonicLearning(50.0, 5.0, 0.5, 150.0)
    run_loop(learning, 40, cmath.rect(0.1, math.radians(-120)))
    assert abs(learning.command) == pytest.approx(150.0)
    assert learning.windows[-1].saturated and not learning.windows[-1].converged
    assert all(w.error_pct < 110 for w in learning.windows)
    assert CONVERGED_PCT < learning.windows[-1].error_pct


def test_a_slow_loop_is_not_thrown_by_the_first_step():
    """A loop that keeps 46 % at -54 degrees: Newton's step (gain 1) would move the command
    by 1.8 amplitudes; it is bounded to one, and the learning still converges."""
    learning = HarmonicLearning(50.0, 5.0, 1.0, 400.0)
    loop = cmath.rect(0.46, math.radians(-54))
    run_loop(learning, 30, loop)
    second = learning.windows[1]
    moved = cmath.rect(second.command_amplitude, math.radians(second.command_phase_deg)) - 50.0
    assert abs(moved) == pytest.approx(50.0)
    assert learning.windows[-1].converged


def test_a_misjudged_window_moves_the_command_at_most_one_amplitude():
    """A window whose output was nearly nothing (gain 0.01 measured): the step is bounded
    by the amplitude asked, not a hundred times it."""
    learning = HarmonicLearning(50.0, 5.0, 1.0, 1000.0)
    run_loop(learning, 1, cmath.rect(0.01, 0.0))
    run_loop(learning, 1, cmath.rect(0.01, 0.0))
    assert abs(learning.command - 50.0) <= 50.0 + 1e-9
