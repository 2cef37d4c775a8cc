"""Runs: queue, page through, watch, cancel, abort."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request

from controller.lifecycle import RunStatus
from controller.recipe import Recipe, step_type
from server.api.audit_trail import note
from server.api.errors import invalid, json_body, responses
from server.api.models import RunCreate, RunOut, RunPage
from server.api.openapi import request_body
from server.api.routes import RIG_NAME_QUERY, ConsoleDep, RunId, checked
from server.auth.guard import OPERATOR, VIEWER, label
from server.console.supervisor import Console

router = APIRouter(tags=["runs"])


def run_out(r: dict[str, Any], console: Console) -> RunOut:
    """A stored run as the API shows it (never raises on an odd stored snapshot)."""
    snap = r["recipe_snapshot"] if isinstance(r["recipe_snapshot"], dict) else {}
    step = r.get("current_step")
    estimate = r.get("estimated_duration_s")
    progress = None
    if r["status"] == RunStatus.RUNNING:
        sample = console.latest_sample()
        if sample and sample["run_id"] == r["id"] and estimate:
            progress = min(1.0, max(0.0, sample["t_s"] / estimate))
    elif r["status"] == RunStatus.COMPLETED:
        progress = 1.0
    return RunOut(id=r["id"], rig_name=r["rig_name"], status=r["status"],
                  recipe_id=r["recipe_id"], queued_by=r.get("queued_by"),
                  stopped_by=r.get("stopped_by"),
                  recipe_name=str(snap.get("name", "")), queue_position=r["queue_position"],
                  current_step=step, step_type=step_type(snap, step), progress=progress,
                  estimated_duration_s=estimate, seed=r["seed"], created_at=r["created_at"],
                  started_at=r["started_at"], ended_at=r["ended_at"], reason=r["reason"],
                  samples_lost=r.get("samples_lost"),
                  model_version_id=r.get("model_version_id"), recipe_snapshot=snap,
                  rig_snapshot=r["rig_snapshot"], tuning_snapshot=r["tuning_snapshot"],
                  summary=r.get("summary"))


def get_run_or_404(console: Console, run_id: int) -> dict[str, Any]:
    run = console.store.get_run(run_id)
    if run is None:
        raise HTTPException(404, f"no run {run_id}")
    return run


@router.post("/api/runs", dependencies=[OPERATOR], response_model=RunOut, status_code=201,
             summary="Queue a run of a saved or an inline recipe",
             description="Exactly one of recipe_id and recipe. The recipe is validated "
             "against the current rig and its active rig model, and copied into the run with "
             "the rig; the run records that model version (model_version_id, null: the "
             "nominal model) and is tuned from it. 409 while the emergency stop is latched, "
             "or when the rig or its model changed meanwhile.",
             openapi_extra=request_body(RunCreate, "the run to queue"),
             responses=responses(404, 409, 413, 415, 422))
def create_run(console: ConsoleDep, request: Request,
               body: Annotated[Any, Depends(json_body)]) -> RunOut:
    active = console.active  # validated against; queued only if it is still the one
    run: RunCreate = checked(console, RunCreate, body, active)
    if (run.recipe_id is None) == (run.recipe is None):
        raise invalid([], "give exactly one of recipe_id or recipe")
    recipe: Recipe | None = run.recipe
    if run.recipe_id is not None:
        saved = console.store.get_recipe(run.recipe_id)
        if saved is None:
            raise HTTPException(404, f"no recipe {run.recipe_id}")
        try:
            recipe = checked(console, Recipe, saved["body"], active)
        except HTTPException as exc:  # the saved recipe, refused by the current rig
            raise HTTPException(422, [{**e, "loc": ["recipe", *e["loc"]]}
                                      for e in exc.detail]) from None
    queued = console.queue_run(recipe, run.seed, run.recipe_id, active, by=label(request))
    note(request, target=f"run {queued['id']}", recipe=str(recipe.name))
    return run_out(queued, console)


@router.get("/api/runs", dependencies=[VIEWER], response_model=RunPage, responses=responses(422),
            summary="Runs, newest first, a page at a time")
def list_runs(console: ConsoleDep, status: RunStatus | None = None,
              limit: Annotated[int, Query(ge=1, le=500)] = 50,
              offset: Annotated[int, Query(ge=0, le=2**62)] = 0,
              rig_name: Annotated[str | None, Query(
                  pattern=RIG_NAME_QUERY, description="whose runs: a rig's name (default: "
                  "this console's rig), or `*` for every rig's on the database")] = None,
              ) -> RunPage:
    store = console.store
    items = store.list_runs(status, limit=limit, offset=offset, newest_first=True,
                            rig_name=rig_name)
    return RunPage(total=store.count_runs(status, rig_name=rig_name), limit=limit,
                   offset=offset, items=[run_out(r, console) for r in items])


@router.get("/api/runs/{run_id}", dependencies=[VIEWER],
            response_model=RunOut, responses=responses(404, 422))
def get_run(console: ConsoleDep, run_id: RunId) -> RunOut:
    return run_out(get_run_or_404(console, run_id), console)


@router.delete("/api/runs/{run_id}", dependencies=[OPERATOR],
               response_model=RunOut, responses=responses(404, 409, 422),
               summary="Cancel a queued run (409 once it has been offered to the loop)")
def cancel_run(console: ConsoleDep, request: Request, run_id: RunId) -> RunOut:
    get_run_or_404(console, run_id)
    return run_out(console.cancel(run_id, by=label(request)), console)


@router.post("/api/runs/{run_id}/abort", dependencies=[OPERATOR], response_model=RunOut,
             responses=responses(404, 409, 422),
             summary="Abort the active run: safe stop, data kept (409 if not active)")
def abort_run(console: ConsoleDep, request: Request, run_id: RunId) -> RunOut:
    get_run_or_404(console, run_id)
    return run_out(console.abort(run_id, by=label(request)), console)
