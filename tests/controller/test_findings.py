"""The paper's measurements (docs/reference-rig.md, "What the simulation must show"),
reproduced on the simulated rig by the project's own controllers. Each test prints the
figures it judges."""

from __future__ import annotations

import numpy as np
import pytest

from tests.simrun import run_recipe
from tribo.controller.stribeck import stribeck_mu

SUSPENDED = {"suspension": {"fitted": True}}
PERIOD_S = 0.002


def force_step(rig: dict | None, compensation: bool, tuning: str = "damping_optimum") -> dict:
    recipe = {
        "name": "force-step",
        "controller": {"tuning": tuning, "friction_compensation": compensation},
        "steps": [
            {"type": "touchdown", "force_n": 100},
            {"type": "hold", "duration_s": 0.5},
            {"type": "force", "force_n": 200, "duration_s": 1.0},
        ],
    }
    out = run_recipe(recipe, rig)
    assert out.summary["status"] == "completed"
    return out.figures("force")


def constant_speed(rpm: float, feedforward: bool, rig: dict | None = None) -> dict:
    steps = [{"type": "touchdown", "force_n": 200}]
    if feedforward:
        steps.append({"type": "record_profile", "rpm": 1.6, "revolutions": 1})
    steps.append({"type": "disk_speed", "rpm": rpm, "duration_s": 6.0})
    out = run_recipe({"name": "constant", "controller": {"feedforward": feedforward},
                      "steps": steps}, rig)
    assert out.summary["status"] == "completed"
    return out.figures("disk_speed")


def touchdown(rig: dict | None, reversal: bool) -> dict:
    out = run_recipe({"name": "touchdown", "steps": [
        {"type": "touchdown", "force_n": 200, "lowering_speed_rpm": 330,
         "speed_reversal": reversal}]}, rig)
    assert out.summary["status"] == "completed"
    return out.figures("touchdown")


def test_force_step_well_damped_and_as_fast_with_and_without_suspension():
    stiff = force_step(None, compensation=False)
    soft = force_step(SUSPENDED, compensation=False)
    print(f"\nforce step 100->200 N, no compensation: stiff rise {stiff['rise_time_90_s']:.3f} s "
          f"overshoot {stiff['overshoot_n']:.2f} N; suspended rise {soft['rise_time_90_s']:.3f}"
          f" s overshoot {soft['overshoot_n']:.2f} N")
    assert stiff["overshoot_n"] < 10.0  # 10 % of the 100 N step
    assert soft["overshoot_n"] < 10.0
    ratio = stiff["rise_time_90_s"] / soft["rise_time_90_s"]
    assert 1 / 1.3 <= ratio <= 1.3
    # the paper's critically damped design: T_ef = 64 ms gives a 90 % rise near 0.12-0.2 s
    assert 0.08 < stiff["rise_time_90_s"] < 0.25


@pytest.mark.parametrize("rig", [None, SUSPENDED], ids=["stiff", "suspended"])
def test_friction_compensation_is_no_slower(rig):
    off = force_step(rig, compensation=False)
    on = force_step(rig, compensation=True)
    print(f"\nrise with compensation {on['rise_time_90_s']:.3f} s, without "
          f"{off['rise_time_90_s']:.3f} s")
    assert on["rise_time_90_s"] <= off["rise_time_90_s"] + 1e-9
    assert on["overshoot_n"] < 10.0  # 10 % of the 100 N step


def test_disk_speed_step_no_load():
    out = run_recipe({"name": "disk", "steps": [{"type": "disk_speed", "rpm": 33,
                                                 "duration_s": 2.0}]})
    fig = out.figures("disk_speed")
    print(f"\ndisk step 0->33 rpm: rise {fig['rise_time_90_s'] * 1e3:.0f} ms, "
          f"overshoot {fig['overshoot_rpm']:.2f} rpm")
    assert fig["overshoot_rpm"] < 3.3  # 10 % of the 33 rpm step
    assert 0.015 <= fig["rise_time_90_s"] <= 0.060
    assert abs(fig["mean_disk_speed_rpm"] - 33.0) < 0.05


def test_touchdown_reversal_reduces_the_force_excess():
    cases = {(susp, rev): touchdown(SUSPENDED if susp else None, rev)
             for susp in (False, True) for rev in (False, True)}
    print("\nsuspension reversal  peak_N  settling_s")
    for (susp, rev), fig in cases.items():
        print(f"{susp!s:10} {rev!s:8} {fig['peak_force_n']:7.1f} {fig['settling_time_s']:10.3f}")
    stiff_without, stiff_with = cases[(False, False)], cases[(False, True)]
    assert stiff_with["peak_force_n"] - 200 < stiff_without["peak_force_n"] - 200
    assert stiff_without["peak_force_n"] > 250  # the impact excess the reversal is for
    for rev in (False, True):
        assert cases[(True, rev)]["peak_force_n"] < 1.10 * 200


def test_feedforward_at_33_and_330_rpm_without_suspension():
    slow_off, slow_on = constant_speed(33, False), constant_speed(33, True)
    fast_off, fast_on = constant_speed(330, False), constant_speed(330, True)
    slow_gain = slow_off["rms_force_deviation_n"] / slow_on["rms_force_deviation_n"]
    fast_gain = fast_off["rms_force_deviation_n"] / fast_on["rms_force_deviation_n"]
    print(f"\n33 rpm RMS {slow_off['rms_force_deviation_n']:.1f} -> "
          f"{slow_on['rms_force_deviation_n']:.1f} N ({slow_gain:.1f}x); 330 rpm RMS "
          f"{fast_off['rms_force_deviation_n']:.1f} -> {fast_on['rms_force_deviation_n']:.1f} N "
          f"({fast_gain:.1f}x), peak {fast_off['peak_force_deviation_n']:.0f} N, disk "
          f"{fast_off['disk_speed_p2p_rpm']:.1f} rpm p-p")
    assert slow_gain >= 3.0
    assert fast_gain < slow_gain
    assert fast_off["peak_force_deviation_n"] > 100.0
    assert 5.0 <= fast_off["disk_speed_p2p_rpm"] <= 20.0


def test_suspension_at_330_rpm():
    stiff = constant_speed(330, False)
    soft = constant_speed(330, False, SUSPENDED)
    ratio = stiff["rms_force_deviation_n"] / soft["rms_force_deviation_n"]
    print(f"\n330 rpm RMS: stiff {stiff['rms_force_deviation_n']:.1f} N, suspended "
          f"{soft['rms_force_deviation_n']:.2f} N ({ratio:.0f}x); disk "
          f"{soft['disk_speed_p2p_rpm']:.2f} rpm p-p")
    assert ratio >= 30.0
    assert soft["disk_speed_p2p_rpm"] < 1.0


STRIBECK_RECIPE = {
    "name": "stribeck",
    "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 0.2,
         "periods": 5, "stribeck": True},
    ],
}


@pytest.mark.parametrize("pair", [
    {},
    {"mu_static": 0.6, "mu_coulomb": 0.4, "stribeck_speed_m_s": 0.08, "exponent": 2.0,
     "mu_viscous_s_per_m": 0.02},
], ids=["reference", "other-pair"])
def test_stribeck_recording_recovers_the_friction_pair(pair):
    rig = {"suspension": {"fitted": True}, "friction_pair": pair}
    out = run_recipe(STRIBECK_RECIPE, rig)
    assert out.summary["status"] == "completed"
    from tribo.controller.sim.rig_file import load_rig

    fp = load_rig(rig).friction_pair
    truth = (fp.mu_static, fp.mu_coulomb, fp.stribeck_speed_m_s, fp.exponent,
             fp.mu_viscous_s_per_m)
    fit = out.summary["stribeck_fit"]
    fitted = (fit["mu_static"], fit["mu_coulomb"], fit["stribeck_speed_m_s"], fit["exponent"],
              fit["mu_viscous_s_per_m"])
    v_lo, v_hi = (rpm * 2 * np.pi / 60 * 0.1 for rpm in (50 - 48, 50 + 48))
    v = np.linspace(v_lo, v_hi, 400)
    rms_fit = float(np.sqrt(np.mean((stribeck_mu(v, *fitted) - stribeck_mu(v, *truth)) ** 2)))
    fig = out.figures("harmonic_speed")
    print(f"\nfitted {dict(zip(('mu_s', 'mu_c', 'v_s', 'delta', 'mu_v'), fitted, strict=True))}"
          f"; RMS against the configured curve {rms_fit:.4f}")
    assert rms_fit < 0.01
    assert fig["fit_mu_coulomb"] == pytest.approx(fp.mu_coulomb, abs=0.01)


def test_stribeck_points_follow_the_configured_curve(tmp_path):
    from pathlib import Path

    from tribo.controller.recipe import validate_recipe
    from tribo.controller.sim.rig_file import load_rig
    from tribo.server.headless.run import write_run

    rig = load_rig(SUSPENDED)
    write_run(validate_recipe(STRIBECK_RECIPE, rig), rig, 0, Path(tmp_path))
    data = np.loadtxt(tmp_path / "stribeck.csv", delimiter=",", skiprows=1)
    fp = rig.friction_pair
    truth = stribeck_mu(data[:, 0], fp.mu_static, fp.mu_coulomb, fp.stribeck_speed_m_s,
                        fp.exponent, fp.mu_viscous_s_per_m)
    rms = float(np.sqrt(np.mean((data[:, 1] - truth) ** 2)))
    worst = float(np.max(np.abs(data[:, 1] - truth)))
    print(f"\n{len(data)} averaged points, RMS against the configured curve {rms:.4f}, "
          f"worst {worst:.4f}")
    assert len(data) >= 40  # a point per speed bin of 50 where both branches are
    assert rms < 0.01
    assert worst < 0.01  # in every speed bin
