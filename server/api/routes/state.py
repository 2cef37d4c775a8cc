"""The console's state: liveness, the live rig, the tuning, the rig's configuration, the
trace's columns, the recipe schema, the console's own events."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Query, Request

from tribo.controller.config import ControllerConfig
from tribo.controller.recipe import Recipe
from tribo.controller.robustness import tuning_limits
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.steps.family import StepTraits
from tribo.controller.steps.registry import step_types_served
from tribo.controller.trace import COLUMNS
from tribo.controller.tuning import TuningInfeasibleError, stable_tuning
from tribo.controller.units import unit_of
from tribo.server.api.audit_trail import note
from tribo.server.api.diff import json_diff
from tribo.server.api.errors import json_body, responses
from tribo.server.api.models import (
    ConsoleEventPage,
    EstopState,
    Health,
    RigState,
    TraceColumnOut,
)
from tribo.server.api.openapi import request_body
from tribo.server.api.routes import ConsoleDep
from tribo.server.api.routes.rig_config import IDLE_NOISE_SIGMAS, checked_rig
from tribo.server.auth.guard import ADMIN, PUBLIC, VIEWER
from tribo.server.console.supervisor import Console
from tribo.server.values.json_ready import json_ready

router = APIRouter(tags=["state"])


def restarts(console: Console) -> dict[str, Any]:
    return {"control_process_restarts": console.host.restarts,
            "control_process_last_exit": console.host.last_exit}


@router.get("/api/health", dependencies=[PUBLIC], response_model=Health)
async def health(console: ConsoleDep) -> Health:
    """On the event loop, not the thread pool: it must answer even when the pool is busy
    (it only reads the console's state and polls the process without waiting)."""
    control = console.host.control
    return Health(control_process_alive=bool(control and control.is_alive()),
                  control_process_pid=control.pid if control else None, **restarts(console))


@router.get("/api/rig", dependencies=[VIEWER], response_model=RigState,
            summary="Live rig state: forces, speeds, positions, run, step, latch, timing")
def rig_state(console: ConsoleDep) -> RigState:
    active, state = console.rig_setup.active, console.state
    return RigState(control_state=state.control_state,
                    active_run_id=state.active_run_id,
                    starting_run_id=state.starting_run_id,
                    step_index=state.current_step,
                    estop=EstopState(**console.latch.status()),
                    interlock=console.latch.trips.interlock,
                    sample=json_ready(console.host.latest_sample()),
                    loop_timing=state.timing, rig=active.rig.model_dump(mode="json"),
                    model_version_id=active.version_id, model_source=active.model.source,
                    **restarts(console))


@router.get("/api/tuning", dependencies=[VIEWER],
            summary="Tuning of the current rig from its active rig model "
            "(as tribo tune --model)", description="The gains, and `warnings`: a model "
            "within 10 % of the tuning's stability limit of Omega0 (GET /api/rig/robustness "
            "has the limits and the loci).", responses=responses(409, 422))
def tuning(console: ConsoleDep,
           method: Literal["damping_optimum", "symmetrical_optimum"] = "damping_optimum",
           ) -> dict[str, float | list[str]]:
    ctrl = ControllerConfig(tuning=method)
    model = console.rig_setup.active.model
    try:
        gains: dict[str, float | list[str]] = {**stable_tuning(model, ctrl).as_dict()}
    except TuningInfeasibleError as exc:  # the refusal naming the limit, where there is one
        raise HTTPException(409, tuning_limits(model, ctrl)["refusal"] or str(exc)) from None
    gains["warnings"] = tuning_limits(model, ctrl)["warnings"]
    return gains


@router.put("/api/rig/config", dependencies=[ADMIN],
            summary="Replace the simulated rig's overrides",
            description="Same format as a rig file: each section a partial override of the "
            "reference rig. Refused with 422 naming the field and its limit, also when the "
            "controllers cannot be tuned on the rig, and when the idle rig's load cell would "
            f"read (its zero offset + {IDLE_NOISE_SIGMAS:g} x its noise) at or above the "
            "contact threshold or a load-cell interlock's limit (an idle rig that looks "
            "pressed could never be reset; type idle_unsafe); 409 while a run is active or queued, "
            "while the emergency stop is latched, or while the control process is being "
            "restarted. Answered once the control process runs the new rig.",
            openapi_extra=request_body(RigConfig, "rig overrides"), response_model=None,
            responses={200: {"description": "The rig now run, every field", "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/RigConfig"}}}},
                **responses(409, 408, 413, 415, 422)})
def put_rig(console: ConsoleDep, request: Request,
            body: Annotated[Any, Depends(json_body)]) -> dict[str, Any]:
    before = console.rig_setup.rig.model_dump(mode="json")
    after = console.rig_setup.set_rig(checked_rig(body)).model_dump(mode="json")
    note(request, target="rig", diff=json_diff(before, after))
    return after


@router.get("/api/trace/columns", dependencies=[VIEWER], response_model=list[TraceColumnOut],
            summary="The trace's columns: name, unit, printed decimals, meaning")
def trace_columns() -> list[dict[str, Any]]:
    return [c.as_dict() for c in COLUMNS]


STEP_TYPES_KEY = "x-step-types"
"""The schema's own keyword for the step types' labels and traits (an `x-` keyword: no
JSON-schema tool reads it as a constraint)."""


@router.get("/api/schema/recipe", dependencies=[VIEWER],
            summary="The recipe's JSON schema (what the editor builds "
            "its form from)", description="Recipe.model_json_schema(); every property whose "
            "name carries a unit (force_n, duration_s, rpm...) has it as `unit`. "
            f"`{STEP_TYPES_KEY}`: every step type a run's records may name (the recipe's, in "
            "the schema's order, then `safe_stop`, the end of every run), each with its "
            "`label` (as people read it) and its `traits` (what it does to the rig, by name: "
            f"{', '.join(StepTraits.__dataclass_fields__)}).")
def recipe_schema() -> dict[str, Any]:
    return {**with_units(Recipe.model_json_schema()), STEP_TYPES_KEY: step_types_served()}


def with_units(schema: Any) -> Any:
    """The schema with `unit` on every property whose name carries one (in place)."""
    if isinstance(schema, dict):
        for name, prop in (schema.get("properties") or {}).items():
            unit = unit_of(name)
            if unit and isinstance(prop, dict):
                prop["unit"] = unit
        for value in schema.values():
            with_units(value)
    elif isinstance(schema, list):
        for value in schema:
            with_units(value)
    return schema


@router.get("/api/events", dependencies=[VIEWER], response_model=ConsoleEventPage,
            summary="The console's own events, newest first: emergency stops and their "
            "resets, control processes that exited and were replaced",
            responses=responses(422))
def console_events(console: ConsoleDep, limit: Annotated[int, Query(ge=1, le=1000)] = 100,
                   offset: Annotated[int, Query(ge=0, le=2**62)] = 0) -> dict[str, Any]:
    records = console.records
    return {"total": records.count_console_events(), "limit": limit, "offset": offset,
            "items": records.console_events(limit=limit, offset=offset)}
