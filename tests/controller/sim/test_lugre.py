"""A LuGre friction pair: the bristle's update (controller.sim.lugre) and the plant's pad with
it (controller.sim.plant, `friction_pair.dynamics.model = "lugre"`).

Every expectation is a closed form of the normalised LuGre model written out here: its
steady state (the Stribeck curve), its elastic loading from rest, the load exponent and lag.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.sim.lugre import bristle_slope, bristle_update
from tribo.controller.sim.plant import (
    BRISTLE,
    D_ANGLE,
    D_SPEED,
    D_TORQUE,
    LAGGED_LOAD,
    NORMAL,
    TANGENTIAL,
    V_ANGLE,
    V_TORQUE,
    SimulatedRig,
)
from tribo.controller.sim.rig_file import RigConfigError, load_rig
from tribo.controller.stribeck import stribeck_mu

# reference rig (docs/reference-rig.md), restated so the tests do not trust the rig file
I_V = 2 * math.pi * 1e3  # rad/m
C_SP = 1e7
GAP = 0.5e-3
BELT = 3.0
RADIUS = 0.1
LEVER = RADIUS / BELT  # track metres per motor radian
MU_S, MU_C, V_S = 0.45, 0.35, 0.05
SIGMA0 = 5e4


def g_of(v: float) -> float:
    """The reference pair's Stribeck curve (no viscous part)."""
    return stribeck_mu(v, MU_S, MU_C, V_S, 1.0, 0.0)


def dynamic_rig(dynamics: dict | None = None, **sections):
    """The reference rig with a LuGre pair: flat disk, a pin that neither wears nor
    lengthens, a noise-free load cell; a heavy disk where a test wants its speed held."""
    pair = {"specific_wear_rate_mm3_per_n_m": 0.0, "pin_expansion_um_per_k": 0.0,
            "dynamics": {"model": "lugre", **(dynamics or {})},
            **sections.pop("friction_pair", {})}
    disk = {"profile_um": [], **sections.pop("disk", {})}
    return load_rig({"friction_pair": pair, "disk": disk,
                     "interlocks": {"load_cell_frozen_periods": 0}, **sections})


def pressed(rig, force_n: float, disk_speed_m_s: float = 0.0) -> tuple[SimulatedRig, float]:
    """The plant with the carrier held at `force_n` by the matching torque, the disk at a
    track speed; returns it and the vertical torque."""
    plant = SimulatedRig(rig)
    torque = force_n / I_V
    s = plant.state
    s[V_ANGLE] = (GAP + force_n / rig.effective_stiffness_n_per_m) * I_V
    s[V_TORQUE] = torque
    s[D_SPEED] = disk_speed_m_s / LEVER
    s[LAGGED_LOAD] = force_n
    return plant, torque


# -- the bristle's update ---------------------------------------------------------------


def test_bristle_update_is_the_exact_solution_of_its_equation():
    """Against a fine explicit integration of dz/dt = v - sigma0 |v| z / g."""
    v, g, h = 0.01, g_of(0.01), 2.5e-4
    for z0 in (0.0, 5e-6, -8e-6):
        z, dt = z0, h / 100000
        for _ in range(100000):
            z += dt * (v - SIGMA0 * abs(v) * z / g)
        assert bristle_update(z0, v, g, SIGMA0, h) == pytest.approx(z, rel=1e-4, abs=1e-12)


@pytest.mark.parametrize("sigma0", [1e3, 5e4, 1e7])
@pytest.mark.parametrize("speed", [-1.0, -1e-4, 1e-6, 3e-3, 0.2, 5.0])
def test_bristle_update_never_overshoots_at_any_speed_and_step(sigma0, speed):
    """a h reaches 1e7 (sigma0 1e7 1/m at 5 m/s over 2 ms): z lands between where it was
    and its steady state, never beyond, never NaN."""
    g = g_of(speed)
    z_ss = math.copysign(g / sigma0, speed)
    for step_s in (1e-5, 2.5e-4, 2e-3):
        for z0 in (-2 * z_ss, 0.0, 0.5 * z_ss, 3 * z_ss):
            z = bristle_update(z0, speed, g, sigma0, step_s)
            assert min(z0, z_ss) - 1e-18 <= z <= max(z0, z_ss) + 1e-18
    settled_s = 50.0 * g / (sigma0 * abs(speed))  # 50 of its time constants
    assert bristle_update(0.0, speed, g, sigma0, settled_s) == pytest.approx(z_ss, rel=1e-9)


def test_bristle_holds_at_rest_and_its_slope_is_one_there():
    assert bristle_update(3e-6, 0.0, MU_S, SIGMA0, 2e-3) == 3e-6
    assert bristle_slope(3e-6, 0.0, MU_S, SIGMA0) == 1.0
    z_ss = MU_C / SIGMA0
    assert bristle_slope(z_ss, 1.0, MU_C, SIGMA0) == pytest.approx(0.0, abs=1e-12)
    assert bristle_slope(-z_ss, 1.0, MU_C, SIGMA0) == pytest.approx(2.0)


# -- the pad in the plant -----------------------------------------------------------------


def slide_at(rig, force_n: float, speed_m_s: float, periods: int) -> np.ndarray:
    """(normal, tangential) per period with the disk held at a track speed (its state is
    set back every period, and the drive gives the torque the pad and its own friction
    take at the curve: a perfect speed loop), the carrier at `force_n`."""
    plant, torque = pressed(rig, force_n, speed_m_s)
    d = rig.disk
    omega = speed_m_s / LEVER
    held = math.copysign(g_of(speed_m_s) * force_n * LEVER + d.coulomb_torque_nm,
                         speed_m_s) + d.viscous_nm_s_per_rad * omega
    plant.state[D_TORQUE] = held
    out = np.empty((periods, 2))
    for k in range(periods):
        plant.state[D_SPEED] = omega
        plant.advance(torque, held)
        out[k] = plant.state[NORMAL], plant.state[TANGENTIAL]
    return out


@pytest.mark.parametrize("speed", [0.002, 0.02, 0.05, 0.3, -0.05])
def test_sliding_steady_state_is_the_static_pairs_stribeck_curve(speed):
    """A LuGre pair at a held speed rubs as the static pair does: its steady state is the
    Stribeck curve (the bristles settle at g(v) / sigma0)."""
    forces = {}
    for model in ("lugre", "static"):
        out = slide_at(dynamic_rig({"model": model}), 100.0, speed, 500)
        forces[model] = out[-1]
    normal, tangential = forces["lugre"]
    assert normal == pytest.approx(100.0, rel=1e-3)
    assert tangential / normal == pytest.approx(math.copysign(g_of(speed), speed), rel=1e-4)
    assert forces["static"][1] / forces["static"][0] == pytest.approx(
        tangential / normal, rel=1e-4)


def test_presliding_from_rest_follows_the_bristles_loading_curve():
    """From rest, a slowly rising drive torque deflects the contact elastically: at the
    track, x = -(mu_s / sigma0) ln(1 - F_t / (mu_s F_n)) (dz/dx = 1 - sigma0 z / mu_s), with
    F_t the torque's force. Drive friction off, so the pad alone holds the disk."""
    rig = dynamic_rig(disk={"coulomb_torque_nm": 0.0, "viscous_nm_s_per_rad": 0.0})
    force_n = 200.0
    plant, torque = pressed(rig, force_n)
    fraction = 0.5  # of the breakaway force
    peak = fraction * MU_S * force_n * LEVER
    ramp, hold = 1000, 250
    for k in range(ramp + hold):
        plant.advance(torque, peak * min(1.0, (k + 1) / ramp))
        assert plant.state[D_SPEED] >= -1e-9, "the disk moved back on a rising torque"
    x = plant.state[D_ANGLE] * LEVER
    expected = -(MU_S / SIGMA0) * math.log(1.0 - fraction)
    assert x == pytest.approx(expected, rel=0.02)
    assert plant.state[TANGENTIAL] == pytest.approx(fraction * MU_S * force_n, rel=0.01)
    assert plant.state[BRISTLE] == pytest.approx(fraction * MU_S / SIGMA0, rel=0.01)


def test_breakaway_comes_at_the_static_friction_after_micrometres():
    rig = dynamic_rig(disk={"coulomb_torque_nm": 0.0, "viscous_nm_s_per_rad": 0.0})
    force_n = 100.0
    plant, torque = pressed(rig, force_n)
    f_t, x = [], []
    for k in range(2000):
        plant.advance(torque, 1.2 * MU_S * force_n * LEVER * (k + 1) / 2000)
        f_t.append(plant.state[TANGENTIAL])
        x.append(plant.state[D_ANGLE] * LEVER)
    peak = int(np.argmax(f_t))
    assert f_t[peak] == pytest.approx(MU_S * force_n, rel=0.02)
    assert 1.0 * MU_S / SIGMA0 < x[peak] < 10.0 * MU_S / SIGMA0  # microns, not millimetres
    assert x[-1] > 100 * x[peak], "past breakaway the pad slides"


def test_normal_force_exponent_scales_mu_by_the_load():
    """mu (F_n / 100 N)^(n - 1): at 400 N and n = 0.8, 4^-0.2 of the curve."""
    out = slide_at(dynamic_rig({"normal_force_exponent": 0.8}), 400.0, 0.1, 300)
    normal, tangential = out[-1]
    assert tangential / normal == pytest.approx(g_of(0.1) * 4.0 ** -0.2, rel=1e-3)


def test_friction_follows_a_load_step_through_its_lag():
    """At a held speed, the normal force steps 100 N -> 200 N: the friction force rises as
    g(v) (100 + 100 (1 - exp(-t / tau))), with tau the pair's load lag."""
    tau = 0.05
    rig = dynamic_rig({"normal_force_lag_s": tau})
    speed = 0.1
    plant, _ = pressed(rig, 100.0, speed)
    for _ in range(100):
        plant.state[D_SPEED] = speed / LEVER
        plant.advance(100.0 / I_V, 0.0)
    # the carrier moved to the 200 N equilibrium and held there
    plant.state[V_ANGLE] = (GAP + 200.0 / C_SP) * I_V
    plant.state[V_TORQUE] = 200.0 / I_V
    periods = round(tau / 0.002)
    for _ in range(periods):
        plant.state[D_SPEED] = speed / LEVER
        plant.advance(200.0 / I_V, 0.0)
    assert plant.state[NORMAL] == pytest.approx(200.0, rel=1e-3)
    expected = g_of(speed) * (100.0 + 100.0 * (1.0 - math.exp(-1.0)))
    assert plant.state[TANGENTIAL] == pytest.approx(expected, rel=0.01)


def test_lifted_pad_has_no_friction_and_unloaded_bristles():
    plant, _ = pressed(dynamic_rig(), 100.0, 0.05)
    plant.advance(100.0 / I_V, 0.0)
    assert plant.state[BRISTLE] > 0.0
    plant.state[V_ANGLE] = 0.0  # lifted to its start, above the disk
    plant.advance(0.0, 0.0)
    assert plant.state[NORMAL] == 0.0
    assert plant.state[TANGENTIAL] == 0.0
    assert plant.state[BRISTLE] == 0.0


@pytest.mark.parametrize("sigma0", [1e3, 1e7])
@pytest.mark.parametrize("substeps", [4, 64])
@pytest.mark.parametrize("force_n", [5.0, 2000.0])
def test_pad_is_stable_at_every_stiffness_step_and_load(sigma0, substeps, force_n):
    """The contact's stiffness sigma0 F_n spans 5e3 to 2e10 N/m against 7 kg of disk at the
    track: a sub-step of 0.5 ms or 31 us, at rest under torque and sliding, never diverges,
    and the friction never exceeds static friction (beyond a percent) plus the bristles'
    damping at the track's speed; at rest under half the breakaway torque the disk holds
    and the friction keeps its sign."""
    rig = dynamic_rig({"sigma0_per_m": sigma0, "sigma1_s_per_m": 1e3},
                      sampling={"integration_substeps": substeps})
    for torque_fraction in (0.5, 1.5):
        plant, torque = pressed(rig, force_n)
        d_ref = torque_fraction * MU_S * force_n * LEVER + 0.1
        for _ in range(500):
            plant.advance(torque, d_ref)
            assert np.all(np.isfinite(plant.state))
            mu = plant.state[TANGENTIAL] / plant.state[NORMAL]
            assert abs(mu) <= 1.01 * MU_S + 1e3 * abs(plant.state[D_SPEED] * LEVER)
        if torque_fraction < 1.0:  # held: no chatter
            assert plant.state[TANGENTIAL] > 0.0
            assert abs(plant.state[D_SPEED] * LEVER) < 1e-3  # (a soft pair still settles)


def test_a_lugre_pair_needs_four_substeps():
    with pytest.raises(RigConfigError) as caught:
        dynamic_rig(sampling={"integration_substeps": 2})
    assert "sampling.integration_substeps" in str(caught.value)
    assert "at least 4 sub-steps" in str(caught.value)
    dynamic_rig(sampling={"integration_substeps": 4})
    load_rig({"sampling": {"integration_substeps": 1}})  # a static pair takes one


def test_a_lugre_pair_needs_friction_everywhere():
    with pytest.raises(RigConfigError) as caught:
        dynamic_rig(friction_pair={"mu_coulomb": 0.0})
    assert "friction_pair.mu_coulomb" in str(caught.value)
    assert load_rig({"friction_pair": {"mu_coulomb": 0.0}}).friction_pair.mu_coulomb == 0.0


def test_dynamics_default_to_the_static_pair_and_refuse_an_unknown_model():
    dyn = load_rig({}).friction_pair.dynamics
    assert (dyn.model, dyn.sigma0_per_m, dyn.sigma1_s_per_m, dyn.normal_force_exponent,
            dyn.normal_force_lag_s) == ("static", 5e4, 100.0, 1.0, 0.0)
    with pytest.raises(RigConfigError) as caught:
        dynamic_rig({"model": "dahl"})
    assert "friction_pair.dynamics.model" in str(caught.value)
    with pytest.raises(RigConfigError) as caught:
        dynamic_rig({"sigma0_per_m": 10.0})
    assert "friction_pair.dynamics.sigma0_per_m" in str(caught.value)


def test_touching_down_on_a_sliding_disk_loads_it_as_the_static_pair_does():
    """The disk at 1 m/s under the torque its friction takes, the pad lifted for two
    periods and pressed again: the bristles fill within a sub-step, so the disk slows by
    what the static pair's friction takes in those periods (measured before the implicit
    stiffness took the exact update's travel: 0.29 m/s lost), and a pair with a load lag
    starts from no load."""
    changes = {}
    for dynamics in ({"model": "static"}, {}, {"normal_force_lag_s": 0.2}):
        rig = dynamic_rig(dynamics)
        plant, torque = pressed(rig, 100.0, 1.0)
        held = g_of(1.0) * 100.0 * LEVER + rig.disk.coulomb_torque_nm + (
            rig.disk.viscous_nm_s_per_rad * 1.0 / LEVER)
        plant.state[D_TORQUE] = held
        s = plant.state
        for k in range(200 + 2 + 4):
            if k < 200:
                s[D_SPEED] = 1.0 / LEVER
            pressed_now = not 200 <= k < 202
            s[V_ANGLE] = (GAP + (100.0 / C_SP if pressed_now else -1e-6)) * I_V
            plant.advance(torque, held)
        changes[dynamics.get("model", "lugre") + str(dynamics.get("normal_force_lag_s", ""))] = (
            s[D_SPEED] * LEVER - 1.0, s[TANGENTIAL])
    static_dv, lugre_dv = changes["static"][0], changes["lugre"][0]
    assert abs(lugre_dv - static_dv) < 0.02, changes
    assert changes["lugre0.2"][1] < 0.1 * changes["lugre"][1]  # the lagged load starts at 0
