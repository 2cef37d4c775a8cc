"""The saved recipes: the library an operator keeps and runs from.

Stored as they were saved, checked against the current rig whenever they are shown or
queued (`server.api.routes.recipes`): a recipe is not the console's state, only its input.
"""

from __future__ import annotations

from typing import Any

from tribo.server.storage import Store


class Recipes:
    """The store's recipes, for the API."""

    def __init__(self, store: Store) -> None:
        self._store = store

    def get(self, recipe_id: int) -> dict[str, Any] | None:
        return self._store.get_recipe(recipe_id)

    def listed(self) -> list[dict[str, Any]]:
        """Every saved recipe, by name."""
        return self._store.list_recipes()

    def create(self, name: str, body: dict[str, Any]) -> dict[str, Any]:
        return self._store.create_recipe(name, body)

    def update(self, recipe_id: int, name: str, body: dict[str, Any]) -> dict[str, Any]:
        return self._store.update_recipe(recipe_id, name=name, body=body)

    def delete(self, recipe_id: int) -> None:
        self._store.delete_recipe(recipe_id)
