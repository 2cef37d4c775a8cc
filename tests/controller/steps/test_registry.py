"""The step registry: one family per type tag, each whole (schema, state machine, label,
traits, estimate), and the recipe's rules and estimate built from the families' own; the
state machines loaded only when a run builds one."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tribo.controller.recipe import RecipeError, estimate_duration_s, validate_recipe
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.steps.base import Step
from tribo.controller.steps.contact import SAFE_STOP
from tribo.controller.steps.contact_run import SafeStop
from tribo.controller.steps.family import StepTraits
from tribo.controller.steps.registry import (
    BY_TYPE,
    FAMILIES,
    STEP_TYPES,
    behaviour,
    build_step,
    step_label,
    step_types_served,
    types_with,
)

STEP = {
    "touchdown": {"force_n": 50},
    "record_profile": {},
    "force": {"force_n": 60, "duration_s": 0.5},
    "disk_speed": {"rpm": 30, "duration_s": 2},
    "harmonic_speed": {"mean_rpm": 30, "amplitude_rpm": 10, "frequency_hz": 1, "periods": 2},
    "harmonic_force": {"force_n": 60, "amplitude_n": 20, "frequency_hz": 2, "periods": 3},
    "oscillation": {"amplitude_mm": 2, "frequency_hz": 1, "cycles": 2},
    "presliding": {"amplitude_um": 1, "frequency_hz": 2, "cycles": 2, "breakaway_mu_per_s": 1},
    "hold": {"duration_s": 1.5},
    "lift_off": {},
    "tare": {},
    "identify_drive": {"axis": "disk"},
    "loading_curve": {},
    "wear_test": {"force_n": 50, "rpm": 60, "duration_s": 3},
}
"""A valid step of each type (a new type needs its line here: the tests below take every
registered type)."""


def step(kind: str) -> dict:
    return {"type": kind, **STEP[kind]}


def recipe(*steps: dict) -> dict:
    return {"name": "registry", "steps": list(steps)}


def test_the_step_types_in_the_schemas_order():
    assert STEP_TYPES == (
        "touchdown", "record_profile", "force", "disk_speed", "harmonic_speed",
        "harmonic_force", "oscillation", "presliding", "hold", "lift_off", "tare", "identify_drive",
        "loading_curve", "wear_test",
    )
    assert set(STEP) == set(STEP_TYPES)


@pytest.mark.parametrize("family", FAMILIES, ids=lambda f: f.type)
def test_a_family_is_one_type_throughout(family):
    """The model's tag, the state machine's kind and the label agree; the built step is
    the family's behaviour, found in the `_run` module beside the family's own."""
    assert BY_TYPE[family.type] is family
    assert family.model.model_fields["type"].annotation.__args__ == (family.type,)
    machine = behaviour(family.type)
    assert machine.__module__ == family.model.__module__ + "_run"
    spec = family.model.model_validate(step(family.type))
    built = build_step(spec)
    assert type(built) is machine and isinstance(built, Step)
    assert built.kind == family.type
    assert step_label(family.type) == family.label == family.type  # as the dashboard shows


def test_reading_a_recipe_loads_no_state_machine():
    """The recipe's schema, rules and estimate need neither the state machines nor what
    they import (numba, numpy): the console's and the CLI's start-up time."""
    code = ("import sys, tribo.controller.recipe\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'numpy') "
            "or m.endswith('_run') or m in ('tribo.controller.steps.base', "
            "'tribo.controller.steps.figures')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip()
    assert out == "[]"


def test_the_safe_stop_has_its_own_type_and_label():
    assert SafeStop().kind == SAFE_STOP == "safe_stop"
    assert step_label(SAFE_STOP) == "safe stop"
    assert SAFE_STOP not in BY_TYPE  # no recipe asks for it: every run ends with it
    assert step_label("from_another_version") == "from_another_version"


def test_the_traits_the_report_and_the_dashboard_read():
    assert types_with("sets_force") == {"touchdown", "force", "harmonic_force", "wear_test"}
    assert types_with("holds_disk_speed") == {"disk_speed", "wear_test"}
    assert types_with("turns_disk") == {"disk_speed", "harmonic_speed", "harmonic_force",
                                        "oscillation", "wear_test"}
    assert types_with("needs_contact") == {"force", "harmonic_force", "oscillation",
                                           "presliding", "record_profile", "loading_curve",
                                           "wear_test"}
    assert types_with("needs_lifted") == {"tare", "identify_drive"}
    assert types_with("records_profile") == {"record_profile"}
    with pytest.raises(ValueError, match="no step trait 'sets_speed'"):
        types_with("sets_speed")


def test_the_served_step_types_are_every_family_then_the_safe_stop():
    served = step_types_served()
    assert list(served) == [*STEP_TYPES, SAFE_STOP]
    assert served[SAFE_STOP] == {"label": "safe stop", "traits": StepTraits().as_dict()}
    assert served["wear_test"]["traits"] == {
        "needs_contact": True, "needs_lifted": False, "sets_force": True,
        "holds_disk_speed": True, "turns_disk": True, "records_profile": False}
    assert all(set(s["traits"]) == set(StepTraits.__dataclass_fields__)
               for s in served.values())


@pytest.mark.parametrize("kind", sorted(types_with("needs_contact")))
def test_a_step_that_needs_contact_is_refused_before_a_touchdown_and_after_a_lift_off(kind):
    for steps in ([step(kind)], [step("touchdown"), step("lift_off"), step(kind)]):
        with pytest.raises(RecipeError) as info:
            validate_recipe(recipe(*steps))
        (error,) = info.value.errors
        assert error["loc"] == ["steps", len(steps) - 1]
        assert f"a {kind} step needs the specimen in contact" in error["msg"]
    validate_recipe(recipe(step("touchdown"), step(kind)))


@pytest.mark.parametrize("kind", sorted(types_with("needs_lifted")))
def test_a_step_that_needs_the_specimen_lifted_is_refused_in_contact(kind):
    with pytest.raises(RecipeError) as info:
        validate_recipe(recipe(step("touchdown"), step(kind)))
    (error,) = info.value.errors
    assert error["loc"] == ["steps", 1]
    assert error["msg"] == (f"a {kind} step needs the specimen lifted, but it is in contact "
                            "since steps.0; add a lift_off step before it")
    validate_recipe(recipe(step(kind)))


@pytest.mark.parametrize("kind", sorted(types_with("sets_force")))
def test_a_step_that_sets_the_force_is_held_to_the_recipes_limit(kind):
    steps = [step(kind)] if kind == "touchdown" else [step("touchdown"), step(kind)]
    with pytest.raises(RecipeError) as info:
        validate_recipe({**recipe(*steps), "max_normal_force_n": 40})
    # the most it presses (a harmonic force's mean plus its amplitude), at its field
    peak = steps[-1]["force_n"] + steps[-1].get("amplitude_n", 0)
    field = BY_TYPE[kind].peak_force_field
    assert field == ("amplitude_n" if kind == "harmonic_force" else "force_n")
    assert {(tuple(e["loc"]), e["msg"]) for e in info.value.errors} >= {
        (("steps", len(steps) - 1, field),
         f"{peak} N exceeds the recipe's max_normal_force_n 40 N")}


@pytest.mark.parametrize("kind", sorted(types_with("turns_disk")))
def test_a_step_that_turns_the_disk_under_the_feedforward_needs_a_profile(kind):
    steps = [step("touchdown"), step(kind)]
    body = {**recipe(*steps), "controller": {"feedforward": True}}
    with pytest.raises(RecipeError) as info:
        validate_recipe(body)
    (error,) = info.value.errors
    assert error["loc"] == ["controller", "feedforward"]
    assert f"before steps.1 (the first {kind} step)" in error["msg"]
    validate_recipe(body, profile_available=True)
    validate_recipe({**body, "steps": [step("touchdown"), step("record_profile"), step(kind)]})


def test_the_estimate_is_the_sum_of_each_familys_plan():
    """Each family adds its own time: a timed step exactly its duration_s, and every type
    something (the whole recipe's estimate the sum of its steps')."""
    rig = load_rig(None)

    def estimate(*steps: dict) -> float:
        return estimate_duration_s(validate_recipe(recipe(*steps)), rig)

    base = estimate(step("touchdown"))
    assert estimate(step("touchdown"), step("hold")) - base == pytest.approx(1.5)
    assert estimate(step("touchdown"), step("force")) - base == pytest.approx(0.5)
    assert estimate(step("touchdown"), step("wear_test")) - base == pytest.approx(3.0)
    assert estimate(step("touchdown"), step("harmonic_speed")) - base == pytest.approx(2.0)
    assert estimate(step("tare")) == pytest.approx(0.5)
    for kind in STEP_TYPES:
        if kind in ("touchdown", "tare") or kind in types_with("needs_lifted"):
            continue
        assert estimate(step("touchdown"), step(kind)) > base, kind
    assert estimate(step("identify_drive")) > 0.0
