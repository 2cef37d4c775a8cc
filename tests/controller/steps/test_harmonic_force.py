"""The harmonic_force step (controller.steps.harmonic_force, harmonic_force_run): the normal
force swept about its mean, its figures against what the trace holds, the friction's lag
behind the force on a pair with a memory of its load, and the refusals at their fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.random_rigs import random_rigs
from tests.refusals import assert_refused_at
from tests.simrun import run_recipe
from tribo.controller.trace import TRACE_COLUMNS

T_S = 0.002
COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}


def sweep(frequency_hz: float, amplitude_n: float = 50.0, periods: float = 10,
          learning: bool = False, rpm: float = 30) -> dict:
    return {"name": "harmonic-force", "controller": {"learning": learning}, "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "harmonic_force", "force_n": 200, "amplitude_n": amplitude_n,
         "frequency_hz": frequency_hz, "periods": periods, "rpm": rpm}]}


def from_trace(out, frequency_hz: float, column: str,
               periods: tuple[int, int] | None = None) -> tuple[float, float]:
    """(amplitude, phase in degrees against sin(2 pi f t) from the step's start) of a trace
    column over the step's whole periods after its first (or the periods [from, to)), by
    correlation with sin and cos (an estimate of its own, not the step's least squares)."""
    step = next(s for s in out.summary["steps"] if s["type"] == "harmonic_force")
    rows = np.array([r for r in out.rows if r[COL["step"]] == step["index"]])
    t = rows[:, COL["t_s"]] - rows[0, COL["t_s"]]
    first, whole = periods or (1, math.floor(t[-1] * frequency_hz + 1e-9))
    keep = (t >= first / frequency_hz - 1e-9) & (t < whole / frequency_hz - 1e-9)
    x, w = rows[keep, COL[column]], 2 * math.pi * frequency_hz * t[keep]
    x = x - x.mean()
    a, b = 2 * np.mean(x * np.sin(w)), 2 * np.mean(x * np.cos(w))
    return math.hypot(a, b), math.degrees(math.atan2(b, a))


@pytest.mark.parametrize("rig,frequency_hz", [({}, 2.0), ({"suspension": {"fitted": True}}, 5.0)],
                         ids=["reference-2Hz", "suspended-5Hz"])
def test_the_figures_are_the_traces_amplitude_and_phase(rig, frequency_hz):
    """Within 1 % and 1 degree of the trace's own. Without a learning feedforward the
    paper's cascade follows +-50 N on 200 N with these errors (measured: -20 % and -37
    degrees at 2 Hz on the reference rig, -54 % and -46 degrees at 5 Hz suspended)."""
    out = run_recipe(sweep(frequency_hz), rig)
    fig = out.figures("harmonic_force")
    assert fig["harmonic_error"] is None
    amplitude, phase = from_trace(out, frequency_hz, "normal_force_n")
    asked, phase_asked = from_trace(out, frequency_hz, "normal_force_ref_n")
    assert asked == pytest.approx(50.0, rel=1e-3)  # the trace's reference is the one asked
    assert fig["force_amplitude_n"] == pytest.approx(amplitude, rel=0.01)
    assert fig["force_phase_deg"] == pytest.approx(phase - phase_asked, abs=1.0)
    assert fig["amplitude_error_pct"] == pytest.approx(100 * (amplitude - 50) / 50, abs=1.0)
    assert fig["amplitude_error_pct"] < -10 and fig["force_phase_deg"] < -20  # the cascade
    assert fig["mu_mean"] == pytest.approx(0.35, abs=0.01)
    # a pair without memory: the friction follows the force in phase
    assert abs(fig["friction_lag_deg"]) < 1.0
    # the plot: mu and F_t against F_n, a loop over the phase
    plot = out.summary["steps"][1]["plot"]
    assert len(plot["normal_force_n"]) == 100
    # its span: twice the fundamental's amplitude and what the harmonics add (not a pure
    # tone: measured 88 N against 2 x 40 N at 2 Hz)
    assert 0.95 * 2 * amplitude <= np.ptp(plot["normal_force_n"]) < 1.25 * 2 * amplitude
    assert np.mean(plot["normal_force_n"]) == pytest.approx(fig["force_mean_n"], rel=0.01)


def test_learning_makes_the_suspended_rig_follow_at_5_hz():
    """+-50 N on 200 N at 5 Hz on the suspended rig, where the paper's cascade loses 54 %
    and 46 degrees: with the learning feedforward the last window's force is within 3 %
    and 5 degrees of the sinusoid asked (measured: within 0.5 % and 0.5 degrees after 7
    windows of 2 s, a disk revolution at 30 rpm), the error halving window by window;
    the figures are the trace's over that window; the trace's reference is the learnt one
    the loop was given, its amplitude the command the figures report."""
    out = run_recipe(sweep(5.0, periods=80, learning=True), {"suspension": {"fitted": True}})
    fig = out.figures("harmonic_force")
    assert fig["learning"] is True and fig["learning_note"] is None
    assert fig["learning_converged"] is True and fig["learning_error_pct"] <= 3.0
    assert abs(fig["amplitude_error_pct"]) <= 3.0 and abs(fig["force_phase_deg"]) <= 5.0
    learning = out.summary["steps"][1]["plot"]["learning"]
    errors = learning["error_pct"]
    assert errors[0] == pytest.approx(100 * abs(0.46 * np.exp(-0.8j) - 1), abs=8)  # the cascade's
    assert all(b < 0.62 * a for a, b in zip(errors[:5], errors[1:6], strict=True))
    assert learning["end_period"][:3] == [10, 20, 30]  # windows of 2 s
    end = learning["end_period"][-1]
    assert end == 80  # the step ended with a window, and it counts
    # the trace's reference over the last window: the command it ran on (its phase read
    # in the trace's time, a period's 3.6 degrees from the step's own at most)
    given, phase_given = from_trace(out, 5.0, "normal_force_ref_n", (end - 10, end))
    assert given == pytest.approx(fig["learning_amplitude_n"], rel=1e-3)
    offset = phase_given - fig["learning_phase_deg"]
    assert abs(offset) <= 3.7
    amplitude, phase = from_trace(out, 5.0, "normal_force_n", (end - 10, end))
    assert fig["force_amplitude_n"] == pytest.approx(amplitude, rel=0.01)
    assert fig["force_phase_deg"] == pytest.approx(phase - offset, abs=1.0)
    assert given > 1.8 * 50  # the loop is given about twice what it is asked to make


@pytest.mark.parametrize("rig", [{}, *random_rigs(20261225, 4)],
                         ids=["reference", *(f"random-{i}" for i in range(4))])
@pytest.mark.parametrize("frequency_hz", [2.0, 10.0])
def test_learning_is_stable_on_every_rig(rig, frequency_hz):
    """On the reference rig and four drawn about it (inertias, stiffness, torque lags,
    suspension), at 2 and 10 Hz: no window's error grows past the cascade's own first
    error, and the last one has converged within 3 % or the figures say why not."""
    out = run_recipe(sweep(frequency_hz, periods=30 * frequency_hz, learning=True), rig)
    fig = out.figures("harmonic_force")
    errors = out.summary["steps"][1]["plot"]["learning"]["error_pct"]
    assert max(errors[1:]) <= max(errors[0], 100.0)
    if fig["learning_converged"]:
        assert errors[-1] <= 3.0 and fig["learning_note"] is None
    else:
        assert "did not converge" in fig["learning_note"]
    print(frequency_hz, [round(e, 1) for e in errors])


def test_learning_keeps_to_the_recipes_force_limit():
    """200 +- 50 N at 5 Hz on the suspended rig under a recipe limit of 260 N: the learnt
    reference never passes it (the command's bound is the run's interlock's, not the
    rig's 1800 N), the run completes, and the figures say the learning saturated."""
    recipe = sweep(5.0, periods=100, learning=True, rpm=0)
    recipe["max_normal_force_n"] = 260
    out = run_recipe(recipe, {"suspension": {"fitted": True}})
    assert out.summary["status"] == "completed", out.summary.get("reason")
    step = next(s for s in out.summary["steps"] if s["type"] == "harmonic_force")
    rows = np.array([r for r in out.rows if r[COL["step"]] == step["index"]])
    assert rows[:, COL["normal_force_ref_n"]].max() <= 260 + 1e-9
    assert rows[:, COL["normal_force_n"]].max() < 260
    fig = step["figures"]
    assert fig["learning_converged"] is False and "at its bound, 60 N" in fig["learning_note"]


def test_a_loop_that_cannot_follow_saturates_and_says_so():
    """50 Hz on the reference rig: the force keeps a few per cent of the sweep; the learning
    stops at its bound and the figures say so, with the force bounded by it."""
    out = run_recipe(sweep(20.0, periods=400, learning=True))
    fig = out.figures("harmonic_force")
    assert fig["learning_converged"] is False
    assert "at its bound" in fig["learning_note"]
    assert fig["learning_amplitude_n"] == pytest.approx(199.0)  # pressed: 200 - 1 N
    assert fig["force_amplitude_n"] < 50


def test_the_friction_lags_the_force_by_the_pairs_load_lag():
    """A LuGre pair whose friction follows the normal force through tau_N = 20 ms: at 2 Hz
    the friction force lags the measured normal force by atan(2 pi f tau_N) = 14.1
    degrees (measured: 13.95)."""
    tau, f = 0.02, 2.0
    out = run_recipe(sweep(f), {"friction_pair": {"dynamics": {
        "model": "lugre", "normal_force_lag_s": tau}}})
    fig = out.figures("harmonic_force")
    expected = math.degrees(math.atan(2 * math.pi * f * tau))
    assert fig["friction_lag_deg"] == pytest.approx(expected, abs=1.0)
    _, phase_n = from_trace(out, f, "normal_force_n")
    _, phase_t = from_trace(out, f, "tangential_force_n")
    assert fig["friction_lag_deg"] == pytest.approx(phase_n - phase_t, abs=1.0)
    assert fig["friction_lag_s"] == pytest.approx(math.radians(expected) / (2 * math.pi * f),
                                                  rel=0.1)


def test_a_step_shorter_than_a_period_says_so():
    fig = run_recipe(sweep(1.0, periods=0.5)).figures("harmonic_force")
    assert fig["force_amplitude_n"] is None
    assert "less than one whole period" in fig["harmonic_error"]


@pytest.mark.parametrize("change,field,words", [
    ({"amplitude_n": 199.5}, "amplitude_n", "the specimen would lift"),
    ({"force_n": 1000.0, "amplitude_n": 900.0}, "amplitude_n",
     "force_n + amplitude_n = 1900 N exceeds the normal force interlock's limit 1800 N"),
    ({"frequency_hz": 60.0}, "frequency_hz", "at most 50"),
    ({"rpm": -5.0}, "rpm", "at least 0"),
    ({"bogus": 1}, "bogus", "unknown field 'bogus'"),
])
def test_refusals_name_the_field_and_the_limit(change, field, words):
    recipe = sweep(2.0)
    recipe["steps"][1].update(change)
    assert_refused_at(recipe, ("steps", 1, field), words)
