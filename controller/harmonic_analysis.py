"""Signals' components at one frequency, by least squares, summed as the samples come: what
a lock-in amplifier reads, in constant memory however long the step. The harmonic steps
judge how a loop followed a sinusoidal reference with it, and how far the friction lags
the normal force."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tribo.controller.trace import MIN_FORCE_FOR_MU_N

LOOP_BINS = 100
"""A friction loop's points: the periods analysed averaged by phase into this many bins
(chosen: a loop drawn smooth, 3.6 degrees a point)."""


@dataclass(frozen=True)
class Harmonic:
    """x(t) ~ mean + amplitude sin(2 pi f t + phase_rad): phase 0 is in phase with a sine
    that starts at t = 0, a positive phase leads it."""

    mean: float
    amplitude: float
    phase_rad: float

    @property
    def phase_deg(self) -> float:
        return math.degrees(self.phase_rad)


class HarmonicSums:
    """The normal equations of mean + a sin + b cos at `frequency_hz` for `channels`
    signals, summed sample by sample (whole periods make the fit exact for a pure tone)."""

    __slots__ = ("omega", "n", "s", "c", "ss", "sc", "cc", "y", "ys", "yc")

    def __init__(self, frequency_hz: float, channels: int) -> None:
        self.omega = 2.0 * math.pi * frequency_hz
        self.n = 0
        self.s = self.c = self.ss = self.sc = self.cc = 0.0
        self.y = [0.0] * channels
        self.ys = [0.0] * channels
        self.yc = [0.0] * channels

    def add(self, t_s: float, values: tuple[float, ...]) -> None:
        w = self.omega * t_s
        s, c = math.sin(w), math.cos(w)
        self.n += 1
        self.s += s
        self.c += c
        self.ss += s * s
        self.sc += s * c
        self.cc += c * c
        y, ys, yc = self.y, self.ys, self.yc
        for i, v in enumerate(values):
            y[i] += v
            ys[i] += v * s
            yc[i] += v * c

    def harmonic(self, channel: int) -> Harmonic | None:
        """The fit of one signal; None with fewer than 3 samples or a singular system."""
        if self.n < 3:
            return None
        a = np.array([[self.n, self.s, self.c], [self.s, self.ss, self.sc],
                      [self.c, self.sc, self.cc]])
        b = np.array([self.y[channel], self.ys[channel], self.yc[channel]])
        try:
            mean, p, q = np.linalg.solve(a, b)
        except np.linalg.LinAlgError:
            return None
        return Harmonic(float(mean), float(math.hypot(p, q)), float(math.atan2(q, p)))


def wrapped_rad(angle_rad: float) -> float:
    """An angle in (-pi, pi]."""
    return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)


class PhaseBins:
    """Signals averaged by the phase of a periodic motion into `bins` bins, summed as the
    samples come (a loop to plot, in constant memory)."""

    __slots__ = ("frequency_hz", "bins", "count", "sums")

    def __init__(self, frequency_hz: float, bins: int, channels: int) -> None:
        self.frequency_hz = frequency_hz
        self.bins = bins
        self.count = [0] * bins
        self.sums = [[0.0] * bins for _ in range(channels)]

    def add(self, t_s: float, values: tuple[float, ...]) -> None:
        phase = (t_s * self.frequency_hz) % 1.0
        k = min(int(phase * self.bins), self.bins - 1)
        self.count[k] += 1
        for i, v in enumerate(values):
            self.sums[i][k] += v

    def means(self) -> list[np.ndarray]:
        """Each signal's mean per filled bin, in phase order."""
        count = np.array(self.count, dtype=float)
        filled = count > 0
        return [np.array(s)[filled] / count[filled] for s in self.sums]


def friction_series(normal_force_n: np.ndarray,
                    tangential_force_n: np.ndarray) -> dict[str, list[float]]:
    """A phase-averaged loop's friction as a step's plot series: F_t, and mu = F_t / F_n
    (F_n taken at least MIN_FORCE_FOR_MU_N, as the trace's mu needs)."""
    return {"tangential_force_n": tangential_force_n.tolist(),
            "friction_coefficient": (tangential_force_n
                                     / np.maximum(normal_force_n, MIN_FORCE_FOR_MU_N)).tolist()}
