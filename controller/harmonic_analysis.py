"""A signal's component at one frequency, by least squares: what a lock-in amplifier
reads. The harmonic steps judge how a loop followed a sinusoidal reference with it, and how
far the friction lags the normal force."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Harmonic:
    """x(t) ~ mean + amplitude sin(2 pi f t + phase_rad): phase 0 is in phase with a sine
    that starts at t = 0, a positive phase leads it."""

    mean: float
    amplitude: float
    phase_rad: float
    rms_residual: float

    @property
    def phase_deg(self) -> float:
        return math.degrees(self.phase_rad)


def harmonic_of(values: ArrayLike, t_s: ArrayLike, frequency_hz: float) -> Harmonic:
    """The least-squares fit of mean + a sin + b cos at `frequency_hz` (whole periods make
    it exact for a pure tone; the residual says how much else the signal holds)."""
    x = np.asarray(values, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if x.shape != t.shape or x.ndim != 1 or x.size < 3:
        raise ValueError(f"need matching one-dimensional samples, at least 3, got "
                         f"{x.shape} and {t.shape}")
    w = 2.0 * math.pi * frequency_hz * t
    design = np.column_stack((np.ones_like(t), np.sin(w), np.cos(w)))
    (mean, a, b), *_ = np.linalg.lstsq(design, x, rcond=None)
    residual = x - design @ np.array([mean, a, b])
    return Harmonic(float(mean), float(math.hypot(a, b)), float(math.atan2(b, a)),
                    float(np.sqrt(np.mean(residual**2))))


def wrapped_rad(angle_rad: float) -> float:
    """An angle in (-pi, pi]."""
    return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)
