"""Rig models: what commissioning measured, and which version tunes the runs."""

from __future__ import annotations

import logging
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query

from tribo.controller.commissioning_recipe import commissioning_recipe
from tribo.controller.config import ControllerConfig
from tribo.controller.tuning import TuningInfeasibleError, stable_tuning
from tribo.server.api.errors import responses
from tribo.server.api.models import (
    MAX_ID,
    ActiveModelOut,
    ModelVersionDetail,
    ModelVersionOut,
    ModelVersionPage,
)
from tribo.server.api.routes import ConsoleDep
from tribo.server.auth.guard import ADMIN, VIEWER
from tribo.server.console.rig_model import ActiveModel, rig_key
from tribo.server.console.supervisor import Console
from tribo.server.storage.records import ModelVersionRecord

log = logging.getLogger("tribo.api")

router = APIRouter(tags=["rig model"])

VersionId = Annotated[int, Path(ge=1, le=MAX_ID, description="a rig-model version's id")]


def stored_version(console: Console, version_id: int) -> ModelVersionRecord:
    """A stored rig-model version, or a 404."""
    v = console.records.model_version(version_id)
    if v is None:
        raise HTTPException(404, f"no rig-model version {version_id}")
    return v


def tuning_of(active: ActiveModel) -> dict[str, Any]:
    """The tuning the default controllers get from a model, or why they get none."""
    try:
        return {"tuning": stable_tuning(active.model, ControllerConfig()).as_dict(),
                "refusal": None}
    except TuningInfeasibleError as exc:
        return {"tuning": None, "refusal": str(exc)}


def version_out(v: ModelVersionRecord, console: Console) -> ModelVersionOut:
    """A stored version as listed: the record's fields by name (never raises on an odd
    stored body)."""
    active = console.rig_setup.active
    body = v["body"] if isinstance(v["body"], dict) else {"value": v["body"]}
    figures = v["figures"] if isinstance(v["figures"], dict) or v["figures"] is None else {
        "value": v["figures"]}
    return ModelVersionOut.model_validate({
        **v, "parameters": body, "figures": figures, "active": v["id"] == active.version_id,
        "current_rig": v["rig_key"] == rig_key(active.rig)})


def active_out(active: ActiveModel) -> ActiveModelOut:
    return ActiveModelOut(**active.as_dict(), **tuning_of(active))


@router.get("/api/rig/model", dependencies=[VIEWER], response_model=ActiveModelOut,
            summary="The rig model that tunes the runs queued now, and its tuning",
            description="Before the rig is commissioned (no version activated on the current "
            "rig configuration) this is the nominal model: `source` nominal, `version_id` "
            "null, the reference rig's design values.")
def get_active_model(console: ConsoleDep) -> ActiveModelOut:
    return active_out(console.rig_setup.active)


@router.get("/api/rig/models", dependencies=[VIEWER],
            response_model=ModelVersionPage, responses=responses(422),
            summary="Rig-model versions, newest first",
            description="Each successful commissioning run (its identification steps all "
            "gave figures) stores one, not active until activated. `all_rigs` false: only "
            "those identified on the current rig configuration.")
def list_models(console: ConsoleDep, all_rigs: bool = False,
                limit: Annotated[int, Query(ge=1, le=500)] = 50,
                offset: Annotated[int, Query(ge=0, le=2**62)] = 0) -> ModelVersionPage:
    key = None if all_rigs else rig_key(console.rig_setup.rig)
    records = console.records
    items = records.model_versions(key, limit=limit, offset=offset)
    return ModelVersionPage(total=records.count_model_versions(key), limit=limit, offset=offset,
                            items=[version_out(v, console) for v in items])


@router.get("/api/rig/models/{version_id}", dependencies=[VIEWER],
            response_model=ModelVersionDetail,
            responses=responses(404, 422),
            summary="One rig-model version and the tuning it would give on the current rig")
def get_model(console: ConsoleDep, version_id: VersionId) -> ModelVersionDetail:
    v = stored_version(console, version_id)
    listed = version_out(v, console)
    try:
        tuning = tuning_of(ActiveModel.of(console.rig_setup.rig, v))
    except ValueError as exc:  # not a model for this rig
        tuning = {"tuning": None, "refusal": str(exc)}
    return ModelVersionDetail(**listed.model_dump(), **tuning)


@router.post("/api/rig/models/{version_id}/activate", dependencies=[ADMIN],
             response_model=ActiveModelOut,
             responses=responses(404, 409, 422),
             summary="Make a version the one that tunes the runs queued from now on",
             description="409 while a run is active or being started, during a rig change, "
             "for a version identified on another rig configuration, or one the controllers "
             "cannot be tuned from. Runs already queued keep the version they were validated "
             "against.")
def activate_model(console: ConsoleDep, version_id: VersionId) -> ActiveModelOut:
    try:
        return active_out(console.rig_setup.activate_model(version_id))
    except KeyError:
        raise HTTPException(404, f"no rig-model version {version_id}") from None


@router.get("/api/rig/commissioning", dependencies=[VIEWER], summary="The commissioning recipe",
            description="Tare, the disk and vertical drives' starting and stopping "
            "experiments, a touchdown and a loading curve, ending safe (what `tribo "
            "identify` runs), its values put within what the current rig and its active "
            "model allow (a slow motor's speed range scaled down, a small load cell's "
            "loading curve lowered). Queue it with `POST /api/runs {\"recipe\": ...}`; once "
            "it completes, its rig-model version is listed in `GET /api/rig/models`.",
            response_model=None, responses={200: {"description": "A recipe", "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/Recipe"}}}}})
def get_commissioning_recipe(console: ConsoleDep) -> dict[str, Any]:
    return commissioning_recipe(console.rig_setup.active.model)
