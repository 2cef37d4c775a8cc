"""Components at one frequency summed as the samples come (controller.harmonic_analysis):
the same fit as a least-squares solve over the kept samples, and phase bins' means."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.harmonic_analysis import HarmonicSums, PhaseBins, wrapped_rad


def test_summed_fit_is_the_least_squares_fit_of_the_samples():
    rng = np.random.default_rng(4)
    f, t = 2.5, np.arange(0, 3.3, 0.002)  # not whole periods: the fit is still exact
    x = 7.0 + 3.0 * np.sin(2 * math.pi * f * t + 0.4) + 0.2 * np.sin(2 * math.pi * 11 * t)
    y = -1.0 + 0.5 * np.cos(2 * math.pi * f * t) + rng.normal(0, 0.05, t.size)
    sums = HarmonicSums(f, 2)
    for ti, xi, yi in zip(t, x, y, strict=True):
        sums.add(float(ti), (float(xi), float(yi)))
    design = np.column_stack((np.ones_like(t), np.sin(2 * math.pi * f * t),
                              np.cos(2 * math.pi * f * t)))
    for channel, signal in enumerate((x, y)):
        mean, a, b = np.linalg.lstsq(design, signal, rcond=None)[0]
        h = sums.harmonic(channel)
        assert h.mean == pytest.approx(mean, rel=1e-9)
        assert h.amplitude == pytest.approx(math.hypot(a, b), rel=1e-9)
        assert h.phase_rad == pytest.approx(math.atan2(b, a), abs=1e-9)
    first = sums.harmonic(0)
    assert (first.amplitude, first.phase_rad) == pytest.approx((3.0, 0.4), abs=0.02)
    assert sums.harmonic(1).phase_deg == pytest.approx(90.0, abs=1.0)  # a cosine leads


def test_too_few_samples_give_no_fit():
    sums = HarmonicSums(1.0, 1)
    sums.add(0.0, (1.0,))
    sums.add(0.1, (2.0,))
    assert sums.harmonic(0) is None


def test_wrapped_angles_and_phase_bins():
    assert wrapped_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrapped_rad(-math.pi) == pytest.approx(math.pi)
    bins = PhaseBins(1.0, 4, 1)
    for t, v in ((0.1, 1.0), (1.1, 3.0), (0.6, 5.0), (0.99, 7.0)):
        bins.add(t, (v,))
    (means,) = bins.means()
    assert means.tolist() == [2.0, 5.0, 7.0]  # bins 0, 2, 3 filled; bin 1 empty
