"""Tests of controller.tuning against closed forms computed here, independently."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.config import ControllerConfig
from tribo.controller.model import RigModel
from tribo.controller.sim.rig_file import RigConfig, SuspensionConfig, VerticalConfig, exact_model
from tribo.controller.tuning import (
    Tuning,
    TuningInfeasibleError,
    damping_optimum_pi,
    force_loop_poles,
    force_p_gain,
    natural_frequency_rad_s,
    speed_loop_gain,
    speed_loop_polynomials,
    symmetrical_optimum_pi,
    tune,
)

# Reference rig (docs/reference-rig.md), restated here so the tests do not trust the rig file.
J_V = 2e-4
I_V = 2 * math.pi * 1e3
C_SP = 1e7
C_LS = 1e5
T_SIGMA = 0.002 + 0.002
J_R = 8e-3
D2 = D3 = 0.5
D2F = 0.25

DO = ControllerConfig(tuning="damping_optimum")
SO = ControllerConfig(tuning="symmetrical_optimum")


def stiff_rig(stiffness_n_per_m: float = C_SP) -> RigModel:
    """The reference rig's model with another stiffness, from a rig file not validated:
    tune() itself must refuse an axis too stiff for it (RigConfig's own validation would
    refuse it first)."""
    return exact_model(RigConfig().model_copy(
        update={"vertical": VerticalConfig(stiffness_n_per_m=stiffness_n_per_m)}))


def suspended_rig() -> RigModel:
    return exact_model(RigConfig(suspension=SuspensionConfig(fitted=True)))


def omega0_of(c: float) -> float:
    return math.sqrt(c / (I_V**2 * J_V))


def closed_form_do(w0: float) -> dict[str, float]:
    """Eqs. (6)-(9), (11)-(12) written out once more, in the paper's variables."""
    te = T_SIGMA / (D2 * D3)
    k_rv = J_V * (1 - D2 * te * T_SIGMA * w0**2) / (D2 * te)
    t_rv = te * (1 - D2**2 * D3 * te**2 * w0**2) / (1 - D2 * te**2 * w0**2)
    k_ew = k_rv / (k_rv + t_rv * J_V * w0**2)
    k_rf = D2F * D2 * D3 / (k_ew * T_SIGMA * I_V * J_V * w0**2)  # (12), T_sigma form
    return {"te": te, "k_rv": k_rv, "t_rv": t_rv, "k_ew": k_ew, "k_rf": k_rf}


def complex_pair_damping(poles: np.ndarray) -> list[float]:
    """Damping ratio -Re/|p| of each complex pair (one entry per pair)."""
    return sorted(-p.real / abs(p) for p in poles if p.imag > 1e-9 * abs(p))


def real_poles(poles: np.ndarray) -> list[float]:
    return sorted(p.real for p in poles if abs(p.imag) <= 1e-9 * abs(p))


# --- eq. (5) --------------------------------------------------------------------------------


def test_natural_frequency_of_the_reference_rig() -> None:
    stiff = tune(stiff_rig(), DO).omega0_rad_s
    suspended = tune(suspended_rig(), DO).omega0_rad_s
    assert stiff == pytest.approx(35.59, abs=0.01)
    assert suspended == pytest.approx(3.541, abs=0.001)
    assert stiff == pytest.approx(omega0_of(C_SP), rel=1e-12)
    assert suspended == pytest.approx(omega0_of(C_SP * C_LS / (C_SP + C_LS)), rel=1e-12)


def test_natural_frequency_function() -> None:
    assert natural_frequency_rad_s(4.0, 2.0, 0.25) == pytest.approx(2.0, rel=1e-15)
    with pytest.raises(ValueError):
        natural_frequency_rad_s(1e7, 0.0, J_V)
    with pytest.raises(ValueError):
        natural_frequency_rad_s(-1.0, I_V, J_V)


# --- reference-rig tuning -------------------------------------------------------------------


@pytest.mark.parametrize("rig", [stiff_rig(), suspended_rig()], ids=["stiff", "suspended"])
def test_damping_optimum_reference_tuning(rig: RigConfig) -> None:
    t = tune(rig, DO)
    ref = closed_form_do(t.omega0_rad_s)
    assert t.t_sigma_s == pytest.approx(0.004, rel=1e-12)
    assert t.t_e_omega_s == pytest.approx(0.016, rel=1e-12)
    assert t.t_ef_s == pytest.approx(0.064, rel=1e-12)
    assert t.k_rv == pytest.approx(ref["k_rv"], rel=1e-12)
    assert t.t_rv_s == pytest.approx(ref["t_rv"], rel=1e-12)
    assert t.k_e_omega == pytest.approx(ref["k_ew"], rel=1e-12)
    assert t.k_rf == pytest.approx(ref["k_rf"], rel=1e-12)
    assert t.k_rd == pytest.approx(J_R / (2 * T_SIGMA), rel=1e-12)  # 1.0 N m s/rad
    assert t.t_rd_s == pytest.approx(4 * T_SIGMA, rel=1e-12)


def test_damping_optimum_reference_figures() -> None:
    stiff = tune(stiff_rig(), DO)
    assert stiff.k_rv == pytest.approx(0.023987, rel=1e-4)
    assert stiff.t_rv_s == pytest.approx(0.018322, rel=1e-4)
    assert stiff.k_e_omega == pytest.approx(0.83789, rel=1e-4)
    assert stiff.k_rf == pytest.approx(0.011717, rel=1e-4)
    soft = tune(suspended_rig(), DO)
    assert soft.k_rv == pytest.approx(0.024990, rel=1e-4)
    assert soft.t_rv_s == pytest.approx(0.016019, rel=1e-4)
    assert soft.k_rf == pytest.approx(0.99316, rel=1e-4)
    # K_RF scales with 1/c: the force response speed does not depend on the stiffness
    assert soft.k_rf / stiff.k_rf > 80


def test_symmetrical_optimum_reference_tuning() -> None:
    t = tune(stiff_rig(), SO)
    w0 = omega0_of(C_SP)
    k_rv, t_rv = J_V / (2 * T_SIGMA), 4 * T_SIGMA
    k_ew = k_rv / (k_rv + t_rv * J_V * w0**2)
    assert (t.k_rv, t.t_rv_s) == pytest.approx((k_rv, t_rv), rel=1e-12)
    assert t.t_e_omega_s == pytest.approx(0.016, rel=1e-12)
    assert t.k_e_omega == pytest.approx(k_ew, rel=1e-12)
    assert t.t_ef_s == pytest.approx(0.064, rel=1e-12)
    assert t.k_rf == pytest.approx(1 / (k_ew * 0.064 * I_V * J_V * w0**2), rel=1e-12)


def test_symmetrical_optimum_function() -> None:
    assert symmetrical_optimum_pi(J_R, T_SIGMA) == pytest.approx((1.0, 0.016), rel=1e-12)


def test_tuning_as_dict() -> None:
    t = tune(stiff_rig(), DO)
    d = t.as_dict()
    assert list(d) == [
        "omega0_rad_s", "t_sigma_s", "t_e_omega_s", "k_rv", "t_rv_s",
        "k_e_omega", "k_rf", "t_ef_s", "k_rd", "t_rd_s",
    ]
    assert d["k_rf"] == t.k_rf and all(isinstance(v, float) for v in d.values())
    assert Tuning(**d) == t


# --- limits and feasibility -----------------------------------------------------------------


def test_damping_optimum_reduces_to_symmetrical_optimum_for_a_free_drive() -> None:
    te, k_rv, t_rv = damping_optimum_pi(J_V, 1e-6, T_SIGMA, 0.5, 0.5)
    assert te == pytest.approx(4 * T_SIGMA, rel=1e-9)
    assert t_rv == pytest.approx(4 * T_SIGMA, rel=1e-9)
    assert k_rv == pytest.approx(J_V / (2 * T_SIGMA), rel=1e-9)
    assert damping_optimum_pi(J_V, 0.0, T_SIGMA, 0.5, 0.5) == pytest.approx(
        (4 * T_SIGMA, J_V / (2 * T_SIGMA), 4 * T_SIGMA), rel=1e-15
    )


def test_too_stiff_axis_is_refused_with_its_limit() -> None:
    te = T_SIGMA / (D2 * D3)
    w0_max = 1 / (te * math.sqrt(D2))  # (8) denominator = 0: 88.39 rad/s
    c_max = w0_max**2 * I_V**2 * J_V  # 6.169e7 N/m
    with pytest.raises(TuningInfeasibleError) as info:
        tune(stiff_rig(1e9), DO)
    msg = str(info.value)
    assert "1e+09 N/m" in msg
    assert f"{omega0_of(1e9):.4g} rad/s" in msg  # 355.9
    assert "denominator" in msg
    assert f"{w0_max:.4g} rad/s" in msg and "88.39" in msg
    assert f"{c_max:.4g} N/m" in msg and "6.169e+07" in msg
    assert info.value.omega0_max_rad_s == pytest.approx(w0_max, rel=1e-12)
    assert isinstance(info.value, ValueError)
    # the symmetrical optimum ignores Omega0 and still tunes (badly) such an axis
    assert tune(stiff_rig(1e9), SO).k_rv > 0


def test_only_the_denominator_bracket_fails_between_its_root_and_the_numerators() -> None:
    te = T_SIGMA / (D2 * D3)
    w0 = 1.2 / (te * math.sqrt(D2))  # past (8)'s denominator root, before the numerators'
    with pytest.raises(TuningInfeasibleError) as info:
        damping_optimum_pi(J_V, w0, T_SIGMA, D2, D3)
    assert info.value.brackets == ("(8) denominator 1 - D2*Te^2*W0^2",)
    assert "(7)" not in str(info.value)


def test_damping_optimum_never_returns_non_positive_values() -> None:
    te = T_SIGMA / (D2 * D3)
    w0_max = 1 / (te * math.sqrt(D2))
    for w0 in np.linspace(0.0, 3 * w0_max, 601):
        try:
            result = damping_optimum_pi(J_V, float(w0), T_SIGMA, D2, D3)
        except TuningInfeasibleError:
            assert w0 >= w0_max * (1 - 1e-12)
        else:
            assert w0 <= w0_max * (1 + 1e-12)  # at the root itself rounding may leave 1e-16
            assert min(result) > 0 and all(math.isfinite(v) for v in result)


def test_force_p_gain_needs_a_spring() -> None:
    with pytest.raises(ValueError):
        force_p_gain(0.9, 0.016, I_V, J_V, 0.0, D2F)
    with pytest.raises(ValueError):
        force_p_gain(0.9, 0.016, I_V, J_V, -1.0, D2F)


def test_force_p_gain_gives_the_critically_damped_reduced_loop() -> None:
    t = tune(stiff_rig(), DO)
    w0 = t.omega0_rad_s
    k = t.k_e_omega * t.k_rf * I_V * J_V * w0**2
    # eq (10): a2 = T_ew/k, a1 = 1/k must be D2F T_ef^2 and T_ef
    assert 1 / k == pytest.approx(t.t_ef_s, rel=1e-12)
    assert t.t_e_omega_s / k == pytest.approx(D2F * t.t_ef_s**2, rel=1e-12)
    assert speed_loop_gain(t.k_rv, t.t_rv_s, J_V, w0) == pytest.approx(t.k_e_omega, rel=1e-15)


# --- eq. (4) and the damping optimum polynomial ---------------------------------------------


@pytest.mark.parametrize("c", [C_SP, C_SP * C_LS / (C_SP + C_LS), 4e7])
def test_speed_loop_is_the_third_order_damping_optimum(c: float) -> None:
    w0 = omega0_of(c)
    te, k_rv, t_rv = damping_optimum_pi(J_V, w0, T_SIGMA, D2, D3)
    # eq (4) coefficients, normalised by N = K_Rv + J T_Rv W0^2
    n = k_rv + J_V * t_rv * w0**2
    eq4 = [J_V * t_rv * T_SIGMA / n, J_V * t_rv / n, (k_rv + J_V * w0**2 * T_SIGMA) * t_rv / n, 1]
    target = [D3 * D2**2 * te**3, D2 * te**2, te, 1.0]
    assert eq4 == pytest.approx(target, rel=1e-9)
    num, den = speed_loop_polynomials(k_rv, t_rv, J_V, w0, T_SIGMA)
    assert list(den / den[-1]) == pytest.approx(target, rel=1e-9)
    assert list(num / den[-1]) == pytest.approx([k_rv * t_rv / n, k_rv / n], rel=1e-12)


def test_eq4_matches_a_derivation_from_the_blocks() -> None:
    """Plant J s^2 a + J W0^2 a = M, lag 1/(T_sig s + 1), PI K (1 + 1/(T_i s)) on w_R - w."""
    w0, k_rv, t_rv = 35.0, 0.024, 0.018
    # open loop w/e = K (T_i s + 1) s / (T_i s (T_sig s + 1) J (s^2 + W0^2)); cancel s
    num_ol = k_rv * np.array([t_rv, 1.0])
    den_ol = t_rv * J_V * np.polymul([T_SIGMA, 1.0], [1.0, 0.0, w0**2])
    num, den = speed_loop_polynomials(k_rv, t_rv, J_V, w0, T_SIGMA)
    assert list(den) == pytest.approx(list(np.polyadd(den_ol, num_ol)), rel=1e-12)
    assert list(num) == pytest.approx(list(num_ol), rel=1e-12)


def test_force_loop_poles_match_a_state_space_model() -> None:
    """States (angle, speed, torque, PI integral); tuned at one Omega0, run at another."""
    t = tune(stiff_rig(), DO)
    w0_true = 1.3 * t.omega0_rad_s
    c = w0_true**2 * I_V**2 * J_V
    e = np.array([-t.k_rf * c / I_V, -1.0, 0.0, 0.0])  # w_R - w with w_R = K_RF (0 - F)
    u = t.k_rv * e + np.array([0.0, 0.0, 0.0, t.k_rv / t.t_rv_s])
    a = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-c / (I_V**2 * J_V), 0.0, 1.0 / J_V, 0.0],
        (u - np.array([0.0, 0.0, 1.0, 0.0])) / t.t_sigma_s,
        e,
    ])
    expected = np.sort_complex(np.linalg.eigvals(a))
    got = np.sort_complex(force_loop_poles(t, J_V, I_V, w0_true))
    assert got.shape == (4,)
    np.testing.assert_allclose(got, expected, rtol=1e-9)


# --- Figs. 6 and 7: full-order force loop (16) ----------------------------------------------


def test_fig6_damping_optimum_vs_symmetrical_optimum() -> None:
    do_stiff = tune(stiff_rig(), DO)
    so_stiff = tune(stiff_rig(), SO)
    do_soft = tune(suspended_rig(), DO)
    so_soft = tune(suspended_rig(), SO)
    z = {
        name: complex_pair_damping(force_loop_poles(t, J_V, I_V, t.omega0_rad_s))
        for name, t in [("DO stiff", do_stiff), ("SO stiff", so_stiff),
                        ("DO soft", do_soft), ("SO soft", so_soft)]
    }
    for name, zs in z.items():
        print(f"Fig. 6 {name}: complex-pair damping ratios {[round(v, 3) for v in zs]}")
    assert all(len(zs) == 1 for zs in z.values())
    # DO: about 0.38-0.39 whatever the stiffness (the pair's location barely moves)
    assert z["DO stiff"][0] == pytest.approx(0.378, abs=0.005)
    assert z["DO soft"][0] == pytest.approx(0.394, abs=0.005)
    assert z["SO soft"][0] == pytest.approx(z["DO soft"][0], abs=0.002)  # same on a soft axis
    # SO on the stiff axis: less damped, 0.340
    assert z["SO stiff"][0] == pytest.approx(0.340, abs=0.005)
    assert z["SO stiff"][0] < z["DO stiff"][0] - 0.03


def test_fig6_symmetrical_optimum_degrades_faster_with_stiffness() -> None:
    w0_max = 1 / (T_SIGMA / (D2 * D3) * math.sqrt(D2))
    for r in (0.3, 0.5, 0.7):
        c = (r * w0_max) ** 2 * I_V**2 * J_V
        z_do = complex_pair_damping(force_loop_poles(tune(stiff_rig(c), DO), J_V, I_V,
                                                     r * w0_max))[0]
        z_so = complex_pair_damping(force_loop_poles(tune(stiff_rig(c), SO), J_V, I_V,
                                                     r * w0_max))[0]
        print(f"Omega0 = {r * w0_max:.1f} rad/s: DO zeta {z_do:.3f}, SO zeta {z_so:.3f}")
        assert z_so < z_do - 0.02 * r / 0.3
    # at 0.7 Omega0_max: DO 0.325, SO 0.264
    assert z_do == pytest.approx(0.325, abs=0.005)
    assert z_so == pytest.approx(0.264, abs=0.005)


def test_fig7_tuning_omega0_mismatch() -> None:
    """Tuned for a stiffer axis than the true one: slower real pole, better damped pair.
    Tuned for a softer axis: K_RF ~ 1/Omega0^2 is too large, the pair loses damping.

    These are what eq. (16) gives (docs/equations.md, "Robustness").
    """
    w0_true = omega0_of(C_SP)
    results = {}
    for factor in (0.25, 0.5, 1.0, 1.5, 2.0):
        t = tune(stiff_rig(C_SP * factor**2), DO)
        assert t.omega0_rad_s == pytest.approx(factor * w0_true, rel=1e-12)
        p = force_loop_poles(t, J_V, I_V, w0_true)
        results[factor] = (complex_pair_damping(p), real_poles(p))
        print(f"Fig. 7 tuned at {factor} x Omega0_true: zeta {complex_pair_damping(p)}, "
              f"real poles {real_poles(p)}, max Re {max(p.real):.2f}")
    z = {f: r[0][0] for f, r in results.items()}
    slowest = {f: max(r[1]) for f, r in results.items()}
    assert z[1.0] == pytest.approx(0.378, abs=0.005)
    assert z[0.5] == pytest.approx(0.122, abs=0.005)
    assert z[0.25] < 0  # unstable pair
    assert z[1.5] == pytest.approx(0.509, abs=0.005)
    assert z[0.25] < z[0.5] < z[1.0] < z[1.5]
    assert slowest[1.0] == pytest.approx(-14.47, abs=0.05)
    assert slowest[0.5] < slowest[1.0] < slowest[1.5] < slowest[2.0] < 0  # slower when over
