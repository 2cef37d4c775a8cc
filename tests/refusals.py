"""Test helper: a recipe's refusals, as validation gives them."""

from __future__ import annotations

import pytest

from tribo.controller.recipe import RecipeError, validate_recipe


def refusals(recipe: dict) -> dict[tuple, str]:
    """Each refused field's location and message; the recipe must be refused."""
    with pytest.raises(RecipeError) as info:
        validate_recipe(recipe)
    return {tuple(e["loc"]): e["msg"] for e in info.value.errors}


def assert_refused_at(recipe: dict, loc: tuple, words: str) -> None:
    """Refused at `loc` with a message holding `words`."""
    errors = refusals(recipe)
    assert loc in errors, errors
    assert words in errors[loc]
