"""The accounts' roles, least to most: each can do what the one before it can, and more."""

from __future__ import annotations

from enum import StrEnum


class Role(StrEnum):
    VIEWER = "viewer"
    """Reads everything and downloads: traces, results, the rig, the audit's own runs."""
    OPERATOR = "operator"
    """Runs, aborts, recipes, the emergency stop and its reset, commissioning, faults."""
    ADMIN = "admin"
    """The rig configuration, model activation, accounts, tokens and the audit trail."""


RANK = {role: rank for rank, role in enumerate(Role)}


def allows(have: Role | str, need: Role | str) -> bool:
    """Whether an account of role `have` may do what needs `need`."""
    return RANK[Role(have)] >= RANK[Role(need)]
