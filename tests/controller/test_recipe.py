"""Recipe format: validation, rig limits, sequence rules, error locations, duration estimate."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest

from tribo.controller.recipe import Recipe, RecipeError, estimate_duration_s, validate_recipe
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.controller.steps.contact import TouchdownStep
from tribo.controller.steps.force import ForceStep
from tribo.controller.steps.harmonic_speed import HarmonicSpeedStep
from tribo.controller.steps.registry import STEP_TYPES

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "stribeck-200N.json"


@pytest.fixture
def example() -> dict:
    """The example less its leading tare: the step indices below count from its touchdown
    (test_example_validates_from_text checks the whole file)."""
    data = json.loads(EXAMPLE.read_text())
    assert data["steps"][0]["type"] == "tare"
    data["steps"] = data["steps"][1:]
    return data


def refused(data, **kwargs) -> RecipeError:
    with pytest.raises(RecipeError) as info:
        validate_recipe(data, **kwargs)
    return info.value


def only_error(exc: RecipeError) -> dict:
    assert len(exc.errors) == 1, exc.errors
    return exc.errors[0]


# ------------------------------------------------------------------ the example


def test_example_validates_from_text():
    recipe = validate_recipe(EXAMPLE.read_text())
    assert recipe.name == "stribeck-200N"
    assert [s.type for s in recipe.steps] == [
        "tare", "touchdown", "record_profile", "force", "disk_speed", "harmonic_speed", "hold",
        "lift_off",
    ]
    harmonic = recipe.steps[5]
    assert isinstance(harmonic, HarmonicSpeedStep)
    assert harmonic.stribeck is True and harmonic.amplitude_rpm == 48
    assert recipe.controller.friction_compensation is True
    assert recipe.steps[1].timeout_s == 30  # default filled in


def test_example_round_trips(example):
    recipe = validate_recipe(example)
    assert validate_recipe(recipe.model_dump()) == recipe
    assert validate_recipe(recipe.model_dump_json()) == recipe


def test_example_duration_estimate(example):
    rig = RigConfig()
    recipe = validate_recipe(example, rig=rig)
    carrier_mm_s = 330 / 60 * 2 * math.pi / rig.vertical.spindle_ratio_rad_per_mm  # 5.5 mm/s
    expected = (
        0.5 / carrier_mm_s + 0.5  # touchdown over the 0.5 mm initial gap, settle
        + 60 / 1.6 + 1  # one profile revolution at 1.6 rpm
        + 1.0 + 4.0  # force, disk_speed
        + 5 / 0.2  # five harmonic periods at 0.2 Hz
        + 1.0  # hold
        + 0.5 / carrier_mm_s + 0.2  # lift_off
    )
    assert expected == pytest.approx(70.3818, abs=1e-3)
    assert estimate_duration_s(recipe, rig) == pytest.approx(expected, rel=1e-9)
    assert 60 < estimate_duration_s(recipe, rig) < 90


def test_second_touchdown_estimate_uses_lift_height():
    rig = load_rig({"vertical": {"initial_gap_mm": 1.0, "lift_height_mm": 2.0}})
    recipe = validate_recipe(
        {"name": "twice", "steps": [
            {"type": "touchdown", "force_n": 100},
            {"type": "lift_off"},
            {"type": "touchdown", "force_n": 100, "lowering_speed_rpm": 660},
        ]},
        rig=rig,
    )
    # 5.5 mm/s at 330 rpm, 11 mm/s at 660 rpm
    expected = (1.0 / 5.5 + 0.5) + (2.0 / 5.5 + 0.2) + (2.0 / 11.0 + 0.5)
    assert estimate_duration_s(recipe, rig) == pytest.approx(expected, rel=1e-9)


def test_python_construction_uses_defaults_and_default_rig():
    assert TouchdownStep(force_n=200).lowering_speed_rpm == 330
    with pytest.raises(ValueError, match="2500 N exceeds the normal force interlock's limit "
                       r"1800 N \(90 % of the load-cell normal range 2000 N\)"):
        ForceStep(force_n=2500, duration_s=1)


def test_json_schema_requires_the_type_tag():
    defs = Recipe.model_json_schema()["$defs"]
    for name in ("TouchdownStep", "ForceStep", "LiftOffStep"):
        assert defs[name]["required"][0] == "type"
        assert defs[name]["additionalProperties"] is False
    assert all(p.get("description") for p in defs["HarmonicSpeedStep"]["properties"].values())


# ------------------------------------------------------------------ field errors


@pytest.mark.parametrize(
    ("step", "field", "value", "loc", "needle"),
    [
        (2, "force_n", float("nan"), ["steps", 2, "force_n"], "finite"),
        (3, "rpm", float("inf"), ["steps", 3, "rpm"], "finite"),
        (2, "force_n", -5, ["steps", 2, "force_n"], "must be at least 1 N, got -5"),
        (2, "force_n", 0.5, ["steps", 2, "force_n"], "must be at least 1 N, got 0.5"),
        (3, "rpm", -1, ["steps", 3, "rpm"], "must be at least 0 rpm, got -1"),
        (5, "duration_s", 0, ["steps", 5, "duration_s"], "must be more than 0 s, got 0"),
        (5, "duration_s", 86401, ["steps", 5, "duration_s"], "must be at most 86400 s, got 86401"),
        (1, "revolutions", 101, ["steps", 1, "revolutions"], "must be at most 100, got 101"),
        (1, "revolutions", 0.5, ["steps", 1, "revolutions"], "must be at least 1, got 0.5"),
        (1, "rpm", 5e-324, ["steps", 1, "rpm"], "must be at least 0.01 rpm"),
        (0, "lowering_speed_rpm", 5e-324, ["steps", 0, "lowering_speed_rpm"],
         "must be at least 1 rpm"),
        (4, "frequency_hz", 51, ["steps", 4, "frequency_hz"], "must be at most 50 Hz, got 51"),
        (4, "frequency_hz", 1e-9, ["steps", 4, "frequency_hz"], "must be at least 0.001 Hz"),
        (4, "periods", 10001, ["steps", 4, "periods"], "must be at most 10000, got 10001"),
        (0, "timeout_s", 0, ["steps", 0, "timeout_s"], "must be more than 0 s, got 0"),
        (2, "force_n", True, ["steps", 2, "force_n"], "valid number"),
        (2, "force_n", "250", ["steps", 2, "force_n"], "valid number"),
        (5, "duration_s", True, ["steps", 5, "duration_s"], "valid number"),
        (0, "speed_reversal", 1, ["steps", 0, "speed_reversal"], "valid boolean"),
        (2, "force_n", 2500, ["steps", 2, "force_n"],
         "2500 N exceeds the normal force interlock's limit 1800 N"),
        (0, "force_n", 1800.5, ["steps", 0, "force_n"],
         "1800.5 N exceeds the normal force interlock's limit 1800 N"),
        (0, "lowering_speed_rpm", 7000, ["steps", 0, "lowering_speed_rpm"],
         "7000 rpm exceeds the vertical motor's rated speed 6000 rpm"),
        (3, "rpm", 2001, ["steps", 3, "rpm"], "2001 rpm exceeds the maximum disk speed 2000 rpm"),
        (1, "rpm", 2500, ["steps", 1, "rpm"], "2500 rpm exceeds the maximum disk speed 2000 rpm"),
        (4, "mean_rpm", 2100, ["steps", 4, "mean_rpm"],
         "2100 rpm exceeds the maximum disk speed 2000 rpm"),
    ],
)
def test_bad_value_names_field_and_limit(example, step, field, value, loc, needle):
    example["steps"][step][field] = value
    error = only_error(refused(example))
    assert error["loc"] == loc
    assert needle in error["msg"]


def test_error_str_reads_dotted_location(example):
    example["steps"][2]["force_n"] = 2500
    assert str(refused(example)) == (
        "steps.2.force_n: 2500 N exceeds the normal force interlock's limit 1800 N (90 % of "
        "the load-cell normal range 2000 N)")


def test_union_tag_is_stripped_from_every_location(example):
    example["steps"][2]["force_n"] = -1
    example["steps"][4]["periods"] = 0
    exc = refused(example)
    assert [e["loc"] for e in exc.errors] == [["steps", 2, "force_n"], ["steps", 4, "periods"]]
    assert all(not set(STEP_TYPES) & set(e["loc"]) for e in exc.errors)
    assert str(exc).splitlines() == [
        "steps.2.force_n: must be at least 1 N, got -1",
        "steps.4.periods: must be more than 0, got 0",
    ]


def test_nan_in_json_text_refused(example):
    text = json.dumps(example).replace('"force_n": 250', '"force_n": NaN')
    error = only_error(refused(text))
    assert error["loc"] == ["steps", 2, "force_n"]
    assert error["type"] == "finite_number"


def test_harmonic_peak_over_disk_limit_names_amplitude(example):
    example["steps"][4].update(mean_rpm=1500, amplitude_rpm=600)
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 4, "amplitude_rpm"]
    assert error["msg"].startswith("mean_rpm + amplitude_rpm = 2100 rpm exceeds the maximum "
                                   "disk speed 2000 rpm")


def test_harmonic_negative_speed_refused_naming_amplitude(example):
    example["steps"][4].update(mean_rpm=40, amplitude_rpm=48)
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 4, "amplitude_rpm"]
    assert error["type"] == "negative_speed"
    assert "48 rpm exceeds mean_rpm 40 rpm" in error["msg"]


def test_harmonic_amplitude_equal_to_mean_accepted(example):
    example["steps"][4].update(mean_rpm=48, amplitude_rpm=48)
    assert validate_recipe(example).steps[4].amplitude_rpm == 48


def test_harmonic_longer_than_a_day_refused(example):
    example["steps"][4].update(frequency_hz=0.1, periods=9000)  # 90000 s
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 4, "periods"]
    assert "90000 s" in error["msg"] and "86400 s" in error["msg"]


@pytest.mark.parametrize("index", [2, 3])
def test_ramp_longer_than_duration_refused(example, index):
    duration = example["steps"][index]["duration_s"]
    example["steps"][index]["ramp_s"] = duration + 0.5
    error = only_error(refused(example))
    assert error["loc"] == ["steps", index, "ramp_s"]
    assert f"longer than the step's duration_s {duration:g} s" in error["msg"]


def test_ramp_equal_to_duration_accepted(example):
    example["steps"][3]["ramp_s"] = 4.0
    assert validate_recipe(example).steps[3].ramp_s == 4.0


def test_unknown_field_refused_naming_it(example):
    example["steps"][2]["forc_n"] = 250
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 2, "forc_n"]
    assert error["type"] == "extra_forbidden"
    assert "allowed: type, force_n, duration_s, ramp_s" in error["msg"]


def test_unknown_top_level_and_controller_fields_refused(example):
    example["comment"] = "x"
    example["controller"]["feed_forward"] = True
    exc = refused(example)
    assert sorted(e["loc"] for e in exc.errors) == [["comment"], ["controller", "feed_forward"]]
    assert "feedforward" in next(e["msg"] for e in exc.errors if e["loc"][0] == "controller")


def test_unknown_step_type_refused(example):
    example["steps"][6] = {"type": "liftoff"}
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 6, "type"]
    assert "unknown step type 'liftoff'" in error["msg"]
    assert "lift_off" in error["msg"]


def test_missing_step_type_refused(example):
    example["steps"][5] = {"duration_s": 1.0}
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 5, "type"]
    assert "missing step type" in error["msg"]


def test_step_not_an_object_refused(example):
    example["steps"][5] = 5
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 5]


def test_controller_setting_out_of_range_refused(example):
    example["controller"]["tuning"] = "ziegler_nichols"
    error = only_error(refused(example))
    assert error["loc"] == ["controller", "tuning"]


@pytest.mark.parametrize(
    ("name", "steps", "loc", "needle"),
    [
        ("   ", [{"type": "lift_off"}], ["name"], "at least 1 character"),
        ("x" * 101, [{"type": "lift_off"}], ["name"], "at most 100 characters"),
        ("ok", [], ["steps"], "at least 1 item"),
        ("ok", [{"type": "lift_off"}] * 1001, ["steps"], "at most 1000 items"),
    ],
)
def test_name_and_step_count_limits(name, steps, loc, needle):
    error = only_error(refused({"name": name, "steps": steps}))
    assert error["loc"] == loc
    assert needle in error["msg"]


def test_name_is_stripped():
    assert validate_recipe({"name": "  run 1 ", "steps": [{"type": "lift_off"}]}).name == "run 1"


# ------------------------------------------------------------------ sequence rules


def test_force_step_before_touchdown_refused():
    error = only_error(refused({"name": "r", "steps": [
        {"type": "force", "force_n": 100, "duration_s": 1},
        {"type": "touchdown", "force_n": 100},
    ]}))
    assert error["loc"] == ["steps", 0]
    assert error["type"] == "sequence"
    assert "needs the specimen in contact" in error["msg"]


def test_force_step_after_lift_off_refused(example):
    example["steps"].append({"type": "force", "force_n": 100, "duration_s": 1})
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 7]
    assert "lifted off at steps.6" in error["msg"]


def test_record_profile_needs_contact(example):
    del example["steps"][0]
    exc = refused(example)
    # record_profile, force and the Stribeck harmonic all lack contact
    assert [e["loc"] for e in exc.errors] == [
        ["steps", 0], ["steps", 1], ["steps", 3, "stribeck"],
    ]


def test_stribeck_needs_contact_but_plain_harmonic_and_disk_speed_do_not():
    steps = [
        {"type": "disk_speed", "rpm": 33, "duration_s": 2},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 10, "frequency_hz": 1,
         "periods": 2},
        {"type": "hold", "duration_s": 1},
    ]
    assert len(validate_recipe({"name": "no-load", "steps": steps}).steps) == 3
    steps[1]["stribeck"] = True
    error = only_error(refused({"name": "no-load", "steps": steps}))
    assert error["loc"] == ["steps", 1, "stribeck"]


def test_touchdown_while_in_contact_refused(example):
    example["steps"].insert(3, {"type": "touchdown", "force_n": 200})
    error = only_error(refused(example))
    assert error["loc"] == ["steps", 3]
    assert "already in contact" in error["msg"]


def test_touchdown_again_after_lift_off_accepted(example):
    example["steps"] += [{"type": "touchdown", "force_n": 100},
                         {"type": "force", "force_n": 150, "duration_s": 2}]
    assert len(validate_recipe(example).steps) == 9


def test_feedforward_needs_a_profile(example):
    example["controller"]["feedforward"] = True
    del example["steps"][1]  # the record_profile step
    error = only_error(refused(example))
    assert error["loc"] == ["controller", "feedforward"]
    assert "record_profile" in error["msg"] and "steps.2" in error["msg"]
    recipe = validate_recipe(example, profile_available=True)
    assert recipe.controller.feedforward is True


def test_feedforward_with_profile_recorded_after_disk_start_refused(example):
    example["controller"]["feedforward"] = True
    profile = example["steps"].pop(1)
    example["steps"].insert(3, profile)  # after the disk_speed step
    error = only_error(refused(example))
    assert error["loc"] == ["controller", "feedforward"]


def test_feedforward_with_recorded_profile_accepted(example):
    example["controller"]["feedforward"] = True
    assert validate_recipe(example).controller.feedforward is True


def test_feedforward_via_context():
    data = {"name": "r", "controller": {"feedforward": True},
            "steps": [{"type": "disk_speed", "rpm": 10, "duration_s": 1}]}
    with pytest.raises(ValueError):
        Recipe.model_validate(data)
    assert Recipe.model_validate(data, context={"profile_available": True})


# ------------------------------------------------------------------ rig dependence


def test_smaller_load_cell_refuses_200_n(example):
    rig = load_rig({"load_cell": {"normal_range_n": 100}})
    assert rig.load_cell.tangential_range_n == 600  # other values keep their defaults
    exc = refused(example, rig=rig)
    assert [e["loc"] for e in exc.errors] == [["steps", 0, "force_n"], ["steps", 2, "force_n"]]
    assert exc.errors[0]["msg"] == ("200 N exceeds the normal force interlock's limit 90 N "
                                    "(90 % of the load-cell normal range 100 N)")
    assert exc.errors[0]["type"] == "rig_limit"


def test_rig_context_on_model_validate(example):
    rig = load_rig({"disk": {"rated_speed_rpm": 90}})  # 90 / 3 = 30 rpm maximum
    with pytest.raises(ValueError, match="33 rpm exceeds the maximum disk speed 30 rpm"):
        Recipe.model_validate(example, context={"rig": rig})


def test_slower_vertical_motor_refuses_lowering_speed(example):
    rig = load_rig('{"vertical": {"rated_speed_rpm": 300}}')
    error = only_error(refused(example, rig=rig))
    assert error["loc"] == ["steps", 0, "lowering_speed_rpm"]
    assert "330 rpm exceeds the vertical motor's rated speed 300 rpm" in error["msg"]


# ------------------------------------------------------------------ JSON text


def test_invalid_json_text(example):
    text = json.dumps(example)[:-2]
    exc = refused(text)
    error = only_error(exc)
    assert error["loc"] == []
    assert error["type"] == "json_invalid"
    assert error["msg"].startswith("invalid JSON recipe:")
    assert "line 1 column" in error["msg"]
    assert str(exc) == error["msg"]


def test_duplicate_json_key_refused():
    error = only_error(refused('{"name": "a", "name": "b", "steps": [{"type": "lift_off"}]}'))
    assert error["loc"] == [] and "duplicate key 'name'" in error["msg"]


def test_json_not_an_object_refused():
    error = only_error(refused("[1, 2]"))
    assert error["loc"] == []


def test_errors_are_value_errors_and_json_serialisable(example):
    example["steps"][2]["force_n"] = float("nan")
    exc = refused(example)
    assert isinstance(exc, ValueError)
    assert json.loads(json.dumps(exc.errors)) == [
        {"loc": ["steps", 2, "force_n"], "msg": "Input should be a finite number",
         "type": "finite_number"},
    ]


def test_example_is_not_mutated_by_validation(example):
    before = copy.deepcopy(example)
    validate_recipe(example)
    assert example == before


@pytest.mark.parametrize("char,named", [
    ("\x85", "U+0085 (a control character)"), ("\x9b", "U+009B (a control character)"),
    ("\u202e", "U+202E (RIGHT-TO-LEFT OVERRIDE)"), ("\u200b", "U+200B (ZERO WIDTH SPACE)"),
    ("\n", "U+000A (a control character)")])
def test_a_name_refuses_what_every_free_text_refuses(char, named):
    error = only_error(refused({"name": f"disk{char}17", "steps": [{"type": "lift_off"}]}))
    assert error["loc"] == ["name"] and error["type"] == "unprintable"
    assert error["msg"] == f"must not contain the control or format character {named}"
    name = validate_recipe({"name": "  Kranjčević 摩擦 🙂 ", "steps": [{"type": "lift_off"}]}).name
    assert name == "Kranjčević 摩擦 🙂"  # surrounding spaces removed, letters of any script kept
