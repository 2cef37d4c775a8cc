"""The store's refusals, so the web layer can map each to one HTTP status."""

from __future__ import annotations


class StoreError(Exception):
    """Base of every refusal raised by the store."""


class NotFound(StoreError, LookupError):
    """The recipe, run or profile asked for does not exist (-> 404)."""


class Conflict(StoreError, ValueError):
    """The change would break a uniqueness rule, e.g. a duplicate recipe name (-> 409)."""


class InvalidTransition(StoreError, ValueError):
    """A run status change that controller.lifecycle.RUN_TRANSITIONS does not allow (-> 409).

    The message names both states, so an operator sees what was asked and from where.
    """

    def __init__(self, run_id: int, current: str, new: str) -> None:
        self.run_id = run_id
        self.current = current
        self.new = new
        super().__init__(f"run {run_id}: cannot change status from '{current}' to '{new}'")
