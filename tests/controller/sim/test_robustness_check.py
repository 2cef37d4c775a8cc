"""The robustness analysis checked in the time domain (controller/sim/robustness_check.py):
force steps of the engine on plants of c x 0.5, x 2 (and beyond) of the model's stiffness
do what the loci of (16) predict."""

from __future__ import annotations

import json
import math

import pytest

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.sim.rig_file import RigConfig, SuspensionConfig, exact_model
from tribo.controller.sim.robustness_check import (
    force_step_check,
    ideal_plant,
    plant_with_stiffness,
)

C_SP = 1e7  # reference spindle stiffness, N/m
REFERENCE = RigConfig()
SUSPENDED = RigConfig(suspension=SuspensionConfig(fitted=True))


def by_factor(check: dict) -> dict[float, dict]:
    return {c["stiffness_factor"]: c for c in check["cases"]}


@pytest.fixture(scope="module")
def rig_check() -> dict:
    return force_step_check(REFERENCE)


@pytest.fixture(scope="module")
def ideal_check() -> dict:
    return force_step_check(REFERENCE, factors=(0.5, 2.0, 6.0, 8.0), plant="ideal")


def test_half_and_twice_the_stiffness_on_the_rig(rig_check) -> None:
    """Twice as stiff: the model's tuning is for half the true c, so K_RF is twice too
    large: a faster, less damped loop, which rings more; half as stiff: slower and better
    damped. Both stable, as predicted."""
    json.dumps(rig_check, allow_nan=False)
    assert rig_check["refusal"] is None and rig_check["plant"] == "rig"
    assert rig_check["step"] == {"from_n": 100.0, "to_n": 200.0, "hold_s": 0.3,
                                 "duration_s": 1.0}
    soft, stiff = by_factor(rig_check)[0.5], by_factor(rig_check)[2.0]
    assert stiff["plant_stiffness_n_per_m"] == pytest.approx(2 * C_SP)
    assert stiff["tuned_over_true_omega0"] == pytest.approx(1 / math.sqrt(2))
    for case in (soft, stiff):
        assert case["predicted"]["stable"] and case["agrees"]
        assert case["simulated"]["status"] == "completed" and case["simulated"]["settled"]
    ps, pt = soft["predicted"], stiff["predicted"]
    assert ps["pair_damping_ratio"] == pytest.approx(0.469, abs=2e-3)
    assert pt["pair_damping_ratio"] == pytest.approx(0.246, abs=2e-3)
    ss, st = soft["simulated"], stiff["simulated"]
    assert st["speed_rebound_pct"] > 3 * ss["speed_rebound_pct"]  # the less damped rings
    assert st["overshoot_pct"] >= ss["overshoot_pct"]
    assert st["rise_time_90_s"] < 0.5 * ss["rise_time_90_s"]  # and is faster
    for case in (soft, stiff):  # the rise the loci's step gives, within 25 %
        sim, pred = case["simulated"]["rise_time_90_s"], case["predicted"]["rise_time_90_s"]
        assert sim == pytest.approx(pred, rel=0.25)
    assert rig_check["less_damped_rings_more"] is True and rig_check["consistent"] is True


def test_the_ideal_plant_follows_the_loci_to_instability(ideal_check) -> None:
    """Without the friction and contact damping (16) leaves out, the sampled loop is what
    the loci say: c x 6 (pair damping 0.03) rings with a large overshoot but settles,
    c x 8 (beyond the loci's 7.37) diverges and the run fails."""
    json.dumps(ideal_check, allow_nan=False)
    cases = by_factor(ideal_check)
    for f in (0.5, 2.0, 6.0):
        assert cases[f]["predicted"]["stable"] and cases[f]["simulated"]["settled"]
    ringing = cases[6.0]
    assert ringing["predicted"]["pair_damping_ratio"] == pytest.approx(0.033, abs=2e-3)
    assert ringing["simulated"]["overshoot_pct"] > 15.0
    assert ringing["predicted"]["overshoot_pct"] > 15.0
    two = cases[2.0]  # the ringing of the rate, as the linear step has it
    assert two["simulated"]["speed_rebound_pct"] == pytest.approx(
        two["predicted"]["speed_rebound_pct"], rel=0.2)
    unstable = cases[8.0]
    assert not unstable["predicted"]["stable"]
    assert unstable["predicted"]["max_real_part_rad_s"] > 0
    assert unstable["simulated"]["status"] == "failed"
    assert not unstable["simulated"]["settled"] and unstable["agrees"]
    assert ideal_check["less_damped_rings_more"] is True and ideal_check["consistent"] is True


def test_a_refused_model_is_not_simulated() -> None:
    """A model whose own loop (16) is unstable (Omega0 = 87 rad/s) gets the refusal, no
    cases, and is not consistent."""
    c = 87.0**2 * (2 * math.pi * 1e3) ** 2 * 2e-4
    model = exact_model(REFERENCE)
    model = model.model_copy(update={"vertical": model.vertical.model_copy(
        update={"effective_stiffness_n_per_m": c})})
    out = force_step_check(REFERENCE, model)
    json.dumps(out, allow_nan=False)
    assert "stability limit Omega0 = 85.39 rad/s" in out["refusal"]
    assert out["cases"] == [] and out["consistent"] is False
    assert out["less_damped_rings_more"] is None


@pytest.mark.parametrize("factors", [(), (0.0,), (1000.0,), (math.nan,), (-1.0,)])
def test_factors_are_checked(factors) -> None:
    with pytest.raises(ValueError, match="stiffness factors"):
        force_step_check(REFERENCE, factors=factors)


def test_plant_kind_is_checked() -> None:
    with pytest.raises(ValueError, match="plant"):
        force_step_check(REFERENCE, plant="linear")  # type: ignore[arg-type]


@pytest.mark.parametrize("rig", [REFERENCE, SUSPENDED], ids=["stiff", "suspended"])
def test_plant_with_stiffness(rig: RigConfig) -> None:
    target = 3.0 * rig.effective_stiffness_n_per_m
    plant = plant_with_stiffness(rig, target)
    assert plant.effective_stiffness_n_per_m == pytest.approx(target, rel=1e-12)
    assert plant.vertical.inertia_kgm2 == rig.vertical.inertia_kgm2
    assert plant.friction_pair == rig.friction_pair
    ideal = ideal_plant(rig)
    assert ideal.vertical.coulomb_torque_nm == 0.0 and ideal.vertical.contact_damping_ratio == 0
    assert ideal.effective_stiffness_n_per_m == rig.effective_stiffness_n_per_m
    with pytest.raises(ValueError):
        plant_with_stiffness(rig, 0.0)


def test_symmetrical_optimum_and_a_suspended_rig() -> None:
    out = force_step_check(SUSPENDED, controller=ControllerConfig(tuning="symmetrical_optimum"))
    json.dumps(out, allow_nan=False)
    assert out["tuning"] == "symmetrical_optimum" and out["refusal"] is None
    assert out["model_stiffness_n_per_m"] == pytest.approx(C_SP * 1e5 / (C_SP + 1e5))
    assert all(c["agrees"] for c in out["cases"]) and out["consistent"]


def test_the_documented_figures_of_the_nominal_model_on_the_rig_plant() -> None:
    """docs/robustness.md's table and text (the nominal model: what the console and
    `tribo robustness --check` give before commissioning): c x 0.5 and x 2 as tabulated,
    c x 6 rings little on the rig plant, and c x 8, unstable, fails at the load cell's
    range (the friction does not save it)."""
    out = force_step_check(REFERENCE, RigModel.build(REFERENCE), factors=(0.5, 2.0, 6.0, 8.0))
    json.dumps(out, allow_nan=False)
    cases = by_factor(out)
    for f, (zeta, rise, sim_rise, settling, overshoot, rebound) in {
            0.5: (0.469, 0.274, 0.278, 0.51, 0.0, 1.9),
            2.0: (0.246, 0.082, 0.072, 0.13, 0.0, 13.0)}.items():
        p, s = cases[f]["predicted"], cases[f]["simulated"]
        assert p["pair_damping_ratio"] == pytest.approx(zeta, abs=5e-4)
        assert p["rise_time_90_s"] == pytest.approx(rise, abs=5e-4)
        assert s["rise_time_90_s"] == pytest.approx(sim_rise, abs=5e-4)
        assert s["settling_time_s"] == pytest.approx(settling, abs=5e-3)
        assert s["overshoot_pct"] == pytest.approx(overshoot, abs=0.05)
        assert s["speed_rebound_pct"] == pytest.approx(rebound, abs=0.5)
    six = cases[6.0]
    assert six["simulated"]["settled"] and six["simulated"]["overshoot_pct"] < 6.0
    eight = cases[8.0]
    assert eight["predicted"]["max_real_part_rad_s"] == pytest.approx(2.2, abs=0.05)
    assert eight["simulated"]["status"] == "failed" and eight["agrees"]
    assert eight["simulated"]["reason"].startswith("interlock normal_force: the normal force read")
