"""The API's routes, one module per tag; each declares the refusals it can answer with."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Path, Request
from pydantic import BaseModel

from tribo.controller.recipe import Recipe, recipe_context
from tribo.server.api.errors import validated
from tribo.server.api.models import MAX_ID
from tribo.server.console.rig_model import ActiveModel
from tribo.server.console.supervisor import Console
from tribo.server.storage.core import RIG_NAME_PATTERN
from tribo.server.storage.models import ALL_RIGS


def _console(request: Request) -> Console:
    return request.app.state.console


ConsoleDep = Annotated[Console, Depends(_console)]
RunId = Annotated[int, Path(ge=1, le=MAX_ID, description="a run's id")]
RecipeId = Annotated[int, Path(ge=1, le=MAX_ID, description="a recipe's id")]
RIG_NAME_QUERY = rf"^(\{ALL_RIGS}|{RIG_NAME_PATTERN.pattern})$"
"""A `rig_name` query parameter: a rig's name, or ALL_RIGS for every rig."""


def checked(console: Console, model: type[BaseModel], body: Any,
            active: ActiveModel | None = None) -> Any:
    """`body` validated as `model` on the rig and rig model of `active` (default: the
    console's now; the rig's limits, its stored disk profile for the feedforward, the model
    that will tune it), or a 422 naming every field."""
    active = active or console.rig_setup.active
    return validated(model, body, recipe_context(active.rig,
                                                 console.rig_setup.profile_available,
                                                 active.model))


def checked_recipe(console: Console, body: Any) -> Recipe:
    return checked(console, Recipe, body)
