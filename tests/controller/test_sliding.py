"""The trace's sliding quantities: the sliding distance of a run is 2 pi r times the disk's
revolutions, counted from the disk encoder, within its resolution; the sliding speed is the
disk speed at the track radius."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribo.controller.engine import Engine
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.controller.units import RPM_TO_RAD_S
from tribo.server.headless.run import run_to_completion

COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}
RECIPE = {"name": "slide", "steps": [{"type": "touchdown", "force_n": 100},
                                     {"type": "disk_speed", "rpm": 60, "duration_s": 4.0},
                                     {"type": "disk_speed", "rpm": 0, "duration_s": 1.0}]}


def run(recipe: dict = RECIPE) -> tuple[Engine, np.ndarray]:
    rig = load_rig(None)
    model = exact_model(rig)
    engine = Engine(SimulatedRigIO(rig, seed=2), model)
    rows: list[tuple] = []
    run_to_completion(engine, validate_recipe(recipe, rig, model=model), rows.append)
    return engine, np.array(rows)


def test_the_sliding_distance_is_two_pi_r_times_the_revolutions():
    engine, rows = run()
    rig = engine.io.rig
    radius = rig.disk.track_radius_m
    count_m = 2 * math.pi / rig.disk.disk_encoder_counts_per_rev * radius
    true_angle = engine.io.truth().disk_angle_rad
    revolutions = true_angle / (2 * math.pi)
    assert revolutions > 3.5  # 4 s at 60 rpm, less the start
    distance = rows[:, COL["sliding_distance_m"]]
    # the disk never turned back (each increment counted as it came): the distance is the
    # net angle's, to within the two counts that quantise its start and end
    angle = np.unwrap(np.radians(rows[:, COL["disk_angle_deg"]]))
    assert np.all(np.diff(angle) >= -1e-9)
    assert distance[-1] == pytest.approx(2 * math.pi * radius * revolutions, abs=2 * count_m)
    assert distance[0] == 0.0 and np.all(np.diff(distance) >= 0)


def test_the_sliding_speed_is_the_disk_speed_at_the_track_radius():
    engine, rows = run()
    radius = engine.io.rig.disk.track_radius_m
    steady = rows[:, COL["step"]] == 1
    speed = rows[steady, COL["sliding_speed_m_s"]]
    rpm = rows[steady, COL["disk_speed_rpm"]]
    assert speed == pytest.approx(rpm * RPM_TO_RAD_S * radius, rel=1e-6, abs=1e-9)
    assert np.mean(speed[-1000:]) == pytest.approx(60 * RPM_TO_RAD_S * radius, rel=0.01)


def test_a_new_run_counts_its_distance_from_zero():
    engine, rows = run()
    rig = engine.io.rig
    second: list[tuple] = []
    run_to_completion(engine, validate_recipe(RECIPE, rig, model=engine.rig), second.append)
    assert second[0][COL["sliding_distance_m"]] == 0.0
    assert second[-1][COL["sliding_distance_m"]] == pytest.approx(
        rows[-1, COL["sliding_distance_m"]], rel=0.05)


def test_the_temperature_columns_are_the_thermocouples_and_rise_under_friction():
    engine, rows = run()
    ambient = engine.io.rig.thermal.ambient_temp_c
    specimen = rows[:, COL["specimen_temp_c"]]
    assert abs(np.mean(specimen[:50]) - ambient) < 0.05
    assert np.mean(specimen[-50:]) > np.mean(specimen[:50])  # heated by the friction power
    for name in ("disk_temp_c", "load_cell_temp_c"):
        assert np.all(np.abs(rows[:, COL[name]] - ambient) < 5.0)
