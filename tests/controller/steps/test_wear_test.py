"""The wear_test step: its recipe validation, where it ends, and its wear figures against
the simulated rig's Archard wear (the plant's truth)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

from tribo.controller.engine import Engine
from tribo.controller.recipe import RecipeError, estimate_duration_s, validate_recipe
from tribo.controller.rig_io import Measurement
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, load_rig
from tribo.controller.steps.schema import MAX_STEP_DURATION_S
from tribo.controller.trace import TRACE_COLUMNS
from tribo.controller.units import RPM_TO_RAD_S
from tribo.server.headless.run import run_to_completion

TOUCHDOWN = {"type": "touchdown", "force_n": 200}
K_MM3_PER_N_M = 1e-4  # ten times the default: severe wear, large against the profile
AREA_MM2 = 2.0  # a 1.6 mm pin: 10 um of wear per metre at 200 N
FLAT = {"disk": {"profile_um": []},
        "friction_pair": {"specific_wear_rate_mm3_per_n_m": K_MM3_PER_N_M,
                          "pin_contact_area_mm2": AREA_MM2}}
"""A flat disk: the force loop holds 200 N without the profile's ripple, so the true
normal force is the reference and the plant's wear is k F s / A."""
POLYMER = {"friction_pair": {"specific_wear_rate_mm3_per_n_m": K_MM3_PER_N_M,
                             "pin_contact_area_mm2": AREA_MM2, "pin_expansion_um_per_k": 5.0}}
"""The reference disk (40 um of profile) and a pin that lengthens 5 um/K (50 mm of a
polymer at 1e-4/K): 8 K of warming are some 14 % of the wear."""
WEAR = {"type": "wear_test", "force_n": 200, "rpm": 60, "distance_m": 30.0, "ramp_s": 0.5}
SPEED_M_S = 60 * RPM_TO_RAD_S * 0.1  # 60 rpm on the reference rig's 0.1 m track radius
DISTANCE = TRACE_COLUMNS.index("sliding_distance_m")


def recipe(*steps: dict) -> dict:
    return {"name": "wear", "steps": [TOUCHDOWN, *steps]}


def errors(data: dict) -> list[dict]:
    with pytest.raises(RecipeError) as info:
        validate_recipe(data)
    return info.value.errors


# --------------------------------------------------------------------------- the recipe


@pytest.mark.parametrize("step,field,words", [
    ({"distance_m": 10.0, "duration_s": 5.0}, "duration_s", "not both"),
    ({}, "distance_m", "distance_m or duration_s"),
    ({"distance_m": 1e6, "rpm": 1.0}, "distance_m", "longer than the 86400 s"),
    ({"distance_m": -1.0}, "distance_m", "must be more than 0 m, got -1"),
    ({"duration_s": 1e5}, "duration_s", "at most 86400 s"),
    ({"duration_s": 1.0, "ramp_s": 2.0}, "ramp_s", "longer than the step's duration_s"),
    ({"distance_m": 1.0, "ramp_s": 5.0}, "ramp_s", "slides 1.5708 m, more than the step's "
     "distance_m 1 m"),
    ({"duration_s": 1.0, "rpm": 0.0}, "rpm", "must be more than 0 rpm"),
    # a speed that underflows to 0 m/s never covers the distance (the fuzz found a 500)
    ({"distance_m": 10.0, "rpm": 5e-324}, "distance_m", "last inf s, longer than"),
    ({"duration_s": 1.0, "rpm": 5000.0}, "rpm", "exceeds the maximum disk speed 2000 rpm"),
    ({"duration_s": 1.0, "force_n": 1900.0}, "force_n", "interlock's limit 1800 N"),
    ({"duration_s": 1.0, "cycles": 3}, "cycles", "unknown field 'cycles'"),
])
def test_a_wear_test_refusal_names_its_field(step, field, words):
    spec = {"type": "wear_test", "force_n": 100, "rpm": 60, **step}
    errs = errors(recipe(spec))
    assert len(errs) == 1, errs
    assert errs[0]["loc"] == ["steps", 1, field]
    assert words in errs[0]["msg"]


def test_a_wear_tests_implied_duration_at_the_limit_is_accepted():
    # 1 rpm on the 0.1 m track: 0.0105 m/s; a day of it is 904.78 m
    day_m = MAX_STEP_DURATION_S * 1.0 * RPM_TO_RAD_S * 0.1
    ok = recipe({"type": "wear_test", "force_n": 100, "rpm": 1.0, "distance_m": day_m * 0.999})
    validate_recipe(ok)
    too_long = recipe({"type": "wear_test", "force_n": 100, "rpm": 1.0,
                       "distance_m": day_m * 1.001})
    assert errors(too_long)[0]["loc"] == ["steps", 1, "distance_m"]


def test_a_wear_test_needs_the_specimen_in_contact_and_obeys_the_recipes_force_limit():
    lifted = {"name": "w", "steps": [{"type": "wear_test", "force_n": 100, "rpm": 60,
                                      "duration_s": 5}]}
    (err,) = errors(lifted)
    assert err["loc"] == ["steps", 0] and "needs the specimen in contact" in err["msg"]
    capped = {**recipe({"type": "wear_test", "force_n": 300, "rpm": 60, "duration_s": 5}),
              "max_normal_force_n": 250}
    (err,) = errors(capped)
    assert err["loc"] == ["steps", 1, "force_n"] and "max_normal_force_n 250 N" in err["msg"]


def test_a_wear_tests_force_is_the_one_a_loading_curve_after_it_starts_from():
    """The force reference a wear test leaves is what the sequence checks go by."""
    data = recipe({"type": "wear_test", "force_n": 150, "rpm": 60, "duration_s": 5},
                  {"type": "loading_curve", "max_force_n": 200})
    (err,) = errors(data)
    assert err["loc"] == ["steps", 2, "max_force_n"] and "150 N held before it" in err["msg"]


def test_a_wear_test_with_the_feedforward_needs_a_profile():
    data = {**recipe({"type": "wear_test", "force_n": 150, "rpm": 60, "duration_s": 5}),
            "controller": {"feedforward": True}}
    (err,) = errors(data)
    assert err["loc"] == ["controller", "feedforward"] and "wear_test" in err["msg"]


def test_the_run_time_estimate_of_a_wear_test():
    rig = load_rig(None)
    by_time = validate_recipe({"name": "t", "steps": [
        TOUCHDOWN, {"type": "wear_test", "force_n": 100, "rpm": 60, "duration_s": 30}]})
    by_distance = validate_recipe({"name": "d", "steps": [
        TOUCHDOWN, {"type": "wear_test", "force_n": 100, "rpm": 60, "distance_m": 100.0,
                    "ramp_s": 4.0}]})
    touchdown = estimate_duration_s(validate_recipe({"name": "td", "steps": [TOUCHDOWN]}),
                                    rig)
    assert estimate_duration_s(by_time, rig) - touchdown == pytest.approx(30.0)
    # 100 m at 0.6283 m/s is 159.15 s; a ramp from rest adds half its time
    assert estimate_duration_s(by_distance, rig) - touchdown == pytest.approx(
        100.0 / SPEED_M_S + 2.0)


def test_the_example_wear_test_is_a_valid_recipe_of_1000_m():
    example = json.loads((Path(__file__).parents[3] / "examples" / "wear-test-dry.json")
                         .read_text())
    rig = load_rig(None)
    recipe = validate_recipe(example, rig)
    wear = next(s for s in recipe.steps if s.type == "wear_test")
    assert wear.distance_m == 1000.0
    # 1000 m at 300 rpm on the 0.1 m track (3.14 m/s) is 318 s, the ramp adds 1 s
    assert 318.0 < estimate_duration_s(recipe, rig) < 330.0


# --------------------------------------------------------------------------- the rig


class WithoutThermocouples:
    """A rig whose thermocouples are not wired: the simulated rig, reading nan."""

    def __init__(self, io: SimulatedRigIO) -> None:
        self._io = io

    def read(self) -> Measurement:
        m = self._io.read()
        m.specimen_temp_c = m.disk_temp_c = m.load_cell_temp_c = math.nan
        return m

    def __getattr__(self, name: str):
        return getattr(self._io, name)


@dataclass
class WearRun:
    summary: dict
    step: dict  # the wear test's record
    true_wear_um: float  # the plant's pin wear over the step
    trace_distance_m: float  # the trace's sliding distance over the step

    @property
    def figures(self) -> dict:
        return self.step["figures"]


def run_wear(rig_overrides: dict, step: dict = WEAR, thermocouples: bool = True,
             abort_at_s: float | None = None) -> WearRun:
    rig = load_rig(rig_overrides)
    model = exact_model(rig)
    io = SimulatedRigIO(rig, 3)
    engine = Engine(io if thermocouples else WithoutThermocouples(io), model)
    seen: dict[int, tuple[float, float]] = {}  # step -> (true wear, trace distance) at entry

    def on_row(row: tuple) -> None:
        if row[1] not in seen:
            seen[row[1]] = (io.truth().wear_depth_m, row[DISTANCE])
        if abort_at_s is not None and row[0] >= abort_at_s and row[1] == 1:
            engine.abort("test abort")

    run_to_completion(engine, validate_recipe(recipe(step), rig, model=model), on_row)
    summary = engine.summary()
    record = summary["steps"][1]
    assert record["type"] == "wear_test"
    (w0, s0), (w1, s1) = seen[1], seen[2]
    return WearRun(summary, record, (w1 - w0) * 1e6, s1 - s0)


def archard_um(force_n: float, distance_m: float) -> float:
    return K_MM3_PER_N_M * force_n * distance_m / AREA_MM2 * 1e3


def test_a_wear_test_by_distance_ends_there_and_its_wear_is_archards():
    """30 m at 200 N on a flat disk: the step ends within one period's sliding past 30 m;
    the plant wore k F s / A (about 295 um) within 2 %; the estimate from the carrier's
    travel is within 10 % of what the plant wore; volume and specific wear rate follow.

    F is the force the pin pressed with, the steady part's mean measured normal force:
    the force loop's P gain follows the carrier's ramp (the 6.3 um/s the pin wears away)
    with a steady lag, 3.3 N here, so the pin presses some 1.7 % below the reference."""
    out = flat_run()
    fig = out.figures
    print(f"\nwear: true {out.true_wear_um:.2f} um, Archard "
          f"{archard_um(200, fig['sliding_distance_m']):.2f} um, estimated "
          f"{fig['wear_depth_um']:.2f} um; k {fig['specific_wear_rate_mm3_per_n_m']:.4g}")
    assert out.summary["status"] == "completed"
    period_m = SPEED_M_S * 0.002
    assert 30.0 <= fig["sliding_distance_m"] <= 30.0 + 1.05 * period_m
    assert out.trace_distance_m == pytest.approx(fig["sliding_distance_m"], abs=1.05 * period_m)
    assert fig["duration_s"] == pytest.approx(30.0 / SPEED_M_S + 0.25, abs=0.05)

    assert fig["mean_normal_force_n"] == pytest.approx(200.0, rel=0.02)
    assert out.true_wear_um == pytest.approx(
        archard_um(fig["mean_normal_force_n"], fig["sliding_distance_m"]), rel=0.02)
    assert fig["wear_depth_um"] == pytest.approx(out.true_wear_um, rel=0.10)
    assert fig["wear_volume_mm3"] == pytest.approx(fig["wear_depth_um"] * 1e-3 * AREA_MM2)
    assert fig["specific_wear_rate_mm3_per_n_m"] == pytest.approx(
        fig["wear_volume_mm3"] / (fig["mean_normal_force_n"] * fig["sliding_distance_m"]))
    assert fig["specific_wear_rate_mm3_per_n_m"] == pytest.approx(K_MM3_PER_N_M, rel=0.10)
    assert fig["mu_mean"] == pytest.approx(0.35, abs=0.005)  # the pair's mu_c at 0.63 m/s
    assert fig["thermal_correction"] is True and fig["specimen_temp_rise_k"] > 1.0
    assert "wear_error" not in fig
    series = out.step["plot"]["mu_vs_distance"]
    assert len(series["sliding_distance_m"]) <= 2000
    assert series["sliding_distance_m"][-1] == pytest.approx(30.0, abs=0.1)


def test_the_wear_estimate_takes_out_the_pins_thermal_expansion():
    """On the uneven reference disk with a pin that lengthens 5 um/K: corrected by the
    specimen thermocouple the estimate is within 10 % of the plant's wear; the same rig
    without thermocouples reads the expansion as negative wear, off by more, and says it
    was not corrected."""
    corrected = run_wear(POLYMER)
    blind = run_wear(POLYMER, thermocouples=False)
    fig, raw = corrected.figures, blind.figures
    rise = fig["specimen_temp_rise_k"]
    print(f"\nwear: true {corrected.true_wear_um:.2f} um, corrected {fig['wear_depth_um']:.2f}"
          f" um, uncorrected {raw['wear_depth_um']:.2f} um; specimen rise {rise:.2f} K")
    assert fig["thermal_correction"] is True and raw["thermal_correction"] is False
    assert raw["specimen_temp_rise_k"] is None
    assert fig["wear_depth_um"] == pytest.approx(corrected.true_wear_um, rel=0.10)
    # the plant wears the same whether or not its thermocouples are read
    assert blind.true_wear_um == pytest.approx(corrected.true_wear_um, rel=1e-6)
    # the expansion the correction took out: 5 um/K over the steady part's warming
    assert 5.0 * rise > 0.10 * corrected.true_wear_um  # more than the estimate's margin
    assert raw["wear_depth_um"] < 0.9 * blind.true_wear_um
    # an uneven disk's force ripple: the plant's wear follows the mean force it pressed
    # with (the measured one), not the reference
    assert corrected.true_wear_um == pytest.approx(
        archard_um(fig["mean_normal_force_n"], fig["sliding_distance_m"]), rel=0.02)


def test_the_reference_pairs_mild_wear_shows_under_the_disks_profile():
    """The reference rig as it is: k = 1e-5 mm^3/(N m) on a 28.3 mm^2 pin wears 1.4 um in
    20 m at 200 N, under a disk profile of 40 um peak to peak that the carrier follows at
    120 rpm (the force rippling by some 70 N rms): the means over whole revolutions take
    the profile out, and the estimate is within 10 % of the plant's wear."""
    out = run_wear({}, {"type": "wear_test", "force_n": 200, "rpm": 120, "distance_m": 20.0,
                        "ramp_s": 1.0})
    fig = out.figures
    print(f"\nwear: true {out.true_wear_um:.4f} um, estimated {fig['wear_depth_um']:.4f} um, "
          f"force ripple {fig['rms_force_deviation_n']:.1f} N rms")
    assert 1.2 < out.true_wear_um < 1.5
    assert fig["rms_force_deviation_n"] > 20.0  # the profile is felt
    assert fig["wear_depth_um"] == pytest.approx(out.true_wear_um, rel=0.10)
    assert fig["specific_wear_rate_mm3_per_n_m"] == pytest.approx(1e-5, rel=0.10)


def test_a_wear_test_by_duration_slides_at_its_speed_for_that_time():
    out = run_wear(FLAT, {"type": "wear_test", "force_n": 200, "rpm": 60, "duration_s": 8.0})
    fig = out.figures
    assert out.summary["status"] == "completed"
    assert fig["duration_s"] == pytest.approx(8.0, abs=0.002)
    assert fig["sliding_distance_m"] == pytest.approx(SPEED_M_S * 8.0, rel=0.01)
    assert fig["wear_depth_um"] == pytest.approx(out.true_wear_um, rel=0.10)


def test_an_aborted_wear_test_keeps_partial_figures():
    """Aborted 0.6 s in, inside its steady-part settling: the distance and time so far, no
    mu statistics (the steady part had not begun), no wear estimate and why."""
    early = run_wear(FLAT, abort_at_s=run_wear_start_s() + 0.6)
    fig = early.figures
    assert early.summary["status"] == "aborted"
    assert 0.0 < fig["sliding_distance_m"] < 0.6 * SPEED_M_S
    assert fig["mu_mean"] is None and fig["wear_depth_um"] is None
    assert fig["wear_volume_mm3"] is None and fig["specific_wear_rate_mm3_per_n_m"] is None
    assert "0 whole disk revolutions, fewer than 5" in fig["wear_error"]
    # aborted later, past 5 revolutions of steady part: an estimate of the part it ran
    later = run_wear(FLAT, abort_at_s=run_wear_start_s() + 8.0)
    fig = later.figures
    assert later.summary["status"] == "aborted"
    assert fig["sliding_distance_m"] < 30.0
    assert fig["wear_depth_um"] == pytest.approx(later.true_wear_um, rel=0.10)
    assert fig["mu_mean"] == pytest.approx(0.35, abs=0.005)


@cache
def flat_run() -> WearRun:
    return run_wear(FLAT)


def run_wear_start_s() -> float:
    """When the wear test begins on the flat rig (after the touchdown), s."""
    return flat_run().step["start_s"]
