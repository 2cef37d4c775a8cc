"""The report's content: the same dict from a stored run and from a headless folder, its
numbers checked against the trace they come from."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.server.report.conftest import TEST, WEAR
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.trace import FIRST_TRACE_COLUMNS, TRACE_COLUMNS
from tribo.server.headless.run import write_run
from tribo.server.report.content import build_content, from_folder, from_store
from tribo.server.report.scan import MAX_POINTS
from tribo.server.storage import Store
from tribo.server.storage.errors import NotFound

COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}


def _synthetic(n: int, width: int = len(TRACE_COLUMNS)) -> np.ndarray:
    """n rows at 2 ms: step 0 for the first half (mu 0.2 + a ramp), step 1 after (mu 0.5
    + a sine), sliding at 0.5 m/s, temperatures rising linearly."""
    rng = np.random.default_rng(7)
    rows = np.zeros((n, len(TRACE_COLUMNS)))
    t = np.arange(n) * 0.002
    half = n // 2
    rows[:, COL["t_s"]] = t
    rows[half:, COL["step"]] = 1
    rows[:, COL["normal_force_n"]] = 100.0 + rng.normal(0, 0.5, n)
    mu = np.where(np.arange(n) < half, 0.2 + 0.01 * t, 0.5 + 0.02 * np.sin(t))
    mu[:10] = np.nan  # not yet loaded
    rows[:, COL["friction_coefficient"]] = mu
    rows[:, COL["disk_speed_rpm"]] = 47.746  # 0.5 m/s at r = 0.1 m
    rows[:, COL["sliding_speed_m_s"]] = 0.5
    rows[:, COL["sliding_distance_m"]] = 0.5 * t
    rows[:, COL["specimen_temp_c"]] = 23.0 + 0.1 * t
    rows[:, COL["disk_temp_c"]] = 23.0 + 0.01 * t
    rows[:, COL["load_cell_temp_c"]] = 23.0
    return rows[:, :width]


@pytest.fixture
def stored(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'tribo.db'}", rig_name="synthetic")
    store.upgrade()
    rig = load_rig(None).model_dump(mode="json")
    recipe = {"name": "synthetic", "steps": [{"type": "force", "force_n": 100,
                                              "duration_s": 10},
                                             {"type": "disk_speed", "rpm": 47.746,
                                              "duration_s": 10}]}

    def make(rows: np.ndarray, figures_1: dict) -> int:
        run = store.create_run(recipe, rig, seed=0)
        store.set_status(run["id"], "running")
        store.append_trace_blocks(run["id"], [(i, rows[i * 500:(i + 1) * 500])
                                              for i in range(-(-rows.shape[0] // 500))])
        steps = [{"index": 0, "type": "force", "start_s": 0.0, "end_s": 10.0, "figures": {}},
                 {"index": 1, "type": "disk_speed", "start_s": 10.0, "end_s": 20.0,
                  "figures": figures_1}]
        store.set_results(run["id"], steps, None, None)
        store.set_status(run["id"], "completed", summary={"steps": steps, "samples":
                                                          rows.shape[0]})
        return run["id"]

    yield store, make
    store.close()


def test_step_statistics_come_from_the_figures_or_else_from_the_trace(stored):
    store, make = stored
    rows = _synthetic(10_000)
    run_id = make(rows, {"mu_mean": 0.4321, "mu_std": 0.0123})
    c = build_content(from_store(store, run_id))
    stored_rows = np.concatenate(list(store.iter_trace_rows(run_id)))  # float32 values
    first = stored_rows[stored_rows[:, COL["step"]] == 0]
    mu = first[:, COL["friction_coefficient"]]
    mu = mu[np.isfinite(mu)]
    s0, s1 = c["steps"]
    assert s0["mu_basis"] == "whole step"
    assert s0["mu_mean"] == pytest.approx(mu.mean(), abs=1e-9)
    assert s0["mu_std"] == pytest.approx(mu.std(), abs=1e-9)
    assert s0["mu_std"] > 0.01  # the ramp: not a constant
    assert s0["sliding_distance_m"] == pytest.approx(0.5 * 0.002 * (5000 - 1), rel=1e-6)
    assert (s1["mu_mean"], s1["mu_std"], s1["mu_basis"]) == (0.4321, 0.0123, "steady part")
    assert [s["number"] for s in c["steps"]] == [1, 2]
    k = c["conditions"]
    assert k["normal_force_n"] == [100.0]
    assert k["disk_speed_rpm"] == [47.746]
    assert k["track_radius_m"] == 0.1
    assert k["sliding_speed_m_s"][0] == pytest.approx(0.5, rel=1e-4)
    assert k["sliding_distance_m"] == pytest.approx(0.5 * 0.002 * 9999, rel=1e-6)
    assert k["duration_s"] == pytest.approx(0.002 * 9999)
    temps = c["temperatures"]
    assert temps["specimen_temp_c"]["start_c"] == pytest.approx(23.0)
    assert temps["specimen_temp_c"]["max_c"] == pytest.approx(23.0 + 0.1 * 0.002 * 9999,
                                                              abs=1e-4)
    assert temps["load_cell_temp_c"] == {"start_c": 23.0, "max_c": 23.0, "end_c": 23.0}


def test_series_are_bin_means_within_the_bound(stored):
    store, make = stored
    n = 9_001  # bins of 5 rows, the last one shorter
    rows = _synthetic(n)
    run_id = make(rows, {})
    c = build_content(from_store(store, run_id))
    s = c["series"]["normal_force"]
    assert 0 < len(s["t_s"]) <= MAX_POINTS
    per = math.ceil(n / MAX_POINTS)
    assert len(s["t_s"]) == math.ceil(n / per)
    assert s["t_s"][1] == pytest.approx(rows[per:2 * per, 0].mean())
    assert s["normal_force_n"][3] == pytest.approx(
        rows[3 * per:4 * per, COL["normal_force_n"]].mean(), abs=1e-4)
    mu = c["series"]["mu_vs_distance"]
    assert len(mu["sliding_distance_m"]) == len(mu["friction_coefficient"]) <= MAX_POINTS
    assert all(np.diff(mu["sliding_distance_m"]) > 0)


def test_a_run_stored_before_the_sliding_and_temperature_columns(stored):
    store, make = stored
    run_id = make(_synthetic(3000, width=FIRST_TRACE_COLUMNS), {})
    c = build_content(from_store(store, run_id))
    assert c["conditions"]["sliding_distance_m"] is None
    assert c["temperatures"]["disk_temp_c"] == {"start_c": None, "max_c": None, "end_c": None}
    assert c["series"]["mu_vs_distance"]["sliding_distance_m"] == []
    assert c["series"]["specimen_temp_c"]["t_s"] == []
    # mu still from the trace; the step slid (disk speed times the rig's track radius)
    assert c["steps"][0]["mu_mean"] == pytest.approx(0.2 + 0.01 * 1.5, abs=0.002)


def test_an_unknown_run(stored):
    store, _ = stored
    with pytest.raises(NotFound, match="no run 999"):
        from_store(store, 999)


def test_the_wear_run_states_its_test_conditions_and_wear(lab):
    c = build_content(from_store(lab.store, lab.run["id"]))
    assert c["test"] == {**TEST, "tags": TEST["tags"]}
    assert c["run"]["status"] == "completed" and c["started"]
    assert c["conditions"]["normal_force_n"] == [100.0, 120.0]
    assert c["conditions"]["disk_speed_rpm"] == [60.0]
    assert c["conditions"]["track_radius_m"] == 0.1
    assert c["conditions"]["sliding_speed_m_s"][0] == pytest.approx(2 * math.pi * 0.1)
    wear_step = next(s for s in lab.run["summary"]["steps"] if s["type"] == "wear_test")
    (wear,) = c["wear"]
    assert wear["number"] == wear_step["index"] + 1 == 2
    assert wear["force_n"] == 120.0
    for key in ("wear_depth_um", "wear_volume_mm3", "specific_wear_rate_mm3_per_n_m"):
        assert wear[key] == wear_step["figures"][key]
    assert wear["sliding_distance_m"] == pytest.approx(1.5, rel=0.01)
    step = c["steps"][1]
    assert (step["mu_mean"], step["mu_std"]) == (wear_step["figures"]["mu_mean"],
                                                 wear_step["figures"]["mu_std"])
    assert c["stribeck"]["step_number"] == 3
    assert c["stribeck"]["normal_force_n"] == pytest.approx(120.0, abs=5.0)
    assert c["temperatures"]["specimen_temp_c"]["max_c"] > c["temperatures"][
        "specimen_temp_c"]["start_c"]  # friction heats the pin
    assert c["recipe"]["steps"][1] == {"number": 2, "type": "wear_test", "parameters": {
        k: v for k, v in lab.run["recipe_snapshot"]["steps"][1].items() if k != "type"}}
    assert c["software"]["name"] == "tribo"


def test_a_headless_folder_gives_the_same_figures(tmp_path):
    rig = load_rig(None)
    summary = write_run(validate_recipe(WEAR, rig), rig, 3, tmp_path, test=TEST)
    c = build_content(from_folder(tmp_path))
    assert c["test"]["specimen"] == TEST["specimen"]
    assert c["run"]["samples"] == summary["samples"]
    assert c["conditions"]["track_radius_m"] == pytest.approx(0.1, rel=1e-4)
    wear_step = summary["steps"][1]
    assert c["wear"][0]["wear_depth_um"] == pytest.approx(wear_step["figures"]["wear_depth_um"])
    assert c["steps"][1]["mu_mean"] == pytest.approx(wear_step["figures"]["mu_mean"])
    assert c["stribeck"]["fit"] == pytest.approx(summary["stribeck_fit"])
    assert len(c["stribeck"]["points"]["sliding_speed_m_s"]) > 10


def test_a_folder_that_is_not_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="no summary.json"):
        from_folder(tmp_path)
