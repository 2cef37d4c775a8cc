"""The API's request and response models (the OpenAPI document is built from them)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import AliasChoices, BaseModel, ConfigDict, Field

from tribo.controller.faults import MAX_FAULTS, Fault
from tribo.controller.lifecycle import ConsoleEventKind, EngineState, EventKind, RunStatus
from tribo.controller.model import MeasuredParameters, ModelSource
from tribo.controller.recipe import MAX_SEED, Recipe
from tribo.controller.run_summary import RunSummary
from tribo.controller.strict import StrictModel
from tribo.server.api.run_metadata import TestMetadata

MAX_ID = 2**63 - 1
"""The largest id a run or recipe can have (a 64-bit signed integer)."""
STEP_INDEX = ("the step whose references are in force: zero-based, its place in the "
              "recipe's steps (shown to people as step_index + 1, `step 1` being the first); "
              "one past the last step during the safe stop")


class ErrorMessage(BaseModel):
    """A refusal: 404 (no such record), 408 (a body too slow), 409 (conflicts with the
    console's state), 413, 415."""

    detail: str


class ErrorDetail(BaseModel):
    loc: list[str | int] = Field(description="where: the field's path in the body (e.g. "
                                 "recipe.steps.0.force_n), or query/path and the parameter")
    msg: str = Field(description="what is wrong, with the limit")
    type: str = Field(description="the kind of error (e.g. greater_than_equal, rig_limit)")


class ValidationErrors(BaseModel):
    """422: every problem found, each naming its field and the limit."""

    detail: list[ErrorDetail]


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


class StopReceipt(BaseModel):
    """One software stop's way to the control loop, on CLOCK_MONOTONIC (the same clock in
    every process of this machine, in s since an arbitrary start)."""

    sequence: int = Field(description="the stop's number (EstopResult.sequence)")
    sent_s: float = Field(description="when the console sent the command, s")
    received_s: float | None = Field(description="when the control loop took it (between two "
                                     "periods) and acted on it, s; null: not yet")


class EstopState(BaseModel):
    """The emergency-stop latch: while it holds no run starts and none can be queued."""

    latched: bool
    reason: str | None = Field(None, description="why it latched (emergency stop)")
    since: str | None = Field(None, description="when it latched (ISO time)")
    run_id: int | None = Field(None, description="the run it stopped, if one was active")
    resettable: bool = Field(description="the control process reports the rig in its safe "
                             "state: a reset would be accepted now")
    reset_refusal: str | None = Field(
        None, description="while latched and not resettable: why a reset would be refused "
        "now, as its 409 would say (e.g. not reset: the specimen is not lifted: the load "
        "cell reads 198.9 N ...); null otherwise")
    receipts: list[StopReceipt] = Field(
        default_factory=list, description="GET /api/estop only (empty elsewhere): the last "
        "stops sent to the control process (at most 256, newest last), each with when the "
        "control loop took it: the software stop's latency to the loop, measured")


class EstopResult(BaseModel):
    accepted: Literal[True] = True
    latched: bool
    stopping_run_id: int | None = Field(None, description="the run being stopped")
    cleared_runs: list[int] = Field(description="queued runs cleared (aborted, never started)")
    complete: bool = Field(True, description="true: the console latched and cleared the "
                           "queue before this answer; false: the console was busy, the "
                           "answer did not wait for it (the control process has the stop "
                           "and latched all the same) and the rest follows within "
                           "milliseconds: the console event `estop` (GET /api/events) counts "
                           "the runs cleared")
    sequence: int | None = Field(None, description="this stop's number in GET /api/estop's "
                                 "receipts (null: no control process was running)")
    sent_s: float | None = Field(None, description="when the command went to the control "
                                 "process (CLOCK_MONOTONIC, s)")


class InterlockTrip(BaseModel):
    """An interlock that tripped during a run: what its run event of kind `interlock` said."""

    name: str = Field(description="the interlock (GET /api/interlocks lists them)")
    title: str
    message: str = Field(description="what it measured, with the limit")
    values: dict[str, int | float | str | None] = Field(
        description="the readings and limits the message states (null: not a number)")
    untrusted: list[str] = Field(description="what the safe stop did without: load_cell, "
                                 "vertical, disk")
    safe_path: str = Field(description="how the safe stop brought the rig to rest")
    what_to_do: str = Field(description="what to check before the reset")
    run_id: int = Field(description="the run it ended")
    t_s: float = Field(description="the run's time when it tripped, s")


class RigState(ControlRestarts):
    control_state: EngineState = Field(description=EngineState.described())
    active_run_id: int | None
    starting_run_id: int | None = Field(None, description="offered to the control process, "
                                        "not yet started")
    step_index: int | None = Field(description="of the active run: " + STEP_INDEX
                                   + " (null while idle)")
    estop: EstopState
    interlock: str | None = Field(None, description="the interlock trip the latch holds for, "
                                  "as the run's reason says it (null: none since the last "
                                  "reset; GET /api/interlocks has it in full)")
    sample: dict[str, float | int | None] | None = Field(
        None, description="newest sample: seq, run_id (null while idle) and the trace columns")
    loop_timing: dict[str, Any]
    rig: dict[str, Any]
    model_version_id: int | None = Field(None, description="the rig-model version that tunes "
                                         "the runs queued now (null: the nominal model)")
    model_source: ModelSource = Field("nominal", description="nominal (design values: the "
                                      "rig is not commissioned) or identified")


class TraceColumnOut(BaseModel):
    name: str
    unit: str
    decimals: int
    description: str


class RecipeOut(BaseModel):
    id: int
    name: str
    recipe: dict[str, Any]
    valid: bool = Field(description="whether the recipe is valid on the current rig")
    errors: list[ErrorDetail] = Field(description="why not (empty when valid)")
    estimated_duration_s: float | None = Field(description="null when not valid")
    created_at: str
    updated_at: str


class Validation(BaseModel):
    valid: Literal[True] = True
    estimated_duration_s: float = Field(description="duration of the run, without the queue")


class RunCreate(BaseModel):
    """Queue a saved recipe (`recipe_id`) or one given inline (`recipe`): exactly one."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
    recipe_id: int | None = Field(None, ge=1, le=MAX_ID, description="a saved recipe (its "
                                  "body is copied)")
    recipe: Recipe | None = Field(None, description="or a recipe given inline")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="noise seed of the simulated rig")
    test: TestMetadata | None = Field(None, description="the run's test section: specimen, "
                                      "counterface, lubricant, ambient, operator (default: "
                                      "the account queueing it), notes, tags; all optional")


class RunOut(BaseModel):
    id: int
    rig_name: str = Field(description="the rig (the console) whose queue it is in and that "
                          "runs it")
    status: RunStatus = Field(description=RunStatus.described())
    recipe_id: int | None
    recipe_name: str
    queue_position: int | None
    step_index: int | None = Field(description=STEP_INDEX + " (null when it is not running)")
    step_type: str | None = Field(description="the type of that step (`safe_stop` past "
                                  "the last)")
    progress: float | None = Field(None, description="fraction of the estimated duration")
    estimated_duration_s: float | None
    seed: int
    created_at: str
    started_at: str | None
    ended_at: str | None
    reason: str | None
    samples_lost: int | None = Field(None, description="samples the run wrote that the store "
                                     "does not hold (null until it ended; 0: all stored)")
    model_version_id: int | None = Field(None, description="the rig-model version that tuned "
                                         "it (null: the rig's nominal model)")
    queued_by: str | None = Field(None, description="who queued it: an account (`otto`), "
                                  "an account's API token (`otto (token 3)`) or `local`")
    stopped_by: str | None = Field(None, description="who aborted, cancelled or "
                                   "emergency-stopped it (null: it ended by itself)")
    test: dict[str, Any] | None = Field(None, description="its test section as given "
                                        "(TestMetadata; fields not given are absent), the "
                                        "operator defaulted to the account that queued it; "
                                        "null: none")
    recipe_snapshot: dict[str, Any]
    rig_snapshot: dict[str, Any]
    tuning_snapshot: dict[str, Any] | None
    summary: RunSummary | None = Field(None, description="the run's end summary: status, "
                                       "duration, samples, steps and figures, events (null "
                                       "until it ended, or when a summary stored by another "
                                       "version cannot be read)")


class RunPage(BaseModel):
    """One page of runs, newest first."""

    total: int = Field(description="runs matching the filter, on all pages")
    limit: int
    offset: int
    items: list[RunOut]


def _kind_field(kinds: type[ConsoleEventKind] | type[EventKind]) -> Any:
    """An event's kind: a string (a record stored by another version of the console may name
    a kind this one does not list, and must not break a list), documented by the enum."""
    return Field(description=kinds.described_as_kind())


class ConsoleEventOut(BaseModel):
    id: int
    at: str
    kind: str = _kind_field(ConsoleEventKind)
    message: str
    run_id: int | None
    data: dict[str, Any]


class ConsoleEventPage(BaseModel):
    total: int
    limit: int
    offset: int
    items: list[ConsoleEventOut]


class RunEventOut(BaseModel):
    id: int
    run_id: int
    t_s: float
    kind: str = _kind_field(EventKind)
    step_index: int | None = Field(validation_alias=AliasChoices("step_index", "step"),
                                   description="the step it happened in: " + STEP_INDEX
                                   + " (null: none)")
    message: str
    data: dict[str, Any]


class Results(BaseModel):
    run_id: int
    figures: list[dict[str, Any]] | None = Field(
        description="per step: index, type, start_s, end_s, figures, error, and for the "
        "identification steps `plot`: JSON-ready series (curves and their fits)")
    stribeck_points: dict[str, Any] | None
    stribeck_fit: dict[str, Any] | None
    profile: dict[str, Any] | None


class ModelTuning(BaseModel):
    """What a rig model tunes on the current rig, with the default controllers."""

    tuning: dict[str, float] | None = Field(description="gains and the figures they give "
                                            "(null when the controllers cannot be tuned)")
    refusal: str | None = Field(description="why they cannot be tuned (null when they can)")


class ActiveModelOut(ModelTuning):
    """The rig model that tunes the runs queued now."""

    version_id: int | None = Field(description="its stored version (null: the nominal model, "
                                   "the rig is not commissioned)")
    source: ModelSource
    rig_key: str = Field(description="the rig configuration it belongs to")
    run_id: int | None = Field(description="the commissioning run it came from")
    created_at: str | None
    activated_at: str | None
    parameters: MeasuredParameters = Field(description="the measured parameters (model.json)")


class ModelVersionOut(BaseModel):
    """A stored rig-model version: what one commissioning run measured."""

    id: int
    rig_key: str
    run_id: int | None = Field(description="the commissioning run it came from")
    created_at: str
    activated_at: str | None = Field(description="when it was last activated")
    active: bool = Field(description="it tunes the runs queued now")
    current_rig: bool = Field(description="it was identified on the current rig "
                              "configuration (only such a version can be activated)")
    parameters: dict[str, Any] = Field(description="the measured parameters (model.json)")
    figures: dict[str, Any] | None = Field(description="the identification's figures")


class ModelVersionDetail(ModelVersionOut, ModelTuning):
    """A rig-model version and the tuning it would give on the current rig."""


class ModelVersionPage(BaseModel):
    """One page of rig-model versions, newest first."""

    total: int
    limit: int
    offset: int
    items: list[ModelVersionOut]


class FollowingBand(BaseModel):
    """A following error's band about its reference: a share of it, between a floor and a
    cap."""

    pct_of_reference: float = Field(description="the band's width, % of the reference's "
                                    "magnitude (the interlock's `limit`)")
    floor_rpm: float = Field(description="the narrowest it gets (the axis's standstill "
                             "speed), rpm")
    cap_rpm: float = Field(description="the widest it gets, rpm")


class InterlockOut(BaseModel):
    """One interlock: its limit on the current rig and its active model, the reading it
    judges as the newest sample has it, and whether it tripped."""

    name: str
    title: str
    limit: float | None = Field(description="the trip limit in `unit` (null: none, e.g. "
                                "rig_io, or the check turned off)")
    unit: str
    band: FollowingBand | None = Field(None, description="a following error's band: its "
                                       "share of the reference, floor and cap (null: not a "
                                       "following error)")
    reading: str | None = Field(description="the trace column the limit judges (null: no "
                                "single column)")
    value: float | None = Field(description="that column in the newest sample, in the "
                                "column's own unit (GET /api/trace/columns; null: no column, "
                                "no sample or not a number)")
    detection: str = Field(description="how soon it trips once the condition is there "
                           "(a period, or the rig file's setting that says)")
    safe_path: str = Field(description="how the safe stop brings the rig to rest after it")
    what_to_do: str = Field(description="what to check before the reset")
    state: Literal["tripped", "clear"] = Field(description="tripped: since the last reset")


class InterlocksState(BaseModel):
    """The interlocks, the latch and the trip it holds for."""

    latched: bool = Field(description="the latch holds (an interlock trip or an emergency "
                          "stop): no run starts, none can be queued until POST "
                          "/api/estop/reset")
    latch_reason: str | None = Field(description="why: 'interlock trip (NAME)' or "
                                     "'emergency stop'")
    trip: InterlockTrip | None = Field(description="the first trip since the last reset, as "
                                       "its run event said it (null: none, or a latch "
                                       "without a run event: the rig I/O fault of an idle "
                                       "rig, which the latch reason names)")
    interlocks: list[InterlockOut]


class SimFaultsIn(StrictModel):
    """Faults for the simulated rig to develop: added to those it has (`clear`: instead)."""

    faults: list[Fault] = Field(
        ..., min_length=1, max_length=MAX_FAULTS, description="the faults to add (their "
        "`at_s`: the simulated rig's run time, the active run's; a time already past begins "
        "at once)")
    clear: bool = Field(False, description="clear the faults it has first")


class SimFaultOut(BaseModel):
    """A fault of the simulated rig (its fields as given) and its state now."""

    model_config = ConfigDict(extra="allow")
    type: str
    at_s: float
    duration_s: float | None = None
    state: Literal["pending", "active", "ended"] = Field(
        description="pending: its at_s is still to come; active; ended: its duration is over")
    scope: Literal["run", "idle_rig", "next_run"] = Field(
        description="run: the active run's rig; idle_rig: no run active, the rig the idle "
        "console reads (the last run's: a fault without a duration_s goes on acting after "
        "its run, e.g. a stuck load cell that keeps the latch unresettable, until DELETE "
        "/api/sim/faults or POST /api/sim/recover); next_run: the next run's, timed from "
        "its start")


class SimFaultsOut(BaseModel):
    t_s: float = Field(description="the simulated rig's run time now, s (the active run's; "
                       "at_s is on this clock)")
    faults: list[SimFaultOut]


class SimRecoverOut(BaseModel):
    """What the recovery of the simulated rig did."""

    faults_cleared: list[SimFaultOut] = Field(description="the faults that were pending or "
                                              "active, now ended")
    latch: str | None = Field(description="the latch that held before (null: none)")
    latch_released: bool = Field(description="it was reset (the new rig read safe)")
    refusal: str | None = Field(description="why it was not, if it held and is still held")
    estop: EstopState = Field(description="the latch now")
