"""GET /api/schema/recipe: the recipe's JSON schema with units, and the step types' labels
and traits the dashboard reads instead of restating them."""

from __future__ import annotations

from tribo.controller.recipe import Recipe
from tribo.controller.steps.family import StepTraits
from tribo.controller.steps.registry import STEP_TYPES
from tribo.server.api.routes.state import STEP_TYPES_KEY, recipe_schema, router


def test_the_schema_is_the_recipes_with_units():
    served = recipe_schema()
    plain = Recipe.model_json_schema()
    assert set(served) == {*plain, STEP_TYPES_KEY}
    assert set(served["$defs"]) == set(plain["$defs"])
    force = served["$defs"]["ForceStep"]["properties"]
    assert force["force_n"]["unit"] == "N" and force["duration_s"]["unit"] == "s"
    assert {k: v for k, v in force["force_n"].items() if k != "unit"} == (
        plain["$defs"]["ForceStep"]["properties"]["force_n"])
    items = served["properties"]["steps"]["items"]
    by_ref = {ref: tag for tag, ref in items["discriminator"]["mapping"].items()}
    assert tuple(by_ref[o["$ref"]] for o in items["oneOf"]) == STEP_TYPES  # the editor's order


def test_every_step_type_comes_with_its_label_and_traits():
    types = recipe_schema()[STEP_TYPES_KEY]
    assert list(types) == [*STEP_TYPES, "safe_stop"]
    assert types["safe_stop"]["label"] == "safe stop"
    assert types["touchdown"] == {"label": "touchdown", "traits": {
        "needs_contact": False, "needs_lifted": False, "sets_force": True,
        "holds_disk_speed": False, "turns_disk": False, "records_profile": False}}
    assert {t for t, info in types.items() if info["traits"]["holds_disk_speed"]} == {
        "disk_speed", "wear_test"}


def test_the_route_says_what_it_serves():
    (route,) = [r for r in router.routes if r.path == "/api/schema/recipe"]
    assert STEP_TYPES_KEY in route.description
    assert all(name in route.description for name in StepTraits.__dataclass_fields__)
