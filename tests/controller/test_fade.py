"""A long dry run of a clutch-facing-like pair (`examples/clutch-facing-rig.json`): the
specimen heats under the friction power and the pair's friction fades with it, by the
fade coefficient, as the thermocouple and the load cell measure it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.simrun import run_recipe
from tribo.controller.trace import TRACE_COLUMNS

COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}
RIG = json.loads((Path(__file__).parents[2] / "examples" / "clutch-facing-rig.json")
                 .read_text())
RECIPE = {"name": "dry run", "steps": [
    {"type": "touchdown", "force_n": 300},
    {"type": "disk_speed", "rpm": 300, "duration_s": 90.0, "ramp_s": 1.0},
    {"type": "lift_off"}]}


def test_a_long_dry_run_of_a_fading_pair_loses_friction_as_it_heats():
    out = run_recipe(RECIPE, RIG)
    assert out.summary["status"] == "completed"
    rows = np.array(out.rows)
    sliding = rows[:, COL["step"]] == 1
    t = rows[sliding, COL["t_s"]]
    mu = rows[sliding, COL["friction_coefficient"]]
    temp = rows[sliding, COL["specimen_temp_c"]]
    early = (t > t[0] + 3.0) & (t < t[0] + 6.0)
    late = t > t[-1] - 3.0
    rise_early = np.mean(temp[early]) - 23.0
    rise_late = np.mean(temp[late]) - 23.0
    print(f"\nspecimen {rise_early:.1f} K -> {rise_late:.1f} K above ambient, "
          f"mu {np.mean(mu[early]):.4f} -> {np.mean(mu[late]):.4f}")
    assert rise_late > 60.0  # a dry run at 3 m/s and 300 N heats the specimen a lot
    fade = RIG["friction_pair"]["fade_per_k"]
    expected = (1 - fade * rise_late) / (1 - fade * rise_early)
    # the thermocouple lags 1 s behind a temperature that rises ~1 K/s at most
    assert np.mean(mu[late]) / np.mean(mu[early]) == pytest.approx(expected, abs=0.01)
    assert np.mean(mu[late]) < 0.9 * np.mean(mu[early])
