"""The engine as a whole: reproducibility, integration accuracy, safe ends of a run."""

from __future__ import annotations

import math
import struct

import pytest

from tests.simrun import run_recipe
from tribo.controller.engine import TRACE_COLUMNS, Engine
from tribo.controller.lifecycle import EventKind
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, load_rig
from tribo.server.headless.run import run_to_completion

EXAMPLE = {
    "name": "short",
    "controller": {"feedforward": True},
    "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "record_profile", "rpm": 6, "revolutions": 1},
        {"type": "force", "force_n": 250, "duration_s": 0.5},
        {"type": "disk_speed", "rpm": 33, "duration_s": 2.0},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
         "periods": 2, "stribeck": True},
        {"type": "lift_off"},
    ],
}


def _bits(rows) -> bytes:
    return b"".join(struct.pack(f"<{len(r)}d", *r) for r in rows)


def test_same_seed_same_trace_bit_for_bit():
    a = run_recipe(EXAMPLE, seed=7)
    rig = load_rig({})
    engine = Engine(SimulatedRigIO(rig, 7), exact_model(rig))
    rows: list[tuple] = []
    run_to_completion(engine, validate_recipe(EXAMPLE, rig), rows.append)
    assert len(rows) == len(a.rows) > 1000
    assert _bits(rows) == _bits(a.rows)  # NaN-safe: compares the IEEE bit patterns
    other = run_recipe(EXAMPLE, seed=8)
    assert _bits(other.rows) != _bits(a.rows)


def test_trace_rows_are_every_period_with_all_columns():
    out = run_recipe(EXAMPLE)
    assert out.summary["status"] == "completed"
    times = [r[0] for r in out.rows]
    assert all(len(r) == len(TRACE_COLUMNS) for r in out.rows)
    assert times[0] == 0.0
    assert max(abs(b - a - 0.002) for a, b in zip(times, times[1:], strict=False)) < 1e-9
    steps = [r[1] for r in out.rows]
    assert steps == sorted(steps)  # steps run in order, never revisited
    assert set(steps) == set(range(len(EXAMPLE["steps"]) + 1))  # + the implicit safe stop
    assert out.summary["steps"][-1]["type"] == "safe_stop"


def test_summary_has_every_step_with_times_and_figures():
    out = run_recipe(EXAMPLE)
    steps = out.summary["steps"]
    assert [s["type"] for s in steps[:-1]] == [s["type"] for s in EXAMPLE["steps"]]
    for a, b in zip(steps, steps[1:], strict=False):
        assert a["end_s"] == pytest.approx(b["start_s"])
    td = out.figures("touchdown")
    assert 0.05 < td["contact_time_s"] < 0.2  # 0.5 mm gap at 5.5 mm/s is 0.09 s
    assert td["peak_force_n"] > 200
    assert td["settling_time_s"] > 0
    prof = out.figures("record_profile")
    assert 36 < prof["profile_p2p_um"] < 48  # true surface: about 40 um
    assert "stribeck_fit" in out.summary


@pytest.mark.parametrize("case", ["touchdown", "constant_33", "constant_330", "force_step"])
def test_halving_the_integration_step_changes_figures_by_a_few_percent(case):
    recipes = {
        "touchdown": ({"type": "touchdown", "force_n": 200, "speed_reversal": False},),
        "constant_33": ({"type": "touchdown", "force_n": 200},
                        {"type": "disk_speed", "rpm": 33, "duration_s": 4.0}),
        "constant_330": ({"type": "touchdown", "force_n": 200},
                         {"type": "disk_speed", "rpm": 330, "duration_s": 4.0}),
        "force_step": ({"type": "touchdown", "force_n": 100},
                       {"type": "hold", "duration_s": 0.5},
                       {"type": "force", "force_n": 200, "duration_s": 1.0}),
    }
    recipe = {"name": case, "steps": list(recipes[case])}
    coarse = run_recipe(recipe, {"sampling": {"integration_substeps": 8}})
    fine = run_recipe(recipe, {"sampling": {"integration_substeps": 16}})
    last = recipe["steps"][-1]["type"]
    keys = {"touchdown": ["peak_force_n"], "disk_speed": ["rms_force_deviation_n",
            "peak_force_deviation_n", "disk_speed_p2p_rpm"], "force": ["rise_time_90_s"]}[last]
    for key in keys:
        a, b = coarse.figures(last)[key], fine.figures(last)[key]
        print(f"{case} {key}: {a:.4f} (8 sub-steps) vs {b:.4f} (16)")
        assert a == pytest.approx(b, rel=0.03), key


def _run_engine(recipe: dict, rig: dict | None = None, abort_at_s: float | None = None):
    rig_cfg = load_rig(rig or {})
    engine = Engine(SimulatedRigIO(rig_cfg), exact_model(rig_cfg))
    engine.start(validate_recipe(recipe, rig_cfg))
    rows = []
    while engine.state != "idle":
        rows.append(engine.step())
        if abort_at_s is not None and engine.k * engine.period_s >= abort_at_s:
            engine.abort()
            abort_at_s = None
    return engine, rows


def _safe(engine: Engine, rows) -> None:
    truth = engine.io.truth()
    assert truth.normal_force_n == 0.0  # specimen lifted
    assert abs(truth.disk_speed_rad_s) < 0.01  # disk stopped
    assert rows[-1][1] == len(engine.records) - 1


def test_abort_ends_in_the_safe_state_and_keeps_the_figures():
    recipe = {"name": "long", "steps": [{"type": "touchdown", "force_n": 300},
                                        {"type": "disk_speed", "rpm": 100, "duration_s": 60}]}
    engine, rows = _run_engine(recipe, abort_at_s=2.0)
    assert engine.status == "aborted"
    assert 2.0 < engine.k * engine.period_s < 10.0  # did not run the 60 s
    _safe(engine, rows)
    kinds = [e.kind for e in engine.events]
    assert kinds == [EventKind.RUN_STARTED, EventKind.STEP_STARTED, EventKind.TOUCHDOWN,
                     EventKind.STEP_ENDED, EventKind.STEP_STARTED, EventKind.STEP_ENDED,
                     EventKind.RUN_ABORTED,
                     EventKind.STEP_STARTED, EventKind.STEP_ENDED, EventKind.RUN_ENDED]
    assert all(type(k) is EventKind for k in kinds)  # one spelling: the enum's, never a str
    assert engine.records[1].figures["mean_disk_speed_rpm"] == pytest.approx(100, abs=1)
    assert engine.records[-1].type == "safe_stop"


def test_touchdown_without_contact_fails_and_stops_safely():
    # a carrier 30 mm above the disk cannot touch down within a 1 s timeout
    recipe = {"name": "far", "steps": [{"type": "touchdown", "force_n": 100, "timeout_s": 1.0}]}
    engine, rows = _run_engine(recipe, {"vertical": {"initial_gap_mm": 30}})
    assert engine.status == "failed"
    assert "no contact" in engine.reason
    _safe(engine, rows)


def test_load_cell_range_interlock_trips_the_run():
    # the load-cell range set just above the force reference: the touchdown impact hits it
    recipe = {"name": "trip", "steps": [{"type": "touchdown", "force_n": 250,
                                         "speed_reversal": False}]}
    engine, rows = _run_engine(recipe, {"load_cell": {"normal_range_n": 300}})
    assert engine.status == "failed"
    # the impact takes the reading past 90 % of the range and to the range itself within
    # one period: the cell is saturated, and it is not used to lift
    assert engine.reason.startswith("interlock load_cell_saturated: the load cell's normal "
                                    "channel read 300.0 N raw")
    # the first trip acted on; what else the impact tripped is recorded after it
    assert [e.data["name"] for e in engine.events if e.kind == "interlock"][0] == (
        "load_cell_saturated")
    _safe(engine, rows)


def test_friction_coefficient_column_is_nan_without_load():
    out = run_recipe({"name": "noload", "steps": [{"type": "disk_speed", "rpm": 30,
                                                   "duration_s": 0.5}]})
    mu = TRACE_COLUMNS.index("friction_coefficient")
    assert all(math.isnan(r[mu]) for r in out.rows)
    loaded = run_recipe(EXAMPLE)
    fn = TRACE_COLUMNS.index("normal_force_n")
    values = [r[mu] for r in loaded.rows if r[fn] > 100 and r[TRACE_COLUMNS.index(
        "disk_speed_rpm")] > 20]
    assert 0.33 < sum(values) / len(values) < 0.40  # mu_c = 0.35 at speed


def test_the_headless_runaway_guard_fails_the_run_and_still_stops_safely(monkeypatch):
    """run_to_completion checks its guard a block of rows at a time; it must trip in the
    very period that crosses it, and the safe stop after it must run to its end."""
    import tribo.server.headless.run as headless

    monkeypatch.setattr(headless, "MAX_RUN_S", 3.0)  # 1500 periods: inside the first block
    rig = load_rig({})
    engine = Engine(SimulatedRigIO(rig), exact_model(rig))
    recipe = {"name": "long", "steps": [{"type": "touchdown", "force_n": 200},
                                        {"type": "disk_speed", "rpm": 100, "duration_s": 60}]}
    rows: list[tuple] = []
    blocks: list[int] = []
    headless.run_to_completion(engine, validate_recipe(recipe, rig), rows.append,
                               lambda: blocks.append(len(rows)))
    assert engine.status == "failed" and "runaway guard" in engine.reason
    failed = next(e for e in engine.events if e.kind == "run_failed")
    assert failed.t_s == pytest.approx(1501 * 0.002)  # after the period that crossed it
    assert len(rows) == engine.k > 1501  # then the safe stop, to its end
    assert blocks[-1] == len(rows)  # on_block saw every row
    _safe(engine, rows)


class _HeldExecutor:
    """An executor that keeps the jobs handed to it until told to run them: shows what the
    engine does before an analysis has run (the real-time loop's worker thread)."""

    def __init__(self) -> None:
        self.jobs: list = []

    def submit(self, job):
        from concurrent.futures import Future

        future: Future = Future()
        self.jobs.append((job, future))
        return future

    def run_all(self) -> None:
        for job, future in self.jobs:
            job()
            future.set_result(None)


STRIBECK_SHORT = {"name": "stribeck-short", "steps": [
    {"type": "touchdown", "force_n": 200},
    {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
     "periods": 2, "stribeck": True},
    {"type": "lift_off"}]}


def test_the_stribeck_analysis_is_handed_off_the_period_and_gives_the_same_fit():
    """With an executor the harmonic step's end only hands the ~20 ms fit over; the run's
    summary waits for it, and the fit is the one computed inside the period."""
    rig = load_rig(None)
    recipe = validate_recipe(STRIBECK_SHORT, rig)
    inline = Engine(SimulatedRigIO(rig, 4), RigModel.build(rig))
    run_to_completion(inline, recipe)
    expected = inline.summary()
    assert 0.3 < expected["stribeck_fit"]["mu_static"] < 0.6  # a curve was fitted

    held = _HeldExecutor()
    engine = Engine(SimulatedRigIO(rig, 4), RigModel.build(rig), analysis=held)
    run_to_completion(engine, recipe)
    assert len(held.jobs) == 1  # handed over at the step's end, not run
    harmonic = next(r for r in engine.records if r.type == "harmonic_speed")
    assert "fit_mu_static" not in harmonic.figures and engine.ctx.stribeck == []
    held.run_all()
    assert engine.summary() == expected
