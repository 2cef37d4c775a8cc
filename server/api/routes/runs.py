"""Runs: queue, page through and search, watch, cancel, abort."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from pydantic import AfterValidator

from tribo.controller.lifecycle import RunStatus
from tribo.controller.recipe import Recipe, step_type
from tribo.controller.run_summary import readable_summary
from tribo.controller.text import RULE, check_text
from tribo.server.api.audit_trail import note
from tribo.server.api.errors import invalid, json_body, responses
from tribo.server.api.models import RunCreate, RunOut, RunPage
from tribo.server.api.openapi import request_body
from tribo.server.api.routes import RIG_NAME_QUERY, ConsoleDep, RunId, checked
from tribo.server.api.run_metadata import TAG_LENGTH, TEXT_LENGTH, with_operator
from tribo.server.auth.guard import OPERATOR, VIEWER, label, who
from tribo.server.console.supervisor import Console
from tribo.server.storage.records import RunRecord
from tribo.server.storage.runs import SEARCH_LENGTH
from tribo.server.storage.search import MAX_QUERY_WORDS, query_words

router = APIRouter(tags=["runs"])


def run_out(r: RunRecord, console: Console) -> RunOut:
    """A stored run as the API shows it: the record's fields by name, with what is worked
    out from them (never raises on an odd stored snapshot, test section or summary)."""
    snap = r["recipe_snapshot"] if isinstance(r["recipe_snapshot"], dict) else {}
    step = r["current_step"]  # the store's column: the API's step_index
    estimate = r["estimated_duration_s"]
    progress = None
    if r["status"] == RunStatus.RUNNING:
        sample = console.host.latest_sample()
        if sample and sample["run_id"] == r["id"] and estimate:
            progress = min(1.0, max(0.0, sample["t_s"] / estimate))
    elif r["status"] == RunStatus.COMPLETED:
        progress = 1.0
    return RunOut.model_validate({
        **r, "recipe_snapshot": snap, "recipe_name": str(snap.get("name", "")),
        "step_index": step, "step_type": step_type(snap, step), "progress": progress,
        "test": r["test"] if isinstance(r["test"], dict) else None,
        "summary": readable_summary(r["summary"])})


def get_run_or_404(console: Console, run_id: int) -> RunRecord:
    run = console.records.run(run_id)
    if run is None:
        raise HTTPException(404, f"no run {run_id}")
    return run


@router.post("/api/runs", dependencies=[OPERATOR], response_model=RunOut, status_code=201,
             summary="Queue a run of a saved or an inline recipe",
             description="Exactly one of recipe_id and recipe. The recipe is validated "
             "against the current rig and its active rig model, and copied into the run with "
             "the rig; the run records that model version (model_version_id, null: the "
             "nominal model) and is tuned from it. `test`, the run's test section, is stored "
             "with it; its operator defaults to the account queueing the run (none in the "
             "local mode). 409 while the emergency stop is latched, or when the rig or its "
             "model changed meanwhile.",
             openapi_extra=request_body(RunCreate, "the run to queue"),
             responses=responses(404, 409, 408, 413, 415, 422))
def create_run(console: ConsoleDep, request: Request,
               body: Annotated[Any, Depends(json_body)]) -> RunOut:
    active = console.rig_setup.active  # validated against; queued only if it still is
    run: RunCreate = checked(console, RunCreate, body, active)
    if (run.recipe_id is None) == (run.recipe is None):
        raise invalid([], "give exactly one of recipe_id or recipe")
    recipe: Recipe | None = run.recipe
    if run.recipe_id is not None:
        saved = console.recipes.get(run.recipe_id)
        if saved is None:
            raise HTTPException(404, f"no recipe {run.recipe_id}")
        try:
            recipe = checked(console, Recipe, saved["body"], active)
        except HTTPException as exc:  # the saved recipe, refused by the current rig
            raise HTTPException(422, [{**e, "loc": ["recipe", *e["loc"]]}
                                      for e in exc.detail]) from None
    identity = who(request)
    account = identity.name if identity is not None and identity.user_id is not None else None
    test = with_operator(run.test, account)
    queued = console.queue.add(recipe, run.seed, run.recipe_id, active, by=label(request),
                               test=None if test is None else test.stored())
    note(request, target=f"run {queued['id']}", recipe=str(recipe.name))
    return run_out(queued, console)


_FREE_TEXT = AfterValidator(check_text)
"""The search and filter parameters follow the one rule of free text (422 naming them)."""


def _search_text(length: int, description: str, min_length: int = 1) -> Any:
    return Query(min_length=min_length, max_length=length,
                 description=description + f" ({min_length} to {length} characters, {RULE})")


@router.get("/api/runs", dependencies=[VIEWER], response_model=RunPage, responses=responses(422),
            summary="Runs, newest first, a page at a time, searched and filtered",
            description="The filters combine (a run must match all given); text is compared "
            "ignoring case; `total` counts the runs matching them.")
def list_runs(console: ConsoleDep, status: RunStatus | None = None,
              limit: Annotated[int, Query(ge=1, le=500)] = 50,
              offset: Annotated[int, Query(ge=0, le=2**62)] = 0,
              rig_name: Annotated[str | None, Query(
                  pattern=RIG_NAME_QUERY, description="whose runs: a rig's name (default: "
                  "this console's rig), or `*` for every rig's on the database")] = None,
              q: Annotated[str | None, _search_text(
                  SEARCH_LENGTH, "free text: runs whose recipe name or test section "
                  "(materials, ids, lubricant, operator, notes, tags) contains each of its "
                  f"words (at most {MAX_QUERY_WORDS}); empty: no search",
                  min_length=0), _FREE_TEXT] = None,
              material: Annotated[str | None, _search_text(
                  TEXT_LENGTH, "runs whose specimen or counterface is of this material "
                  "(the whole name)"), _FREE_TEXT] = None,
              tag: Annotated[str | None, _search_text(
                  TAG_LENGTH, "runs with this tag"), _FREE_TEXT] = None,
              lubricant: Annotated[str | None, _search_text(
                  TEXT_LENGTH, "runs with this lubricant (the whole name; `dry` for dry "
                  "runs)"), _FREE_TEXT] = None,
              ) -> RunPage:
    records = console.records
    try:
        query_words(q or "")
    except ValueError as exc:
        raise invalid(["query", "q"], str(exc), "too_many_words") from None
    search = {"q": q, "material": material, "tag": tag, "lubricant": lubricant}
    items = records.runs(status, limit=limit, offset=offset, rig_name=rig_name, **search)
    return RunPage(total=records.count_runs(status, rig_name=rig_name, **search), limit=limit,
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
    return run_out(console.queue.cancel(run_id, by=label(request)), console)


@router.post("/api/runs/{run_id}/abort", dependencies=[OPERATOR], response_model=RunOut,
             responses=responses(404, 409, 422),
             summary="Abort the active run: safe stop, data kept (409 if not active)")
def abort_run(console: ConsoleDep, request: Request, run_id: RunId) -> RunOut:
    get_run_or_404(console, run_id)
    return run_out(console.runs.abort(run_id, by=label(request)), console)
