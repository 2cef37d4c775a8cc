"""A selection of the interlock tests over `tribo plant`: the faults live in the plant's
rig file, the console (`tribo run --io udp://...`) meets them only through the protocol's
readings, fault bits and missing replies, and trips as it does in process."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tests.controller.test_interlocks import FAULT_AT_S, PERIOD_S, RECIPE
from tests.server.bridge.conftest import PlantProcess
from tribo.server.cli import main
from tribo.server.cli.input import EXIT_FAILED


@pytest.mark.parametrize("fault,interlock,within_periods", [
    ({"type": "load_cell_saturated"}, "load_cell_saturated", 1),
    ({"type": "encoder_jump", "encoder": "vertical"}, "encoder_jump", 1),
    ({"type": "drive_fault", "drive": "disk"}, "rig_io", 1),
    ({"type": "io_timeout"}, "rig_io", 25),
])
def test_a_fault_of_the_plant_trips_the_console_over_udp(tmp_path, capsys, fault, interlock,
                                                         within_periods):
    rig_file = tmp_path / "plant-rig.json"
    rig_file.write_text(json.dumps({"faults": [{**fault, "at_s": FAULT_AT_S}]}))
    recipe_file = tmp_path / "recipe.json"
    recipe_file.write_text(json.dumps(RECIPE))
    plant = PlantProcess("--rig", str(rig_file), "--seed", "3")
    try:
        code = main(["run", str(recipe_file), "--out", str(tmp_path / "out"), "--io",
                     plant.url])
    finally:
        plant.stop()
    assert code == EXIT_FAILED, capsys.readouterr()
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["reason"].startswith(f"interlock {interlock}: "), summary["reason"]
    assert summary["interlock"]["name"] == interlock
    (event,) = [e for e in summary["events"] if e["kind"] == "interlock"][:1]
    periods_after = round(event["t_s"] / PERIOD_S) - round(FAULT_AT_S / PERIOD_S)
    assert 0 <= periods_after <= within_periods + 1, periods_after
    # the data up to the trip is kept: every period a row, the last at the run's end
    with open(tmp_path / "out" / "trace.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["samples"] > round(event["t_s"] / PERIOD_S)
    if interlock == "rig_io":  # both drives off: the last rows command no torque
        assert float(rows[-1]["vertical_torque_ref_nm"]) == 0.0
        assert float(rows[-1]["disk_torque_ref_nm"]) == 0.0


def test_the_plant_rig_file_with_faults_is_the_one_tribo_plant_serves(tmp_path):
    """A sanity check of the fixture: the same recipe without faults completes."""
    recipe_file = tmp_path / "recipe.json"
    recipe_file.write_text(json.dumps(RECIPE))
    plant = PlantProcess("--seed", "3")
    try:
        code = main(["run", str(recipe_file), "--out", str(tmp_path / "out"), "--io",
                     plant.url])
    finally:
        plant.stop()
    assert code == 0
    assert json.loads((Path(tmp_path) / "out" / "summary.json").read_text())[
        "status"] == "completed"
