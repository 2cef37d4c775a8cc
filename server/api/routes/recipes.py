"""Saved recipes: create, list (each with whether it is valid on the current rig), edit,
delete, and validate without saving.

A recipe's path takes its id as an `id` segment (`IdConvertor`: digits, maybe signed), so
that `/api/recipes/validate` is never taken for a recipe whatever the method: `PUT
/api/recipes/validate` gets 405 (the path is validate's, which takes POST), not a 422 for
an id "validate". An id out of range still reaches the parameter's own check (422)."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Request
from starlette.convertors import Convertor, register_url_convertor

from tribo.controller.recipe import Recipe, RecipeError, estimate_duration_s, validate_recipe
from tribo.server.api.audit_trail import note
from tribo.server.api.diff import json_diff
from tribo.server.api.errors import json_body, responses
from tribo.server.api.models import RecipeOut, Validation
from tribo.server.api.openapi import request_body
from tribo.server.api.routes import ConsoleDep, RecipeId, checked_recipe
from tribo.server.auth.guard import OPERATOR, VIEWER
from tribo.server.console.supervisor import Console
from tribo.server.storage.records import RecipeRecord

log = logging.getLogger("tribo.api")


class IdConvertor(Convertor[str]):
    """A record's id in a path: an optionally signed decimal integer, left as text for the
    parameter's own validation (its range, with its 422); any other segment is no id, so
    a fixed sibling path (`validate`) is never read as one."""

    regex = "-?[0-9]+"

    def convert(self, value: str) -> str:
        return value

    def to_string(self, value: str) -> str:
        return str(value)


register_url_convertor("id", IdConvertor())

router = APIRouter(tags=["recipes"])

BODY = request_body(Recipe, "a recipe")


def recipe_out(r: RecipeRecord, console: Console,
               profile_available: bool | Callable[[], bool]) -> RecipeOut:
    """A stored recipe as listed: never raises, however old or odd the stored body; one
    the current rig refuses is `valid: false` with the reasons."""
    errors: list[dict[str, Any]] = []
    estimate = None
    try:
        active = console.rig_setup.active
        recipe = validate_recipe(r["body"], active.rig, profile_available=profile_available,
                                 model=active.model)
        estimate = estimate_duration_s(recipe, active.rig)
    except RecipeError as exc:
        errors = exc.errors
    except Exception as exc:  # a stored record must never break the list
        log.exception("recipe %s could not be checked", r.get("id"))
        errors = [{"loc": [], "msg": f"could not be checked: {exc}", "type": "internal"}]
    body = r["body"] if isinstance(r["body"], dict) else {"value": r["body"]}
    return RecipeOut.model_validate({**r, "recipe": body, "valid": not errors,
                                     "errors": errors, "estimated_duration_s": estimate})


def _get(console: Console, recipe_id: int) -> RecipeRecord:
    r = console.recipes.get(recipe_id)
    if r is None:
        raise HTTPException(404, f"no recipe {recipe_id}")
    return r


@router.get("/api/recipes", dependencies=[VIEWER], response_model=list[RecipeOut],
            summary="Saved recipes, by name; each says whether it is valid on the current rig")
def list_recipes(console: ConsoleDep) -> list[RecipeOut]:
    available = functools.cache(console.rig_setup.profile_available)  # asked once, if at all
    return [recipe_out(r, console, available) for r in console.recipes.listed()]


@router.post("/api/recipes", dependencies=[OPERATOR], response_model=RecipeOut, status_code=201,
             openapi_extra=BODY, responses=responses(409, 408, 413, 415, 422))
def create_recipe(console: ConsoleDep, request: Request,
                  body: Annotated[Any, Depends(json_body)]) -> RecipeOut:
    recipe = checked_recipe(console, body)
    note(request, name=recipe.name)
    saved = console.recipes.create(recipe.name, recipe.model_dump(mode="json"))
    note(request, target=f"recipe {saved['id']}")
    return recipe_out(saved, console, console.rig_setup.profile_available)


@router.post("/api/recipes/validate", dependencies=[OPERATOR],
             response_model=Validation, openapi_extra=BODY,
             responses=responses(408, 413, 415, 422),
             summary="Validate a recipe against the current rig; 422 lists every error")
def validate(console: ConsoleDep, body: Annotated[Any, Depends(json_body)]) -> Validation:
    recipe = checked_recipe(console, body)
    return Validation(estimated_duration_s=estimate_duration_s(recipe, console.rig_setup.rig))


@router.get("/api/recipes/{recipe_id:id}", dependencies=[VIEWER], response_model=RecipeOut,
            responses=responses(404, 422))
def get_recipe(console: ConsoleDep, recipe_id: RecipeId) -> RecipeOut:
    return recipe_out(_get(console, recipe_id), console, console.rig_setup.profile_available)


@router.put("/api/recipes/{recipe_id:id}", dependencies=[OPERATOR],
            response_model=RecipeOut, openapi_extra=BODY,
            responses=responses(404, 409, 408, 413, 415, 422))
def put_recipe(console: ConsoleDep, request: Request, recipe_id: RecipeId,
               body: Annotated[Any, Depends(json_body)]) -> RecipeOut:
    old = _get(console, recipe_id)
    recipe = checked_recipe(console, body)
    note(request, name=recipe.name, diff=json_diff(old["body"], recipe.model_dump(mode="json")))
    saved = console.recipes.update(recipe_id, name=recipe.name,
                                   body=recipe.model_dump(mode="json"))
    return recipe_out(saved, console, console.rig_setup.profile_available)


@router.delete("/api/recipes/{recipe_id:id}", dependencies=[OPERATOR],
               status_code=204, responses=responses(404, 422))
def delete_recipe(console: ConsoleDep, request: Request, recipe_id: RecipeId) -> None:
    note(request, name=_get(console, recipe_id)["name"])
    console.recipes.delete(recipe_id)
