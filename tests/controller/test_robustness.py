"""The robustness analysis of the force loop (controller/robustness.py, paper Figs. 6-7).

Every figure the analysis reports is checked against `tuning.force_loop_poles` (np.roots
of the full-order loop (16)) on axes built here, and the limits against closed forms of
the reference rig, restated here so the tests do not trust the rig file.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tribo.controller.config import ControllerConfig
from tribo.controller.force_loop import force_loop_point
from tribo.controller.model import RigModel
from tribo.controller.robustness import (
    FIG7_FACTORS,
    fig6_loci,
    fig7_loci,
    robustness_analysis,
    tuning_limits,
)
from tribo.controller.sim.rig_file import RigConfig, exact_model
from tribo.controller.tuning import force_loop_poles, tune

# reference rig (docs/reference-rig.md)
J_V = 2e-4  # kg m^2
I_V = 2 * math.pi * 1e3  # rad/m
C_SP = 1e7  # N/m
T_SIGMA = 0.004  # T_m + T, s
D2 = D3 = 0.5
W0_REF = math.sqrt(C_SP / (I_V**2 * J_V))  # 35.59 rad/s
DO = ControllerConfig(tuning="damping_optimum")
SO = ControllerConfig(tuning="symmetrical_optimum")
REFERENCE = exact_model(RigConfig())


def axis(omega0_rad_s: float) -> RigModel:
    """The reference rig's model with the stiffness of eq. (5) at this Omega0."""
    c = omega0_rad_s**2 * I_V**2 * J_V
    return REFERENCE.model_copy(update={"vertical": REFERENCE.vertical.model_copy(
        update={"effective_stiffness_n_per_m": c})})


def max_re(model: RigModel, ctrl: ControllerConfig, omega0_true_rad_s: float) -> float:
    return float(max(force_loop_poles(tune(model, ctrl), J_V, I_V, omega0_true_rad_s).real))


def pair_zeta(poles: np.ndarray) -> float:
    pair = [p for p in poles if p.imag > 1e-9]
    return min(-p.real / abs(p) for p in pair)


@pytest.fixture(scope="module")
def reference() -> dict:
    return robustness_analysis(REFERENCE, DO)


def test_reference_model_is_the_paper_axis(reference) -> None:
    m = reference["model"]
    assert m["omega0_rad_s"] == pytest.approx(W0_REF, rel=1e-12)
    assert m["omega0_rad_s"] == pytest.approx(35.588, abs=1e-3)
    assert m["t_sigma_s"] == pytest.approx(T_SIGMA)


def test_damping_optimum_stability_and_feasibility_limits(reference) -> None:
    """Gains exist up to 88.39 rad/s (the (8) denominator's zero), but the full-order loop
    is unstable from 85.39 rad/s: the tuning must refuse the 3 rad/s between."""
    lim = reference["limits"]
    t_e = T_SIGMA / (D2 * D3)
    assert lim["feasibility_limit_omega0_rad_s"] == pytest.approx(1 / (t_e * math.sqrt(D2)),
                                                                  rel=1e-12)
    assert lim["feasibility_limit_omega0_rad_s"] == pytest.approx(88.388, abs=1e-3)
    w_lim = lim["stability_limit_omega0_rad_s"]
    assert w_lim == pytest.approx(85.387, abs=2e-3)
    # independently: stable just below, unstable just above, by np.roots of (16)
    assert max_re(axis(0.9999 * w_lim), DO, 0.9999 * w_lim) < 0
    assert max_re(axis(1.0001 * w_lim), DO, 1.0001 * w_lim) > 0
    assert lim["stability_limit_stiffness_n_per_m"] == pytest.approx(w_lim**2 * I_V**2 * J_V)
    assert lim["stability_limit_stiffness_n_per_m"] == pytest.approx(5.757e7, rel=1e-3)
    assert lim["margin_pct"] == pytest.approx((w_lim - W0_REF) / w_lim * 100)
    assert reference["fig6"]["damping_optimum"]["stability_limit_omega0_rad_s"] == w_lim
    assert reference["fig6"]["damping_optimum"]["feasibility_limit_omega0_rad_s"] == \
        lim["feasibility_limit_omega0_rad_s"]
    assert lim["refusal"] is None and lim["warnings"] == []


def test_symmetrical_optimum_stability_limit(reference) -> None:
    """No bracket stops the symmetrical optimum: only (16) does, at about 271 rad/s."""
    so = reference["fig6"]["symmetrical_optimum"]
    w_lim = so["stability_limit_omega0_rad_s"]
    assert w_lim == pytest.approx(270.99, abs=0.02)
    assert so["feasibility_limit_omega0_rad_s"] is None
    assert max_re(axis(0.9999 * w_lim), SO, 0.9999 * w_lim) < 0
    assert max_re(axis(1.0001 * w_lim), SO, 1.0001 * w_lim) > 0
    assert tuning_limits(REFERENCE, SO)["stability_limit_omega0_rad_s"] == pytest.approx(w_lim)


def test_fig6_damping_optimum_against_symmetrical_optimum(reference) -> None:
    """The DO's pair keeps a damping ratio near 0.39 over soft and medium axes and the SO's
    loses it faster with the stiffness, until near the DO's own limit the DO collapses: from
    76.6 rad/s the SO's pair is the better damped."""
    f6 = reference["fig6"]
    w = np.array(f6["omega0_rad_s"])
    zd = np.array(f6["damping_optimum"]["pair_damping_ratio"], dtype=float)
    zs = np.array(f6["symmetrical_optimum"]["pair_damping_ratio"], dtype=float)
    cross = f6["crossover_omega0_rad_s"]
    assert cross == pytest.approx(76.605, abs=0.01)
    below = w < cross
    assert np.all(zd[below] >= zs[below]) and np.all(zs[~below] > zd[~below])
    soft = w < 10.0
    assert np.all(np.abs(zd[soft] - 0.394) < 0.002) and np.all(np.abs(zs[soft] - 0.394) < 0.005)
    mid = (w > 20.0) & (w < 60.0)
    assert np.all(zd[mid] - zs[mid] > 0.01)
    assert f6["damping_optimum"]["at_model"]["pair_damping_ratio"] == pytest.approx(0.378, abs=1e-3)
    assert f6["symmetrical_optimum"]["at_model"]["pair_damping_ratio"] == \
        pytest.approx(0.340, abs=1e-3)
    # the crossover, independently
    for x, do_better in ((0.99 * cross, True), (1.01 * cross, False)):
        z_do = pair_zeta(force_loop_poles(tune(axis(x), DO), J_V, I_V, x))
        z_so = pair_zeta(force_loop_poles(tune(axis(x), SO), J_V, I_V, x))
        assert bool(z_do > z_so) is do_better
    # the sweep reaches the DO's bracket limit, and the loci say where it is unstable
    assert w[-1] == pytest.approx(0.99 * 88.388, abs=0.01)
    stable = np.array(f6["damping_optimum"]["stable"])
    assert stable[w < 85.38].all() and not stable[w > 85.4].any()


def test_loci_poles_are_those_of_eq16() -> None:
    """The batched eigenvalues are np.roots of (16), point by point."""
    f6 = fig6_loci(REFERENCE, DO, points=9)
    def order(poles) -> list[complex]:
        return sorted(poles, key=lambda p: (round(p.real, 6), p.imag))

    assert all(f6["damping_optimum"]["feasible"])
    for i, x in enumerate(f6["omega0_rad_s"]):
        ours = [complex(b["re_rad_s"][i], b["im_rad_s"][i])
                for b in f6["damping_optimum"]["branches"]]
        ref = force_loop_poles(tune(axis(x), DO), J_V, I_V, x)
        assert np.allclose(order(ours), order(ref), rtol=1e-8, atol=1e-8)
    t = tune(REFERENCE, DO)
    point = force_loop_point(t, J_V, I_V, 1.7 * W0_REF)
    ref = force_loop_poles(t, J_V, I_V, 1.7 * W0_REF)
    assert point["max_real_part_rad_s"] == pytest.approx(max(ref.real), rel=1e-9)
    assert point["pair_damping_ratio"] == pytest.approx(pair_zeta(ref), rel=1e-9)


def test_fig7_direction_the_equations_give(reference) -> None:
    """The model's tuning on a true axis stiffer than the model's (so tuned for an Omega0
    below the true one) loses damping and, from 2.715 x the Omega0 (7.37 x the stiffness),
    stability; on a softer one the pair is better damped and the real pole slower. The
    paper's text says it the other way round (docs/robustness.md)."""
    f7 = reference["fig7"]
    assert f7["tuned_omega0_rad_s"] == pytest.approx(W0_REF)
    hi = f7["stability_lost_above_omega0_factor"]
    assert hi == pytest.approx(2.7151, abs=1e-3)
    assert f7["stability_lost_below_omega0_factor"] is None  # any softer axis stays stable
    assert f7["stable_stiffness_factor_range"] == [None, pytest.approx(hi * hi)]
    assert hi * hi == pytest.approx(7.372, abs=5e-3)
    assert f7["unstable_when_tuned"] == "below_true"
    t = tune(REFERENCE, DO)
    assert max(force_loop_poles(t, J_V, I_V, 0.999 * hi * W0_REF).real) < 0
    assert max(force_loop_poles(t, J_V, I_V, 1.001 * hi * W0_REF).real) > 0
    f = np.array(f7["omega0_factor"])
    z = dict(zip(f.tolist(), f7["locus"]["pair_damping_ratio"], strict=True))
    real = dict(zip(f.tolist(), f7["locus"]["dominant_real_pole_rad_s"], strict=True))
    assert z[1.0] == pytest.approx(0.378, abs=1e-3)
    assert z[2.0] < z[1.0] < z[0.5]  # stiffer true axis: less damped
    assert real[0.5] > real[1.0] > real[2.0]  # softer true axis: slower real pole
    stable = np.array(f7["locus"]["stable"])
    assert stable[f < hi].all() and not stable[f > hi].any()
    assert f.min() == pytest.approx(0.25) and f.max() == pytest.approx(4.0)
    assert len(f7["true_stiffness_n_per_m"]) == len(FIG7_FACTORS)


def test_fig7_in_the_papers_framing(reference) -> None:
    """The model's axis tuned for another Omega0: unstable when tuned below 0.376 x the
    actual Omega0; when tuned above it, stable up to 2.47 x (87.9 rad/s, past the DO's own
    stability limit, where the tuning degenerates on its brackets)."""
    mt = reference["fig7"]["mistuned"]
    lo = mt["stability_lost_below_tuned_over_actual"]
    hi = mt["stability_lost_above_tuned_over_actual"]
    assert lo == pytest.approx(0.3762, abs=1e-3)
    assert hi == pytest.approx(2.4707, abs=1e-3)
    assert max_re(axis(1.001 * lo * W0_REF), DO, W0_REF) < 0
    assert max_re(axis(0.999 * lo * W0_REF), DO, W0_REF) > 0
    r = np.array(mt["tuned_over_actual"])
    z = np.array(mt["locus"]["pair_damping_ratio"], dtype=float)
    feasible = np.array(mt["locus"]["feasible"])
    assert not feasible[r * W0_REF >= 88.39].any() and feasible[r * W0_REF < 88.38].all()
    ok = (r > lo) & (r < 2.0)
    assert np.all(np.diff(z[ok]) > 0)  # tuned higher: better damped, as in (i)


def test_near_the_limit_the_tuning_warns_and_beyond_it_refuses() -> None:
    near = tuning_limits(axis(80.0), DO)
    assert near["refusal"] is None
    [warning] = near["warnings"]
    assert "Omega0 = 80 rad/s" in warning and "stability limit Omega0 = 85.39 rad/s" in warning
    assert "c = 5.757e+07 N/m" in warning and "c = 5.053e+07 N/m" in warning
    assert tuning_limits(axis(0.89 * 85.387), DO)["warnings"] == []
    assert tuning_limits(axis(0.91 * 85.387), DO)["warnings"] != []

    unstable = tuning_limits(axis(87.0), DO)
    assert unstable["warnings"] == []
    assert "no stable damping_optimum tuning" in unstable["refusal"]
    assert "Omega0 = 87 rad/s" in unstable["refusal"]
    assert "stability limit Omega0 = 85.39 rad/s (c = 5.757e+07 N/m)" in unstable["refusal"]
    assert unstable["margin_pct"] < 0

    infeasible = tuning_limits(axis(100.0), DO)
    assert "brackets' limit Omega0 = 88.39 rad/s (c = 6.169e+07 N/m)" in infeasible["refusal"]

    so = tuning_limits(axis(260.0), SO)
    assert so["refusal"] is None and "stability limit Omega0 = 271 rad/s" in so["warnings"][0]
    assert "stability limit Omega0 = 271" in tuning_limits(axis(300.0), SO)["refusal"]


@pytest.mark.parametrize("omega0_rad_s", [87.0, 100.0, 5000.0])
def test_refused_model_still_gets_a_well_formed_answer(omega0_rad_s: float) -> None:
    out = robustness_analysis(axis(omega0_rad_s), DO)
    json.dumps(out, allow_nan=False)
    assert out["limits"]["refusal"] is not None
    assert out["fig7"]["refusal"] == out["limits"]["refusal"]
    assert out["warnings"] == [out["limits"]["refusal"]]
    f7 = out["fig7"]
    assert f7["stable_stiffness_factor_range"] is None and f7["unstable_when_tuned"] is None
    assert f7["stability_lost_above_omega0_factor"] is None
    n = len(f7["omega0_factor"])
    assert all(len(b["re_rad_s"]) == n for b in f7["locus"]["branches"])
    assert not f7["locus"]["at_model"]["stable"]
    if omega0_rad_s > 88.39:  # no gains at all: an empty locus, every point null
        assert f7["locus"]["feasible"] == [False] * n
        assert all(v is None for b in f7["locus"]["branches"] for v in b["re_rad_s"])
        assert f7["locus"]["at_model"]["poles"] == [] and not f7["locus"]["at_model"]["feasible"]
    else:  # gains, but (16) unstable on the model's own axis
        assert f7["locus"]["at_model"]["feasible"]
        assert f7["locus"]["at_model"]["max_real_part_rad_s"] > 0
    # Fig. 6 does not depend on the model's own tuning
    assert out["fig6"]["damping_optimum"]["stability_limit_omega0_rad_s"] == \
        pytest.approx(85.387, abs=2e-3)
    assert out["fig6"]["omega0_rad_s"][-1] >= 1.2 * omega0_rad_s * 0.999


@pytest.mark.parametrize("model", [REFERENCE, axis(3.541), axis(80.0), axis(87.0),
                                   axis(100.0)], ids=["stiff", "suspended", "near", "unstable",
                                                      "infeasible"])
@pytest.mark.parametrize("ctrl", [DO, SO], ids=["DO", "SO"])
def test_json_has_no_nan_and_the_documented_layout(model: RigModel, ctrl: ControllerConfig
                                                   ) -> None:
    out = robustness_analysis(model, ctrl)
    json.loads(json.dumps(out, allow_nan=False))
    assert set(out) == {"model", "controller", "limits", "fig6", "fig7", "warnings"}
    assert set(out["fig6"]) == {"omega0_rad_s", "stiffness_n_per_m", "damping_optimum",
                                "symmetrical_optimum", "crossover_omega0_rad_s"}
    locus_keys = {"feasible", "stable", "branches", "pair_damping_ratio",
                  "pair_natural_frequency_rad_s", "dominant_real_pole_rad_s",
                  "max_real_part_rad_s"}
    assert set(out["fig6"]["damping_optimum"]) == locus_keys | {
        "stability_limit_omega0_rad_s", "stability_limit_stiffness_n_per_m",
        "feasibility_limit_omega0_rad_s", "at_model"}
    assert set(out["fig7"]["locus"]) == locus_keys | {"at_model"}
    assert set(out["fig7"]["mistuned"]["locus"]) == locus_keys
    assert out["controller"]["tuning"] == ctrl.tuning == out["fig7"]["tuning"]


def test_fig7_factors_are_checked() -> None:
    for bad in ([], [0.0], [-1.0], [math.nan], [math.inf]):
        with pytest.raises(ValueError, match="factors"):
            fig7_loci(REFERENCE, DO, bad)
