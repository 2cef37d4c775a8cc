"""Stribeck model and the paper's friction-coefficient recording (Sec. 4.3)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from tribo.controller.sim.rig_file import FrictionPairConfig
from tribo.controller.stribeck import (
    StribeckCurve,
    StribeckFit,
    mu_for,
    process_stribeck,
    stribeck_mu,
)

T_S = 0.002  # paper's sampling time
F_HZ = 0.2  # harmonic speed frequency
RADIUS_M = 0.1  # wear-track radius
F_V_N = 200.0
NOISE_N = 0.3

DRY = {"mu_s": 0.45, "mu_c": 0.35, "v_s": 0.05, "delta": 1.0, "mu_v": 0.0}
LUBRICATED = {"mu_s": 0.45, "mu_c": 0.35, "v_s": 0.05, "delta": 2.0, "mu_v": 0.02}


def rpm_to_m_s(rpm: np.ndarray | float) -> np.ndarray | float:
    return rpm * 2 * np.pi / 60 * RADIUS_M


def true_mu(p: dict[str, float], v: np.ndarray) -> np.ndarray:
    return np.asarray(stribeck_mu(v, p["mu_s"], p["mu_c"], p["v_s"], p["delta"], p["mu_v"]))


def recording(
    p: dict[str, float],
    periods: float = 5.0,
    seed: int = 20240,
    extra_ft: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Harmonic speed 50 +- 48 rpm from the start of the step, noisy load cell."""
    n = int(round(periods / (F_HZ * T_S)))
    t = np.arange(n) * T_S
    v = rpm_to_m_s(50.0 + 48.0 * np.sin(2 * np.pi * F_HZ * t))
    rng = np.random.default_rng(seed)
    f_v = F_V_N + rng.normal(0.0, NOISE_N, n)
    f_t = true_mu(p, v) * f_v + rng.normal(0.0, NOISE_N, n)
    if extra_ft is not None:
        f_t = f_t + extra_ft(t)
    return v, f_v, f_t


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# --- model -------------------------------------------------------------------------


def test_scalar_and_array_agree() -> None:
    speeds = np.array([-1.0, -0.05, 0.0, 1e-6, 0.01, 0.05, 0.2, 1.0, 3.0])
    for p in (DRY, LUBRICATED):
        args = (p["mu_s"], p["mu_c"], p["v_s"], p["delta"], p["mu_v"])
        arr = stribeck_mu(speeds, *args)
        assert isinstance(arr, np.ndarray) and arr.shape == speeds.shape
        scalars = [stribeck_mu(float(s), *args) for s in speeds]
        assert all(type(s) is float for s in scalars)
        np.testing.assert_allclose(arr, scalars, rtol=0, atol=1e-15)
        # 0-d array and int take their own paths and still give a float
        assert isinstance(stribeck_mu(np.array(0.2), *args), float)
        assert stribeck_mu(0, *args) == pytest.approx(p["mu_s"], abs=1e-15)


def test_limits() -> None:
    p = LUBRICATED
    args = (p["mu_s"], p["mu_c"], p["v_s"], p["delta"], p["mu_v"])
    assert stribeck_mu(0.0, *args) == pytest.approx(0.45, abs=1e-15)
    assert stribeck_mu(1e-6, *args) == pytest.approx(0.45, abs=5e-8)  # + mu_v * 1e-6
    assert stribeck_mu(-1e-6, *args) == stribeck_mu(1e-6, *args)  # symmetric in v
    for v in (1.0, 2.0, 10.0):  # v >= 20 v_s: the Stribeck term is below exp(-400)
        assert stribeck_mu(v, *args) == pytest.approx(0.35 + 0.02 * v, abs=1e-12)
    # at v = v_s the excess has dropped to 1/e
    assert stribeck_mu(0.05, *args) == pytest.approx(0.35 + 0.1 / math.e + 0.001, abs=1e-12)


def test_mu_for_uses_the_pair() -> None:
    pair = FrictionPairConfig(
        mu_static=0.5,
        mu_coulomb=0.3,
        stribeck_speed_m_s=0.1,
        exponent=1.5,
        mu_viscous_s_per_m=0.01,
    )
    v = np.linspace(0, 2, 11)
    np.testing.assert_allclose(mu_for(pair, v), stribeck_mu(v, 0.5, 0.3, 0.1, 1.5, 0.01))
    assert mu_for(FrictionPairConfig(), 0.05) == pytest.approx(0.35 + 0.1 / math.e, abs=1e-15)


def test_fit_and_curve_serialise() -> None:
    fit = StribeckFit(0.45, 0.35, 0.05, 1.0, 0.0, 1e-4)
    assert fit.predict(0.05) == pytest.approx(0.35 + 0.1 / math.e)
    assert fit.as_dict()["stribeck_speed_m_s"] == 0.05
    curve = StribeckCurve(np.array([0.1, 0.2]), np.array([0.4, 0.38]), fit)
    d = curve.as_dict()
    assert d["sliding_speed_m_s"] == [0.1, 0.2]
    assert d["friction_coefficient"] == [0.4, 0.38]
    assert d["fit"]["rms_residual"] == 1e-4
    with pytest.raises(ValueError):
        curve.sliding_speed_m_s[0] = 1.0  # read-only


# --- recording ---------------------------------------------------------------------


@pytest.mark.parametrize("p", [DRY, LUBRICATED], ids=["dry_delta1", "delta2_viscous"])
def test_synthetic_harmonic_recording(p: dict[str, float]) -> None:
    v, f_v, f_t = recording(p)
    curve = process_stribeck(v, f_v, f_t, T_S, F_HZ)

    # one point per speed bin where both branches are, sorted by speed over the swept range
    assert curve.sliding_speed_m_s.size == 50
    assert np.all(np.diff(curve.sliding_speed_m_s) >= 0)
    # the extreme points lie in the extreme bins, a fiftieth of the 96 rpm swept
    assert rpm_to_m_s(2.0) < curve.sliding_speed_m_s[0] < rpm_to_m_s(2.0 + 1.92)
    assert rpm_to_m_s(98.0 - 1.92) < curve.sliding_speed_m_s[-1] < rpm_to_m_s(98.0)
    # a pair without memory: the branches agree, no hysteresis beyond the noise
    assert curve.hysteresis_figures()["hysteresis_mu_mean"] < 1e-3

    grid = np.linspace(v.min(), v.max(), 2000)
    fit_err = rms(np.asarray(curve.fit.predict(grid)) - true_mu(p, grid))
    pts_err = rms(curve.friction_coefficient - true_mu(p, curve.sliding_speed_m_s))
    assert fit_err < 0.01
    assert pts_err < 0.01
    # tighter: a filter with phase lag (forward only) leaves about 0.013 here
    assert pts_err < 0.002
    assert curve.fit.rms_residual < 0.002

    fit = curve.fit
    assert fit.mu_coulomb == pytest.approx(p["mu_c"], abs=0.005)
    assert fit.mu_viscous_s_per_m == pytest.approx(p["mu_v"], abs=0.005)
    assert fit.mu_static == pytest.approx(p["mu_s"], abs=0.02)
    assert fit.stribeck_speed_m_s == pytest.approx(p["v_s"], rel=0.2)


def test_20hz_disturbance_is_filtered_out() -> None:
    # 20 Hz is 100 cycles per 5 s period: the filter removes it (averaging by speed also
    # mixes its phases, so the curve does not need the filter as much as the paper's did)
    def hum(t: np.ndarray) -> np.ndarray:
        return 20.0 * np.sin(2 * np.pi * 20.0 * t)  # 0.1 in mu

    v, f_v, f_t = recording(DRY)
    _, _, f_t_hum = recording(DRY, extra_ft=hum)
    clean = process_stribeck(v, f_v, f_t, T_S, F_HZ)
    filtered = process_stribeck(v, f_v, f_t_hum, T_S, F_HZ)
    err = rms(filtered.friction_coefficient - clean.friction_coefficient)
    assert err < 1e-3
    assert rms(filtered.friction_coefficient - true_mu(DRY, filtered.sliding_speed_m_s)) < 0.002



def test_unloaded_samples_are_excluded() -> None:
    v, f_v, f_t = recording(DRY)
    lift = slice(int(8.5 / T_S), int(9.0 / T_S))  # lifted 0.5 s at the speed minimum
    f_v = f_v.copy()
    f_t = f_t.copy()
    f_v[lift] = 0.01
    f_t[lift] = 3.0  # mu = 300 if it were used
    curve = process_stribeck(v, f_v, f_t, T_S, F_HZ)
    err = curve.friction_coefficient - true_mu(DRY, curve.sliding_speed_m_s)
    assert rms(err) < 0.002
    # averaging the bridged (interpolated) samples too would leave about 0.005 here
    assert np.max(np.abs(err)) < 0.002

    with pytest.raises(ValueError, match="normal force"):
        process_stribeck(v, np.full_like(f_v, 1.0), f_t, T_S, F_HZ)


def test_trailing_partial_period_is_dropped() -> None:
    v, f_v, f_t = recording(DRY, periods=5.5)
    n_whole = int(round(5 / (F_HZ * T_S)))
    f_t = f_t.copy()
    f_t[n_whole:] += 0.2 * F_V_N  # mu 0.2 too high in the partial period
    curve = process_stribeck(v, f_v, f_t, T_S, F_HZ)
    assert curve.sliding_speed_m_s.size == 50
    # included, it would bias half the bins by 0.2/6: an RMS of about 0.024
    assert rms(curve.friction_coefficient - true_mu(DRY, curve.sliding_speed_m_s)) < 0.01


# --- errors ------------------------------------------------------------------------


def test_mismatched_lengths() -> None:
    v, f_v, f_t = recording(DRY)
    with pytest.raises(ValueError, match="length"):
        process_stribeck(v[:-1], f_v, f_t, T_S, F_HZ)
    with pytest.raises(ValueError, match="length"):
        process_stribeck(v, f_v, f_t[:-3], T_S, F_HZ)


def test_less_than_one_period() -> None:
    v, f_v, f_t = recording(DRY, periods=0.99)
    with pytest.raises(ValueError, match="whole period"):
        process_stribeck(v, f_v, f_t, T_S, F_HZ)
    v, f_v, f_t = recording(DRY, periods=1.0)  # exactly one is enough
    # (its extreme bins hold too few samples of a branch for a point: 47 of 50 here)
    assert process_stribeck(v, f_v, f_t, T_S, F_HZ).sliding_speed_m_s.size >= 45


# --- a pair whose friction lags the speed ---------------------------------------------

LAG_S = 0.05
"""A frictional lag of 50 ms: within the few to tens of milliseconds measured on dry
contacts (Hess and Soom, 1990), and 0.016 periods of the 0.2 Hz profile."""


def lagged_recording(seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """50 +- 48 rpm at 0.2 Hz on a pair whose mu follows the dry curve through a
    first-order lag of LAG_S (exact per sample), noisy load cell; also the true mu."""
    n = int(round(5 / (F_HZ * T_S)))
    t = np.arange(n) * T_S
    v = rpm_to_m_s(50.0 + 48.0 * np.sin(2 * np.pi * F_HZ * t))
    target = true_mu(DRY, v)
    decay = math.exp(-T_S / LAG_S)
    mu = np.empty(n)
    mu[0] = target[0]
    for k in range(1, n):
        mu[k] = target[k] + (mu[k - 1] - target[k]) * decay
    rng = np.random.default_rng(seed)
    f_v = F_V_N + rng.normal(0.0, NOISE_N, n)
    return v, f_v, mu * f_v + rng.normal(0.0, NOISE_N, n), mu


def test_a_lagging_pairs_curve_is_the_mean_of_its_branches_and_its_hysteresis_the_gap():
    """Averaged by the speed profile's phase (the paper's way), the two branches of a
    50 ms lag stay apart as two curves (0.014 in mu at 0.05 m/s): no Stribeck model fits
    them. By speed, the mean of the branches is the steady-state curve within 0.01 in every
    bin (measured: 0.0011), its fit within 3 % of mu_s and mu_c, and the hysteresis
    (accelerating minus decelerating) within 20 % of the one the true mu has in the same
    bins."""
    v, f_v, f_t, mu_true = lagged_recording()
    curve = process_stribeck(v, f_v, f_t, T_S, F_HZ)
    speeds = curve.sliding_speed_m_s
    assert np.max(np.abs(curve.friction_coefficient - true_mu(DRY, speeds))) < 0.01
    assert curve.fit.mu_static == pytest.approx(DRY["mu_s"], rel=0.03)
    assert curve.fit.mu_coulomb == pytest.approx(DRY["mu_c"], rel=0.03)

    # the truth's hysteresis: the true mu per sample, binned by the true speed's branches
    n_whole = v.size
    rising = np.gradient(v) > 0
    edges = np.linspace(v.min(), v.max(), 51)
    bins = np.clip(np.searchsorted(edges, v[:n_whole], side="right") - 1, 0, 49)
    truth = {}
    for b in range(50):
        acc, dec = mu_true[(bins == b) & rising], mu_true[(bins == b) & ~rising]
        if acc.size >= 5 and dec.size >= 5:
            truth[0.5 * (edges[b] + edges[b + 1])] = acc.mean() - dec.mean()
    true_gap = np.interp(speeds, list(truth), list(truth.values()))
    measured = curve.hysteresis_mu
    at_vs = int(np.argmin(np.abs(speeds - 0.05)))
    assert abs(measured[at_vs]) > 0.01  # the branches really are apart there
    assert np.mean(np.abs(measured)) == pytest.approx(np.mean(np.abs(true_gap)), rel=0.2)
    figures = curve.hysteresis_figures()
    assert figures["hysteresis_mu_mean"] == pytest.approx(np.mean(np.abs(true_gap)), rel=0.2)
    assert figures["hysteresis_mu_max"] == pytest.approx(np.max(np.abs(true_gap)), rel=0.2)

    # the paper's phase average on the same data: two curves apart at 0.05 m/s
    phase = (np.arange(v.size) * T_S * F_HZ) % 1.0
    up, down = np.cos(2 * np.pi * phase) > 0, np.cos(2 * np.pi * phase) < 0
    near = np.abs(v - 0.05) < 0.005
    gap = abs(np.mean((f_t / f_v)[near & up]) - np.mean((f_t / f_v)[near & down]))
    assert gap > 0.01
