"""The harmonic_speed step's Stribeck recording on a pair whose friction has dynamics
(controller.steps.harmonic_speed_run, controller.stribeck.process_stribeck): a LuGre pair the
fit does not assume, its steady-state curve and its hysteresis against the pair's truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.simrun import run_recipe
from tribo.controller.sim.lugre import bristle_update
from tribo.controller.stribeck import process_stribeck, stribeck_mu

T_S = 0.002
RADIUS_M = 0.1
MU_S, MU_C, V_S = 0.45, 0.35, 0.05  # the reference pair (docs/reference-rig.md)
SIGMA0, SIGMA1 = 2e3, 100.0
"""Soft bristles (0.2 mm of presliding): their lag, g / (sigma0 |v|), is 4.5 ms at 0.05 m/s,
enough for a hysteresis ten times the rig's own floor at 0.2 Hz."""
SWEEP = {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 0.2,
         "periods": 5, "stribeck": True}
RECIPE = {"name": "dynamic-stribeck", "steps": [{"type": "touchdown", "force_n": 200}, SWEEP]}
DYNAMIC = {"friction_pair": {"dynamics": {"model": "lugre", "sigma0_per_m": SIGMA0,
                                          "sigma1_s_per_m": SIGMA1}}}


def g(v):
    return stribeck_mu(v, MU_S, MU_C, V_S, 1.0, 0.0)


def true_hysteresis() -> dict[str, float]:
    """The pair's own hysteresis under the asked profile: its bristles integrated (8
    sub-steps per sample, from their steady state) under the harmonic speed, mu processed
    as the step processes it, without noise, load ripple or a speed loop."""
    n = round(SWEEP["periods"] / SWEEP["frequency_hz"] / T_S)
    t = np.arange(n) * T_S
    rpm = SWEEP["mean_rpm"] + SWEEP["amplitude_rpm"] * np.sin(2 * math.pi * 0.2 * t)
    v = rpm * 2 * math.pi / 60 * RADIUS_M
    z, h, mu = g(float(v[0])) / SIGMA0, T_S / 8, np.empty(n)
    for k in range(n):
        gk = g(float(v[k]))
        for _ in range(8):
            z1 = bristle_update(z, float(v[k]), gk, SIGMA0, h)
            mu[k] = SIGMA0 * z1 + SIGMA1 * (z1 - z) / h
            z = z1
    return process_stribeck(v, np.full(n, 200.0), 200.0 * mu, T_S, 0.2).hysteresis_figures()


def test_a_lugre_pairs_recording_gives_its_steady_state_curve_and_its_hysteresis():
    """The curve within 0.01 of the pair's steady state in every speed bin, the fit within
    3 % of mu_s and mu_c; the largest hysteresis within 20 % of the pair's own, at its speed
    (measured: 0.0116 at 0.049 m/s against 0.0112 at 0.051 m/s)."""
    out = run_recipe(RECIPE, DYNAMIC)
    fig = out.figures("harmonic_speed")
    assert "stribeck_error" not in fig, fig
    assert fig["fit_mu_static"] == pytest.approx(MU_S, rel=0.03)
    assert fig["fit_mu_coulomb"] == pytest.approx(MU_C, rel=0.03)
    truth = true_hysteresis()
    assert fig["hysteresis_mu_max"] == pytest.approx(truth["hysteresis_mu_max"], rel=0.2)
    assert fig["hysteresis_max_at_m_s"] == pytest.approx(truth["hysteresis_max_at_m_s"],
                                                         rel=0.2)


def test_the_curve_of_a_lugre_pair_lies_on_its_steady_state_in_every_bin(tmp_path):
    from tribo.controller.recipe import validate_recipe
    from tribo.controller.sim.rig_file import load_rig
    from tribo.server.headless.run import write_run

    rig = load_rig(DYNAMIC)
    write_run(validate_recipe(RECIPE, rig), rig, 0, tmp_path)
    data = np.loadtxt(tmp_path / "stribeck.csv", delimiter=",", skiprows=1)
    speed, mean, accelerating, decelerating = data.T
    assert speed.size >= 40
    assert np.max(np.abs(mean - g(speed))) < 0.01
    assert np.allclose(mean, 0.5 * (accelerating + decelerating), atol=1e-6)


def test_a_static_pairs_hysteresis_is_the_rigs_floor():
    """The same sweep on the static pair, which has no hysteresis: what the rig and the
    processing leave between the branches (most of it the 3 Hz filter's), the floor under
    which no pair's hysteresis can be told (measured: 0.0028 at most, a quarter of the soft
    LuGre pair's)."""
    fig = run_recipe(RECIPE).figures("harmonic_speed")
    assert fig["hysteresis_mu_max"] < 0.005
    assert fig["hysteresis_mu_max"] < 0.5 * true_hysteresis()["hysteresis_mu_max"]


@pytest.mark.parametrize("frequency_hz,periods", [(1.0, 4), (2.0, 6)])
def test_a_faster_profile_keeps_the_curve(frequency_hz, periods, tmp_path):
    """At 1 and 2 Hz the low-pass passes 15 harmonics of the profile (15 and 30 Hz, not the
    paper's 3 Hz, which leaves the worst bin 0.023 and 0.030 off and fits v_s 0.22 and
    1.96 m/s): every bin within 0.011 of the reference pair's curve, and its fit within
    6 % in mu_s and mu_c and 25 % in v_s."""
    recipe = {"name": "fast-stribeck", "steps": [
        {"type": "touchdown", "force_n": 200},
        {**SWEEP, "frequency_hz": frequency_hz, "periods": periods}]}
    from tribo.controller.recipe import validate_recipe
    from tribo.controller.sim.rig_file import load_rig
    from tribo.server.headless.run import write_run

    rig = load_rig(None)
    summary = write_run(validate_recipe(recipe, rig), rig, 0, tmp_path)
    fig = summary["steps"][1]["figures"]
    assert "stribeck_error" not in fig, fig
    v, mu, _, _ = np.loadtxt(tmp_path / "stribeck.csv", delimiter=",", skiprows=1).T
    assert np.max(np.abs(mu - g(v))) < 0.011
    assert fig["fit_mu_static"] == pytest.approx(MU_S, rel=0.06)
    assert fig["fit_mu_coulomb"] == pytest.approx(MU_C, rel=0.06)
    assert fig["fit_stribeck_speed_m_s"] == pytest.approx(V_S, rel=0.25)
