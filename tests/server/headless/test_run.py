"""Headless runs: the trace.csv a tribologist analyses per step.

Issue 8, item 7: the last row labelled with a step already carried the next step's
references (a 200 N spike in per-step analysis). Each row's step must be the step whose
references are on that row.
"""

from __future__ import annotations

import csv

import pytest

from tribo.controller.recipe import validate_recipe
from tribo.controller.sim.rig_file import load_rig
from tribo.server.headless.run import write_run

RECIPE = {"name": "steps", "steps": [
    {"type": "touchdown", "force_n": 200},
    {"type": "force", "force_n": 250, "duration_s": 0.5},
    {"type": "disk_speed", "rpm": 40, "duration_s": 0.5},
    {"type": "hold", "duration_s": 0.3},
    {"type": "force", "force_n": 120, "duration_s": 0.4},
    {"type": "lift_off"},
]}
# the references each step holds: (normal force N, disk speed rpm); index 6 is the safe stop
REFERENCES = {0: (200, 0), 1: (250, 0), 2: (250, 40), 3: (250, 40), 4: (120, 40),
              5: (0, 40), 6: (0, 0)}


def test_every_row_is_labelled_with_the_step_whose_references_it_carries(tmp_path):
    rig = load_rig(None)
    summary = write_run(validate_recipe(RECIPE, rig), rig, 2, tmp_path)
    with open(tmp_path / "trace.csv") as f:
        reader = csv.DictReader(f)
        rows = [(int(r["step"]), float(r["normal_force_ref_n"]), float(r["disk_speed_ref_rpm"]))
                for r in reader]
    assert len(rows) == summary["samples"]
    steps = [s for s, _, _ in rows]
    assert steps == sorted(steps) and set(steps) == set(REFERENCES)
    wrong = [(i, row) for i, row in enumerate(rows) if row[1:] != REFERENCES[row[0]]]
    assert not wrong, wrong[:5]
    # and the step records agree with the rows: a step starts on its first row
    for record in summary["steps"]:
        first = steps.index(record["index"])
        assert record["start_s"] == pytest.approx(first * 0.002, abs=1e-9)
