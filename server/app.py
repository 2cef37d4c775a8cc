"""The console's HTTP API (FastAPI): recipes, runs, results, CSV, rig state, tuning."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import asynccontextmanager
from typing import Annotated, Any, Literal

from fastapi import Body, FastAPI, HTTPException, Query, Request
from fastapi.responses import JSONResponse, StreamingResponse
from pydantic import BaseModel, Field

from controller.config import ControllerConfig, RigConfig
from controller.engine import TRACE_COLUMNS
from controller.recipe import (
    RecipeError,
    RigConfigError,
    estimate_duration_s,
    validate_recipe,
)
from controller.tuning import TuningInfeasibleError, tune
from server.console import ConflictError, Console
from server.headless import ROW_FORMAT
from server.json_ready import json_ready
from server.live import router as live_router
from server.rig_view import RigView
from server.storage import Store
from server.storage.errors import Conflict, InvalidTransition, NotFound
from server.viser_relay import viser_router
from server.web import mount_web

RunStatus = Literal["queued", "running", "completed", "aborted", "failed", "interrupted"]


class ControlExit(BaseModel):
    reason: str = Field(description="its own last word (e.g. server heartbeat lost), or "
                        "how it ended (killed by signal 9, exit code 1)")
    exitcode: int | None = Field(None, description="negative: the signal that killed it")
    at: str = Field(description="when the server noticed (ISO time, within 20 ms of it)")


class ControlRestarts(BaseModel):
    control_process_restarts: int = Field(0, description="times the control process was "
                                          "restarted after exiting unasked")
    control_process_last_exit: ControlExit | None = Field(
        None, description="the control process's last unasked exit")


class Health(ControlRestarts):
    status: Literal["ok"] = "ok"
    control_process_alive: bool
    control_process_pid: int | None = Field(None, description="pid of the control loop")


class RecipeOut(BaseModel):
    id: int
    name: str
    recipe: dict[str, Any]
    estimated_duration_s: float
    created_at: str
    updated_at: str


class Validation(BaseModel):
    valid: Literal[True] = True
    estimated_duration_s: float = Field(description="duration of the run, without the queue")


class RunCreate(BaseModel):
    recipe_id: int | None = Field(None, description="a saved recipe (its body is copied)")
    recipe: dict[str, Any] | None = Field(None, description="or a recipe given inline")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="noise seed of the simulated rig")


class RunOut(BaseModel):
    id: int
    status: RunStatus
    recipe_id: int | None
    recipe_name: str
    queue_position: int | None
    current_step: int | None
    step_type: str | None
    progress: float | None = Field(None, description="fraction of the estimated duration")
    estimated_duration_s: float
    seed: int
    created_at: str
    started_at: str | None
    ended_at: str | None
    reason: str | None
    recipe_snapshot: dict[str, Any]
    rig_snapshot: dict[str, Any]
    tuning_snapshot: dict[str, Any] | None
    summary: dict[str, Any] | None = Field(None, description="the run's end summary: status, "
                                           "duration, samples, steps and figures, events")


class RigState(ControlRestarts):
    control_state: str
    active_run_id: int | None
    current_step: int | None
    interlock: str | None = Field(None, description="the last limit that tripped, if any")
    sample: dict[str, float | None] | None = Field(None, description="newest sample")
    loop_timing: dict[str, Any]
    rig: dict[str, Any]


def _err(loc: list, msg: str, typ: str = "value_error") -> dict:
    return {"loc": loc, "msg": msg, "type": typ}


def _unprocessable(exc: RecipeError | RigConfigError, prefix: str) -> HTTPException:
    detail = [_err([prefix, *e["loc"]] if prefix else list(e["loc"]), e["msg"], e["type"])
              for e in exc.errors]
    return HTTPException(status_code=422, detail=detail)


def create_app(store: Store, rig: RigConfig, pace: str | float = "realtime") -> FastAPI:
    console = Console(store, rig, pace)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store.upgrade()
        console.start()
        app.state.rig_view = RigView(console.latest_sample, lambda: console.rig)
        app.state.rig_view.start()
        yield
        app.state.rig_view.stop()  # before the console: its thread reads the ring
        console.stop()

    app = FastAPI(title="tribo console", version="0.1.0", lifespan=lifespan,
                  description="Operator console of a servo-controlled pin-on-disk tribometer "
                  "(simulated rig). Recipes are validated before they run; runs execute one "
                  "at a time in queue order; every sample is stored and downloadable.")
    app.state.console = console
    app.include_router(live_router)
    app.include_router(viser_router(lambda: app.state.rig_view.port,
                                    info=lambda: app.state.rig_view.info()))

    @app.exception_handler(NotFound)
    async def not_found(request: Request, exc: NotFound):
        return JSONResponse(status_code=404, content={"detail": str(exc)})

    @app.exception_handler(ConflictError)
    @app.exception_handler(Conflict)
    @app.exception_handler(InvalidTransition)
    async def conflict(request: Request, exc: Exception):
        return JSONResponse(status_code=409, content={"detail": str(exc)})

    def recipe_out(r: dict) -> RecipeOut:
        recipe = validate_recipe(r["body"], console.rig, profile_available=True)
        return RecipeOut(id=r["id"], name=r["name"], recipe=r["body"],
                         estimated_duration_s=estimate_duration_s(recipe, console.rig),
                         created_at=r["created_at"], updated_at=r["updated_at"])

    def checked(body: dict, prefix: str = ""):
        try:
            return validate_recipe(body, console.rig,
                                   profile_available=console.profile_available())
        except RecipeError as exc:
            raise _unprocessable(exc, prefix) from None

    def run_out(r: dict) -> RunOut:
        snap = r["recipe_snapshot"]
        rig_cfg = RigConfig.model_validate(r["rig_snapshot"])
        estimate = estimate_duration_s(validate_recipe(snap, rig_cfg, profile_available=True),
                                       rig_cfg)
        step = r.get("current_step")
        step_type = snap["steps"][step]["type"] if step is not None and 0 <= step < len(
            snap["steps"]) else ("safe_stop" if step is not None else None)
        progress = None
        if r["status"] == "running":
            sample = console.latest_sample()
            if sample and sample["run_id"] == r["id"] and estimate > 0:
                progress = min(1.0, sample["t_s"] / estimate)
        elif r["status"] == "completed":
            progress = 1.0
        return RunOut(id=r["id"], status=r["status"], recipe_id=r["recipe_id"],
                      recipe_name=snap["name"], queue_position=r["queue_position"],
                      current_step=step, step_type=step_type, progress=progress,
                      estimated_duration_s=estimate, seed=r["seed"],
                      created_at=r["created_at"], started_at=r["started_at"],
                      ended_at=r["ended_at"], reason=r["reason"], recipe_snapshot=snap,
                      rig_snapshot=r["rig_snapshot"], tuning_snapshot=r["tuning_snapshot"],
                      summary=r.get("summary"))

    def get_run_or_404(run_id: int) -> dict:
        run = store.get_run(run_id)
        if run is None:
            raise HTTPException(404, f"no run {run_id}")
        return run

    # --- state --------------------------------------------------------------------------
    def restarts() -> dict[str, Any]:
        return {"control_process_restarts": console.control_restarts,
                "control_process_last_exit": console.last_control_exit}

    @app.get("/api/health", response_model=Health, tags=["state"])
    def health() -> Health:
        control = console.control
        return Health(control_process_alive=bool(control and control.is_alive()),
                      control_process_pid=control.pid if control else None, **restarts())

    @app.get("/api/rig", response_model=RigState, tags=["state"],
             summary="Live rig state: forces, speeds, positions, run, step, interlock, timing")
    def rig_state() -> RigState:
        return RigState(control_state=console.control_state,
                        active_run_id=console.active_run_id, current_step=console.current_step,
                        interlock=console.interlock, sample=json_ready(console.latest_sample()),
                        loop_timing=console.timing, rig=console.rig.model_dump(mode="json"),
                        **restarts())

    @app.get("/api/tuning", tags=["state"], summary="Tuning of the current rig (as tribo tune)")
    def tuning(method: Literal["damping_optimum", "symmetrical_optimum"] = "damping_optimum"
               ) -> dict[str, float]:
        try:
            return tune(console.rig, ControllerConfig(tuning=method)).as_dict()
        except TuningInfeasibleError as exc:
            raise HTTPException(409, str(exc)) from None

    @app.put("/api/rig/config", tags=["state"], summary="Replace the simulated rig's overrides",
             description="Same format as a rig file. 422 names the field; 409 while a run is "
             "active or queued, or while the control process is being restarted.")
    def put_rig(overrides: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
        try:
            return console.set_rig(overrides).model_dump(mode="json")
        except RigConfigError as exc:
            raise _unprocessable(exc, "") from None

    # --- recipes ------------------------------------------------------------------------
    @app.get("/api/recipes", response_model=list[RecipeOut], tags=["recipes"])
    def list_recipes() -> list[RecipeOut]:
        return [recipe_out(r) for r in store.list_recipes()]

    @app.post("/api/recipes", response_model=RecipeOut, status_code=201, tags=["recipes"])
    def create_recipe(body: Annotated[dict[str, Any], Body()]) -> RecipeOut:
        recipe = checked(body)
        return recipe_out(store.create_recipe(recipe.name, recipe.model_dump(mode="json")))

    @app.post("/api/recipes/validate", response_model=Validation, tags=["recipes"],
              summary="Validate a recipe against the current rig; 422 lists every error")
    def validate(body: Annotated[dict[str, Any], Body()]) -> Validation:
        return Validation(estimated_duration_s=estimate_duration_s(checked(body), console.rig))

    @app.get("/api/recipes/{recipe_id}", response_model=RecipeOut, tags=["recipes"])
    def get_recipe(recipe_id: int) -> RecipeOut:
        r = store.get_recipe(recipe_id)
        if r is None:
            raise HTTPException(404, f"no recipe {recipe_id}")
        return recipe_out(r)

    @app.put("/api/recipes/{recipe_id}", response_model=RecipeOut, tags=["recipes"])
    def put_recipe(recipe_id: int, body: Annotated[dict[str, Any], Body()]) -> RecipeOut:
        get_recipe(recipe_id)
        recipe = checked(body)
        return recipe_out(store.update_recipe(recipe_id, name=recipe.name,
                                              body=recipe.model_dump(mode="json")))

    @app.delete("/api/recipes/{recipe_id}", status_code=204, tags=["recipes"])
    def delete_recipe(recipe_id: int) -> None:
        get_recipe(recipe_id)
        store.delete_recipe(recipe_id)

    # --- runs ---------------------------------------------------------------------------
    @app.post("/api/runs", response_model=RunOut, status_code=201, tags=["runs"],
              summary="Queue a run of a saved or an inline recipe")
    def create_run(body: RunCreate) -> RunOut:
        if (body.recipe_id is None) == (body.recipe is None):
            raise HTTPException(422, [_err(["body"], "give exactly one of recipe_id or recipe")])
        if body.recipe_id is not None:
            saved = store.get_recipe(body.recipe_id)
            if saved is None:
                raise HTTPException(404, f"no recipe {body.recipe_id}")
            recipe = checked(saved["body"], "recipe")
        else:
            recipe = checked(body.recipe, "recipe")
        return run_out(console.queue_run(recipe, body.seed, body.recipe_id))

    @app.get("/api/runs", response_model=list[RunOut], tags=["runs"])
    def list_runs(status: RunStatus | None = None) -> list[RunOut]:
        return [run_out(r) for r in store.list_runs(status=status)]

    @app.get("/api/runs/{run_id}", response_model=RunOut, tags=["runs"])
    def get_run(run_id: int) -> RunOut:
        return run_out(get_run_or_404(run_id))

    @app.delete("/api/runs/{run_id}", response_model=RunOut, tags=["runs"],
                summary="Cancel a queued run (409 once it has started)")
    def cancel_run(run_id: int) -> RunOut:
        get_run_or_404(run_id)
        return run_out(console.cancel(run_id))

    @app.post("/api/runs/{run_id}/abort", response_model=RunOut, tags=["runs"],
              summary="Abort the active run: safe stop, data kept (409 if not active)")
    def abort_run(run_id: int) -> RunOut:
        get_run_or_404(run_id)
        return run_out(console.abort(run_id))

    @app.post("/api/estop", tags=["runs"], summary="Emergency stop: always accepted",
              description="Aborts the active run, clears the queue, lifts the specimen and "
              "stops the disk.")
    def estop() -> dict[str, Any]:
        return {"accepted": True, "cleared_runs": console.emergency_stop()}

    # --- results ------------------------------------------------------------------------
    @app.get("/api/runs/{run_id}/trace.csv", tags=["results"],
             summary="The run's trace, streamed (same columns as tribo run)")
    def trace_csv(run_id: int, start_s: float | None = Query(None, ge=0),
                  end_s: float | None = Query(None, ge=0),
                  every: int = Query(1, ge=1, le=100000)) -> StreamingResponse:
        get_run_or_404(run_id)
        blocks = store.iter_trace_rows(run_id, start_s=start_s, end_s=end_s, every=every)

        def body() -> Iterator[bytes]:
            yield (",".join(TRACE_COLUMNS) + "\n").encode()
            fmt = ROW_FORMAT
            for block in blocks:
                yield "".join([fmt % tuple(r) for r in block.tolist()]).encode()

        return StreamingResponse(body(), media_type="text/csv", headers={
            "Content-Disposition": f'attachment; filename="run-{run_id}-trace.csv"'})

    @app.get("/api/runs/{run_id}/results", tags=["results"],
             summary="Per-step figures, Stribeck points and fit, recorded profile")
    def results(run_id: int) -> dict[str, Any]:
        get_run_or_404(run_id)
        return store.get_results(run_id) or {"run_id": run_id, "figures": None,
                                             "stribeck_points": None, "stribeck_fit": None,
                                             "profile": None}

    @app.get("/api/runs/{run_id}/stribeck.csv", tags=["results"])
    def stribeck_csv(run_id: int) -> StreamingResponse:
        get_run_or_404(run_id)
        res = store.get_results(run_id)
        points = res and res.get("stribeck_points")
        if not points:
            raise HTTPException(404, f"run {run_id} recorded no Stribeck curve")
        lines = ["sliding_speed_m_s,friction_coefficient\n"] + [
            f"{v:.6f},{mu:.6f}\n" for v, mu in zip(points["sliding_speed_m_s"],
                                                   points["friction_coefficient"], strict=True)]
        return StreamingResponse(iter([s.encode() for s in lines]), media_type="text/csv")

    @app.get("/api/runs/{run_id}/events", tags=["results"])
    def events(run_id: int) -> list[dict[str, Any]]:
        get_run_or_404(run_id)
        return store.list_events(run_id)

    mount_web(app)  # last: the dashboard at / must not shadow /api, /ws or /viser
    return app
