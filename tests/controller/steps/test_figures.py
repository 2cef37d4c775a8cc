"""Step figures by sliding distance and their units: a constant-speed step's friction
coefficient statistics and its mu-versus-distance series, the decimation that keeps that
series short, one unit per kind of overshoot, and the Stribeck fit's figure names."""

from __future__ import annotations

import math
import random
import statistics

import numpy as np
import pytest

from tests.simrun import run_recipe
from tribo.controller.sim.rig_file import FrictionPairConfig
from tribo.controller.steps.figures import MU_PLOT_POINTS, DistanceBins, RiseTimer, RunningStats
from tribo.controller.steps.wear_test_run import LineFit
from tribo.controller.stribeck import stribeck_mu
from tribo.controller.trace import TRACE_COLUMNS
from tribo.controller.units import RPM_TO_RAD_S

RADIUS_M = 0.1  # the reference rig's track radius
PAIR = FrictionPairConfig()  # the reference rig's friction pair


def _pair_mu(rpm: float) -> float:
    return float(stribeck_mu(rpm * RPM_TO_RAD_S * RADIUS_M, PAIR.mu_static, PAIR.mu_coulomb,
                             PAIR.stribeck_speed_m_s, PAIR.exponent, PAIR.mu_viscous_s_per_m))


def _loaded_disk_speed(rpm: float, duration_s: float = 3.0) -> dict:
    out = run_recipe({"name": "mu", "steps": [
        {"type": "touchdown", "force_n": 150},
        {"type": "disk_speed", "rpm": rpm, "duration_s": duration_s}]})
    assert out.summary["status"] == "completed"
    return next(s for s in out.summary["steps"] if s["type"] == "disk_speed")


@pytest.mark.parametrize("rpm", [3.0, 33.0])
def test_a_disk_speed_steps_mu_mean_is_the_pairs_mu_at_its_sliding_speed(rpm):
    """At 3 rpm (0.031 m/s, in the Stribeck region: mu 0.403) and 33 rpm (0.35 m/s, mu
    0.350) the steady part's mean mu is the pair's within 0.005 (the load cell's 0.3 N
    noise on some 50 N of friction averages out over 1000 samples; the force loop's
    ripple moves F_t and F_n together)."""
    step = _loaded_disk_speed(rpm)
    fig = step["figures"]
    expected = _pair_mu(rpm)
    print(f"\n{rpm} rpm: mu_mean {fig['mu_mean']:.4f} (pair {expected:.4f}), "
          f"mu_std {fig['mu_std']:.4f}")
    assert fig["mu_mean"] == pytest.approx(expected, abs=0.005)
    assert 0.0 < fig["mu_std"] < 0.02
    # over the step: the disk's revolutions at the track radius (the spin-up is short)
    slid = rpm * RPM_TO_RAD_S * RADIUS_M * 3.0
    assert fig["sliding_distance_m"] == pytest.approx(slid, rel=0.02)
    series = step["plot"]["mu_vs_distance"]
    xs, mus = series["sliding_distance_m"], series["friction_coefficient"]
    assert 50 < len(xs) <= MU_PLOT_POINTS and len(xs) == len(mus)
    assert all(b > a for a, b in zip(xs, xs[1:], strict=False))
    assert 0.0 <= xs[0] and xs[-1] <= fig["sliding_distance_m"]
    # the series' last half is the steady part's mu, bin by bin
    assert np.mean(mus[len(mus) // 2:]) == pytest.approx(expected, abs=0.005)


def test_the_pairs_stribeck_region_shows_between_two_speeds():
    slow, fast = (_loaded_disk_speed(rpm)["figures"]["mu_mean"] for rpm in (3.0, 33.0))
    assert slow - fast == pytest.approx(_pair_mu(3.0) - _pair_mu(33.0), abs=0.007)
    assert slow - fast > 0.04


def test_a_disk_speed_step_with_the_specimen_lifted_has_a_distance_but_no_mu():
    out = run_recipe({"name": "no load", "steps": [
        {"type": "disk_speed", "rpm": 60, "duration_s": 2.0}]})
    step = next(s for s in out.summary["steps"] if s["type"] == "disk_speed")
    fig = step["figures"]
    assert fig["mu_mean"] is None and fig["mu_std"] is None
    assert fig["sliding_distance_m"] == pytest.approx(60 * RPM_TO_RAD_S * RADIUS_M * 2.0,
                                                      rel=0.02)
    assert "plot" not in step


def test_distance_bins_decimate_to_their_limit_and_keep_exact_means():
    """200 000 samples over 500 m into at most 2000 bins: each bin's mean is the mean of
    exactly the samples within its span (checked against the samples themselves)."""
    rng = random.Random(4)
    bins = DistanceBins()
    xs = np.cumsum([rng.uniform(0.0, 0.005) for _ in range(200_000)])
    ys = np.array([rng.gauss(0.4, 0.05) for _ in xs])
    for x, y in zip(xs, ys, strict=True):
        bins.add(float(x), float(y))
    series = bins.series("x", "y")
    assert MU_PLOT_POINTS // 2 < len(series["x"]) <= MU_PLOT_POINTS
    width = bins.width_m
    assert width * MU_PLOT_POINTS >= xs[-1] > width * MU_PLOT_POINTS / 2  # doubled as needed
    index = (xs / width).astype(int)
    for k in (0, 1, 777, len(series["x"]) - 1):
        bin_no = int(series["x"][k] / width)
        inside = index == bin_no
        assert series["x"][k] == pytest.approx(xs[inside].mean(), rel=1e-12)
        assert series["y"][k] == pytest.approx(ys[inside].mean(), rel=1e-12)


def test_distance_bins_refuse_an_odd_count():
    with pytest.raises(ValueError, match="even"):
        DistanceBins(points=3)


def test_running_stats_and_line_fit_agree_with_the_textbook():
    rng = random.Random(1)
    values = [rng.gauss(1e3, 0.01) for _ in range(5000)]  # a large mean, a small spread
    stats = RunningStats()
    for v in values:
        stats.add(v)
    assert stats.mean == pytest.approx(statistics.fmean(values), rel=1e-14)
    assert stats.std() == pytest.approx(statistics.stdev(values), rel=1e-9)
    one = RunningStats()
    one.add(3.0)
    assert one.std() is None and RunningStats().mean_or_none() is None

    x = np.linspace(1e4, 1e4 + 300.0, 5000)  # far from 0, as a long test's distance is
    y = 0.2 + 1.5e-5 * x + np.array([rng.gauss(0.0, 2e-5) for _ in x])
    fit = LineFit()
    for a, b in zip(x, y, strict=True):
        fit.add(float(a), float(b))
    assert fit.slope() == pytest.approx(np.polyfit(x, y, 1)[0], rel=1e-9)
    flat = LineFit()
    flat.add(1.0, 2.0)
    assert flat.slope() is None
    flat.add(1.0, 3.0)
    assert flat.slope() is None  # no spread in x


@pytest.mark.parametrize("start,target,path,overshoot", [
    (100.0, 200.0, [150.0, 207.5, 199.0], 7.5),  # up, past the target by 7.5
    (200.0, 100.0, [150.0, 96.0, 101.0], 4.0),  # down, below the target by 4
    (0.0, 33.0, [20.0, 32.0], 0.0),  # never past it
])
def test_an_overshoot_is_in_the_unit_of_what_overshoots(start, target, path, overshoot):
    rise = RiseTimer(start, target)
    for i, value in enumerate(path):
        rise.add(i * 0.002, value)
    assert rise.overshoot() == pytest.approx(overshoot)
    assert RiseTimer(5.0, 5.0).overshoot() is None


def test_force_and_disk_steps_report_their_overshoot_in_n_and_rpm():
    out = run_recipe({"name": "steps", "steps": [
        {"type": "touchdown", "force_n": 100}, {"type": "hold", "duration_s": 0.5},
        {"type": "force", "force_n": 200, "duration_s": 1.0},
        {"type": "disk_speed", "rpm": 33, "duration_s": 1.0}]})
    touchdown, force, disk = (out.figures(kind) for kind in ("touchdown", "force",
                                                              "disk_speed"))
    assert not any(k.endswith("_pct") for f in (touchdown, force, disk) for k in f)
    assert touchdown["overshoot_n"] == pytest.approx(
        touchdown["peak_force_n"] - touchdown["force_ref_n"])
    # each the peak of its step's rows in the trace past the reference, in N and rpm
    rows = np.array(out.rows)
    col = {name: i for i, name in enumerate(TRACE_COLUMNS)}
    force_rows, disk_rows = rows[rows[:, col["step"]] == 2], rows[rows[:, col["step"]] == 3]
    assert force["overshoot_n"] == pytest.approx(
        force_rows[:, col["normal_force_n"]].max() - 200.0, abs=1e-9)
    assert disk["overshoot_rpm"] == pytest.approx(
        disk_rows[:, col["disk_speed_rpm"]].max() - 33.0, abs=1e-9)
    assert 0.0 < force["overshoot_n"] < 10.0  # the critically damped force loop
    assert 0.0 < disk["overshoot_rpm"] < 0.2 * 33.0


def test_the_stribeck_fits_figures_are_named_fit_and_match_the_runs_fit():
    out = run_recipe({"name": "stribeck", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
         "periods": 2, "stribeck": True}]})
    fig = out.figures("harmonic_speed")
    fit = out.summary["stribeck_fit"]
    assert {f"fit_{k}": v for k, v in fit.items()} == {
        k: v for k, v in fig.items() if k.startswith("fit_")}
    assert "fit_stribeck_speed_m_s" in fig
    assert not any(k.startswith("stribeck_") for k in fig)
    assert len([k for k in fig if k.startswith("fit_")]) == 6
    assert all(math.isfinite(v) for k, v in fig.items() if k.startswith("fit_"))
