"""The API's routes, one module per tag; each declares the refusals it can answer with."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Path, Request
from pydantic import BaseModel

from controller.config import RigConfig
from controller.recipe import Recipe, recipe_context
from server.api.errors import validated
from server.api.models import MAX_ID
from server.console.supervisor import Console


def _console(request: Request) -> Console:
    return request.app.state.console


ConsoleDep = Annotated[Console, Depends(_console)]
RunId = Annotated[int, Path(ge=1, le=MAX_ID, description="a run's id")]
RecipeId = Annotated[int, Path(ge=1, le=MAX_ID, description="a recipe's id")]


def checked(console: Console, model: type[BaseModel], body: Any,
            rig: RigConfig | None = None) -> Any:
    """`body` validated as `model` against `rig` (default: the console's; its limits, its
    stored disk profile for the feedforward), or a 422 naming every field."""
    return validated(model, body, recipe_context(rig or console.rig,
                                                 console.profile_available))


def checked_recipe(console: Console, body: Any) -> Recipe:
    return checked(console, Recipe, body)
