"""The oscillation step (controller.steps.oscillation, oscillation_run): the disk
reciprocating through zero speed, mu per direction at mid-stroke and the energy per cycle
against what the trace holds, on the static and a LuGre pair; a stroke the disk did not
follow said so; the refusals at their fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.refusals import assert_refused_at
from tests.simrun import run_recipe
from tribo.controller.stribeck import stribeck_mu
from tribo.controller.trace import TRACE_COLUMNS

T_S = 0.002
RADIUS_M = 0.1
COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}
LUGRE = {"friction_pair": {"dynamics": {"model": "lugre"}}}


def stroke(amplitude_mm: float, frequency_hz: float, cycles: float = 6) -> dict:
    return {"name": "oscillation", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "oscillation", "amplitude_mm": amplitude_mm, "frequency_hz": frequency_hz,
         "cycles": cycles}]}


def expected_from_trace(out, frequency_hz: float) -> dict[str, float]:
    """From the trace alone: per cycle after the first, the reference pair's mu at the
    measured mid-stroke speeds in each direction, and the friction force's work."""
    step = next(s for s in out.summary["steps"] if s["type"] == "oscillation")
    rows = np.array([r for r in out.rows if r[COL["step"]] == step["index"]])
    t = rows[:, COL["t_s"]] - rows[0, COL["t_s"]]
    x = np.unwrap(np.radians(rows[:, COL["disk_angle_deg"]])) * RADIUS_M
    v = rows[:, COL["sliding_speed_m_s"]]
    ft = rows[:, COL["tangential_force_n"]]
    forward, backward, work = [], [], []
    for k in range(1, math.floor(t[-1] * frequency_hz + 1e-9)):
        c = (t >= k / frequency_hz - 1e-9) & (t < (k + 1) / frequency_hz - 1e-9)
        half = 0.5 * np.ptp(x[c])
        mid = c & (np.abs(x - (x[c].min() + half)) <= 0.25 * half)
        g = stribeck_mu(np.abs(v), 0.45, 0.35, 0.05, 1.0, 0.0)
        forward.append(np.mean(g[mid & (v > 0)]))
        backward.append(np.mean(g[mid & (v < 0)]))
        work.append(np.sum(ft[c] * v[c]) * T_S)
    return {"mu_forward": float(np.mean(forward)), "mu_backward": float(np.mean(backward)),
            "energy_per_cycle_j": float(np.mean(work))}


@pytest.mark.parametrize("rig", [{}, LUGRE], ids=["static", "lugre"])
@pytest.mark.parametrize("amplitude_mm,frequency_hz", [(5.0, 1.0), (20.0, 0.5)])
def test_mu_per_direction_and_energy_are_the_pairs(rig, amplitude_mm, frequency_hz):
    """The stroke followed within 5 %; mu in each direction within 0.01 of the pair's curve
    at the mid-stroke speeds measured; the energy per cycle the trace's work within 1 %."""
    out = run_recipe(stroke(amplitude_mm, frequency_hz), rig)
    fig = out.figures("oscillation")
    assert fig["oscillation_error"] is None and fig["oscillation_note"] is None
    assert fig["stroke_followed"] is True
    assert fig["stroke_amplitude_mm"] == pytest.approx(amplitude_mm, rel=0.05)
    assert fig["cycles_analysed"] == 5
    want = expected_from_trace(out, frequency_hz)
    assert fig["mu_forward"] == pytest.approx(want["mu_forward"], abs=0.01)
    assert fig["mu_backward"] == pytest.approx(want["mu_backward"], abs=0.01)
    assert fig["energy_per_cycle_j"] == pytest.approx(want["energy_per_cycle_j"], rel=0.01)
    # the work of friction over a stroke of 4 amplitudes at about mu 0.4 and 200 N
    assert fig["energy_per_cycle_j"] == pytest.approx(
        4 * amplitude_mm * 1e-3 * 200 * 0.5 * (fig["mu_forward"] + fig["mu_backward"]),
        rel=0.1)
    loop = out.summary["steps"][1]["plot"]
    assert len(loop["displacement_mm"]) == 100
    assert np.ptp(loop["displacement_mm"]) == pytest.approx(2 * amplitude_mm, rel=0.05)
    assert max(loop["tangential_force_n"]) > 0 > min(loop["tangential_force_n"])


def test_a_stroke_the_disk_cannot_follow_is_said_so():
    """1 mm at 5 Hz under 200 N: the speed loop does not break the pad away within a
    half-cycle, the disk barely moves, and the figures say the test was not made."""
    fig = run_recipe(stroke(1.0, 5.0)).figures("oscillation")
    assert fig["stroke_followed"] is False
    assert fig["stroke_error_pct"] < -20
    assert "did not follow the stroke" in fig["oscillation_note"]


@pytest.mark.parametrize("change,field,words", [
    ({"amplitude_mm": 50.0, "frequency_hz": 20.0}, "frequency_hz",
     "a reversal the disk cannot make in time"),
    ({"amplitude_mm": 1000.0, "frequency_hz": 20.0}, "frequency_hz",
     "exceeds the maximum disk speed"),
    ({"amplitude_mm": 0.0}, "amplitude_mm", "must be more than 0 mm, got 0"),
    ({"cycles": 0.5}, "cycles", "at least 1"),
])
def test_refusals_name_the_field_and_the_limit(change, field, words):
    recipe = stroke(5.0, 1.0)
    recipe["steps"][1].update(change)
    assert_refused_at(recipe, ("steps", 1, field), words)
