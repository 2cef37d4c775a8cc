"""What the store hands out, typed: one record per kind of row, plain values (ISO 8601 dates,
JSON documents as stored). The API's models are built from these by field name
(`Model.model_validate(record)`), never key by key; a change here shows up wherever a record
is read.

JSON documents (snapshots, a summary, figures) are typed as stored (`Any`-valued mappings):
a record written by another version of the console, or by hand, is still listed; the API
decides how to show one it cannot read (`controller.run_summary.readable_summary`)."""

from __future__ import annotations

from typing import Any, TypedDict


class RunRecord(TypedDict):
    """A run: its row and its documents."""

    id: int
    rig_name: str
    status: str
    recipe_id: int | None
    recipe_snapshot: Any
    rig_snapshot: Any
    tuning_snapshot: Any
    seed: int
    queue_position: int | None
    created_at: str
    started_at: str | None
    ended_at: str | None
    reason: str | None
    current_step: int | None
    """The store's column for the step running now: the API's step_index."""
    summary: Any
    """The run's end summary (`controller.run_summary.RunSummary`) as stored."""
    estimated_duration_s: float | None
    samples_lost: int | None
    model_version_id: int | None
    queued_by: str | None
    stopped_by: str | None
    test: Any


class RecipeRecord(TypedDict):
    id: int
    name: str
    body: Any
    created_at: str
    updated_at: str


class RunEventRecord(TypedDict):
    id: int
    run_id: int
    t_s: float
    kind: str
    step: int | None
    message: str
    data: dict[str, Any]


class ConsoleEventRecord(TypedDict):
    id: int
    at: str
    kind: str
    message: str
    run_id: int | None
    data: dict[str, Any]


class ModelVersionRecord(TypedDict):
    id: int
    rig_key: str
    run_id: int | None
    created_at: str
    activated_at: str | None
    body: Any
    figures: Any


class ProfileRecord(TypedDict):
    id: int
    rig_key: str
    run_id: int | None
    created_at: str
    body: Any


class ResultRecord(TypedDict):
    run_id: int
    figures: Any
    stribeck_points: Any
    stribeck_fit: Any
    profile: Any


class UserRecord(TypedDict):
    id: int
    name: str
    role: str
    created_at: str
    has_password: bool


class OwnerRecord(TypedDict):
    """Who a password or a token belongs to."""

    id: int
    name: str
    role: str


class TokenRecord(TypedDict):
    id: int
    user: str
    label: str
    created_at: str
    created_by: str | None
    revoked_at: str | None


class AuditEntry(TypedDict):
    id: int
    rig_name: str
    at: str
    actor: str
    via: str
    token_id: int | None
    source: str | None
    action: str
    target: str | None
    status_code: int
    detail: Any
