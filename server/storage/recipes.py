"""Recipes: shared by every rig's console of a database, named uniquely; a run keeps its
own copy (its snapshot), so a recipe changed or deleted later changes no run."""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import Conflict, NotFound
from tribo.server.storage.models import Recipe, Run
from tribo.server.storage.records import RecipeRecord
from tribo.server.storage.types import iso, utcnow


def _recipe_dict(r: Recipe) -> RecipeRecord:
    return {"id": r.id, "name": r.name, "body": r.body,
            "created_at": iso(r.created_at), "updated_at": iso(r.updated_at)}


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ValueError("a recipe name is a non-empty string")
    return name


def _commit_recipe(s: Session, recipe: Recipe, name: str | None) -> RecipeRecord:
    """Commit a new or changed recipe; a name already taken raises Conflict, nothing kept."""
    try:
        s.commit()
    except IntegrityError:
        s.rollback()
        raise Conflict(f"a recipe named {name!r} already exists") from None
    s.refresh(recipe)  # what was stored, not the caller's objects
    return _recipe_dict(recipe)


class RecipeStore(StoreCore):
    """The store's recipes."""

    def create_recipe(self, name: str, body: dict[str, Any]) -> RecipeRecord:
        """Save a new recipe; a name already taken raises Conflict and changes nothing."""
        _check_name(name)
        with self._session() as s:
            recipe = Recipe(name=name, body=body)
            s.add(recipe)
            return _commit_recipe(s, recipe, name)

    def get_recipe(self, recipe_id: int) -> RecipeRecord | None:
        """One recipe, or None when there is no such id."""
        if not self._fits(recipe_id):
            return None
        with self._session() as s:
            recipe = s.get(Recipe, recipe_id)
            return None if recipe is None else _recipe_dict(recipe)

    def list_recipes(self) -> list[RecipeRecord]:
        """Every recipe, by name (what the recipe picker shows)."""
        with self._session() as s:
            return [_recipe_dict(r) for r in s.scalars(sa.select(Recipe).order_by(Recipe.name))]

    def update_recipe(self, recipe_id: int, name: str | None = None,
                      body: dict[str, Any] | None = None) -> RecipeRecord:
        """Rename and/or replace a recipe's body. Runs already made keep their snapshots."""
        if name is not None:
            _check_name(name)
        if not self._fits(recipe_id):
            raise NotFound(f"no recipe {recipe_id}")
        with self._session() as s:
            recipe = s.get(Recipe, recipe_id)
            if recipe is None:
                raise NotFound(f"no recipe {recipe_id}")
            if name is not None:
                recipe.name = name
            if body is not None:
                recipe.body = body
            recipe.updated_at = utcnow()
            return _commit_recipe(s, recipe, name)

    def delete_recipe(self, recipe_id: int) -> None:
        """Delete a recipe; its runs stay, with recipe_id set to NULL (they own snapshots)."""
        if not self._fits(recipe_id):
            raise NotFound(f"no recipe {recipe_id}")
        with self._session() as s, s.begin():
            # Explicit as well as ON DELETE SET NULL: correct even where FKs are not enforced.
            s.execute(sa.update(Run).where(Run.recipe_id == recipe_id).values(recipe_id=None))
            deleted = s.execute(sa.delete(Recipe).where(Recipe.id == recipe_id)).rowcount
            if not deleted:
                raise NotFound(f"no recipe {recipe_id}")
