"""A learning feedforward for a sinusoidal reference (iterative learning at one frequency):
the harmonic the loop is given is corrected window by window until the measured output's
harmonic is the one asked, removing the amplitude loss and lag a loop's bandwidth leaves at
that frequency (the paper's force cascade follows +-50 N at 5 Hz with -54 % and -46 degrees
on the suspended rig).

Each sinusoid is a complex amplitude A (the signal is mean + Im(A exp(i w t))). Over a window
of whole periods the loop's gain at w is measured as G = A_measured / A_commanded, and the
command is moved towards the one that makes the output A_asked:

    A_commanded <- A_commanded + gain (A_asked - A_measured) / G

With gain 1 this is Newton's step on the loop's response (exact in one window for a linear
loop); with gain g < 1 the error shrinks by (1 - g) a window for a linear loop, and the
update stays convergent while the gain measured is within a factor 2 / g of the one the next
window sees (a loop made nonlinear by saturation, a pair that changes). The command's
amplitude is bounded (`max_amplitude`): a loop that cannot be made to follow saturates
there, and says so, instead of winding up.

A window is long against the loop's transient after a change of command: at least
`WINDOW_S` and one period (the whole window is measured: cutting its first period would cut
the revolution the unevenness is told apart over, below). The output's harmonic is fitted
with the disk's unevenness alongside: on a turning disk the force carries a disturbance
synchronous with the disk's angle (some +-20 N at 30 rpm under 200 N on the reference rig
without the profile feedforward), which a window of a few periods at another frequency
cannot average away and which would make the gain measured swing from window to window; a
window then spans a whole revolution, and the disk angle's first harmonics are fitted and
set aside (`learning_window`, `AngleHarmonicFit`).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from tribo.controller.units import TWO_PI

__all__ = ["CONVERGED_PCT", "WINDOW_S", "HarmonicLearning", "LearningWindow",
           "learning_window"]

WINDOW_S = 0.5
"""A learning window lasts at least this (chosen: some ten times the force loop's settling
on the reference rig, so a window's measurement is of the command it ran on)."""
MAX_WINDOW_S = 10.0
"""... and, on a turning disk, long enough to tell the harmonic from the disk's unevenness:
a whole revolution (over less, a few smooth functions of the disk angle mimic a sine of the
window's periods) and a whole beat between the harmonic and each of the unevenness's
harmonics (two sines closer than 1 / T in frequency cannot be told apart over T), when
that is within this (chosen: 10 s, ten windows of learning in under two minutes); a disk
whose unevenness cannot be told apart within it is not fitted, and the learning takes its
part at the frequency for the loop's."""
MAX_STEP_RATIO = 1.0
"""A window moves the command by at most this many times the amplitude asked (chosen: a
window whose gain was misjudged, by a disturbance or a saturation, does not throw the
command far; a loop's own lag needs a few such steps at most)."""
DISK_HARMONICS = 2
"""The disk angle's harmonics fitted alongside (chosen: a disk's unevenness is mostly its
tilt and its warp, once and twice a revolution)."""
CONVERGED_PCT = 3.0
"""Converged: the output's harmonic within this of the one asked, as a share of its
amplitude (chosen: it bounds the amplitude's error by 3 % and the phase's by 1.7 degrees)."""


@dataclass(frozen=True)
class LearningWindow:
    """One window's outcome: where it ended (periods from the start), the output's error
    against the harmonic asked (complex, in % of the amplitude asked; its amplitude and
    phase parts), the command it ran on, and whether the command was at its bound."""

    end_period: int
    error_pct: float
    amplitude_error_pct: float
    phase_error_deg: float
    command_amplitude: float
    command_phase_deg: float
    saturated: bool

    @property
    def converged(self) -> bool:
        return self.error_pct <= CONVERGED_PCT


def learning_window(frequency_hz: float, disk_rpm: float) -> tuple[tuple[int, ...], float]:
    """(the disk angle's harmonics fitted, the window's least length in s) for a harmonic at
    `frequency_hz` on a disk turning at `disk_rpm`: each of its first DISK_HARMONICS that
    can be told from the harmonic within MAX_WINDOW_S, with a window of a whole revolution
    and a whole beat against each; one that cannot (at or near the harmonic's frequency) is
    steady within a window, and the learning takes it for the loop's."""
    disk_hz = abs(disk_rpm) / 60.0
    if disk_hz <= 0.0 or 1.0 / disk_hz > MAX_WINDOW_S * (1.0 + 1e-9):
        return (), WINDOW_S
    kept, need = [], 1.0 / disk_hz
    for k in range(1, DISK_HARMONICS + 1):
        beat = abs(frequency_hz - k * disk_hz)
        if beat > 0.0 and 1.0 / beat <= MAX_WINDOW_S * (1.0 + 1e-9):
            kept.append(k)
            need = max(need, 1.0 / beat)
    return tuple(kept), max(WINDOW_S, need)


class HarmonicLearning:
    """The command learnt for the harmonic `amplitude` sin(2 pi f t) asked of a loop."""

    def __init__(self, amplitude: float, frequency_hz: float, gain: float,
                 max_amplitude: float, disk_rpm: float = 0.0) -> None:
        self.asked = complex(amplitude, 0.0)
        self.command = complex(amplitude, 0.0)  # the first window runs on the one asked
        self.gain = gain
        self.max_amplitude = max_amplitude
        self.frequency_hz = frequency_hz
        self.omega = TWO_PI * frequency_hz
        self._disk_harmonics, window_s = learning_window(frequency_hz, disk_rpm)
        self.window_periods = max(1, math.ceil(window_s * frequency_hz - 1e-9))
        self._fit = self._new_fit()
        self._window = 0
        self.windows: list[LearningWindow] = []

    def _new_fit(self) -> AngleHarmonicFit:
        return AngleHarmonicFit(self.omega, self._disk_harmonics)

    def offset(self, t_s: float) -> float:
        """The command's value at `t_s` (the harmonic part of the loop's reference)."""
        return (self.command * cmath.exp(1j * self.omega * t_s)).imag

    def add(self, t_s: float, output: float, disk_angle_rad: float) -> bool:
        """One sample of the loop's output at `t_s` from the start, the disk at
        `disk_angle_rad`; True when a window ended before it (the command then changed).
        A sample that is not a number is left out (a fault the interlocks act on)."""
        ended = self.advance(t_s)
        if math.isfinite(output) and math.isfinite(disk_angle_rad):
            self._fit.add(t_s, disk_angle_rad, output)
        return ended

    def advance(self, t_s: float) -> bool:
        """Time has come to `t_s`: True when a window ended there (closed, its command
        learnt from). A step that ends on a window's end calls it last, so that window
        counts."""
        period = math.floor(t_s * self.frequency_hz + 1e-9)
        window = period // self.window_periods
        if window == self._window:
            return False
        self._close(window * self.window_periods)
        self._window = window
        return True

    def _close(self, end_period: int) -> None:
        measured = self._fit.harmonic()
        self._fit = self._new_fit()
        if measured is None:
            return
        amplitude = abs(self.asked)
        error = measured - self.asked
        ran_on = self.command
        saturated = abs(ran_on) >= self.max_amplitude * (1.0 - 1e-9)
        self.windows.append(LearningWindow(
            end_period, 100.0 * abs(error) / amplitude,
            100.0 * (abs(measured) - amplitude) / amplitude,
            math.degrees(cmath.phase(measured / self.asked)) if measured != 0 else math.nan,
            abs(ran_on), math.degrees(cmath.phase(ran_on)), saturated))
        if measured == 0:
            return
        loop_gain = measured / ran_on
        step = -self.gain * error / loop_gain
        if abs(step) > MAX_STEP_RATIO * amplitude:  # a window the gain was misjudged in
            step *= MAX_STEP_RATIO * amplitude / abs(step)
        command = ran_on + step
        if abs(command) > self.max_amplitude:
            command *= self.max_amplitude / abs(command)
        self.command = command


class AngleHarmonicFit:
    """Least squares of a signal on mean + a sin(w t) + b cos(w t) and the disk angle's
    harmonics `disk_harmonics`, over one window's samples; the harmonic at w is a + i b (the
    signal's Im(A exp(i w t))). Columns that are collinear get the minimum-norm solution.
    The samples are kept (a window is at most MAX_WINDOW_S, a few thousand) and solved
    once, when the window ends: a period's cost is three appends."""

    __slots__ = ("omega", "harmonics", "t", "angle", "value")

    def __init__(self, omega_rad_s: float, disk_harmonics: tuple[int, ...]) -> None:
        self.omega = omega_rad_s
        self.harmonics = disk_harmonics
        self.t: list[float] = []
        self.angle: list[float] = []
        self.value: list[float] = []

    def add(self, t_s: float, disk_angle_rad: float, value: float) -> None:
        self.t.append(t_s)
        self.angle.append(disk_angle_rad)
        self.value.append(value)

    def harmonic(self) -> complex | None:
        """a + i b; None with too few samples to fit."""
        size = 3 + 2 * len(self.harmonics)
        if len(self.t) < 2 * size:
            return None
        w = self.omega * np.array(self.t)
        angle = np.array(self.angle)
        columns = [np.ones_like(w), np.sin(w), np.cos(w)]
        for k in self.harmonics:
            columns += [np.sin(k * angle), np.cos(k * angle)]
        x = np.column_stack(columns)
        # scaled to unit columns, so rcond judges collinearity and not the columns' sizes;
        # the normal equations (a 7 x 7 solve: well within a period, where the samples'
        # own least squares would take milliseconds)
        scale = 1.0 / np.maximum(np.linalg.norm(x, axis=0), 1e-300)
        a = x * scale
        coef = np.linalg.lstsq(a.T @ a, a.T @ np.array(self.value), rcond=1e-12)[0] * scale
        return complex(coef[1], coef[2])
