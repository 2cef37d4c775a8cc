"""A run's summary, typed: what `Engine.summary()` returns, what the store keeps with the run,
what `GET /api/runs/{id}` shows (and documents in the OpenAPI document) and what a headless
run writes as `summary.json`. One definition for all of them.

They are TypedDicts, not classes with behaviour: the summary is a JSON document that crosses
a process pipe and a database column, and the engine builds it once per run as plain values.
pydantic validates and documents them where the API reads a stored summary back
(`RUN_SUMMARY`). Every key of a stored summary may be missing: a record written by another
version of the console, or by a test, must never break a list."""

from __future__ import annotations

from typing import Annotated, Any, NotRequired

from pydantic import ConfigDict, Field, TypeAdapter, ValidationError
from typing_extensions import TypedDict

from tribo.controller.lifecycle import EventKind

Figure = float | int | bool | str | None
"""One figure of a step: a number (its unit in its name), a yes/no, a short text (an error,
a phase), or null (it could not be computed)."""


class EventRecord(TypedDict):
    """One event of a run, as the summary keeps it."""

    __pydantic_config__ = ConfigDict(extra="allow")  # type: ignore[misc]
    t_s: Annotated[float, Field(description="run time when it happened, s")]
    kind: Annotated[str, Field(description=EventKind.described_as_kind())]
    step: Annotated[int, Field(description="zero-based index of the step it happened in")]
    message: str
    data: NotRequired[dict[str, Any]]


class StepResult(TypedDict):
    """One step of a run: when it ran and the figures it produced."""

    __pydantic_config__ = ConfigDict(extra="allow")  # type: ignore[misc]
    index: Annotated[int, Field(description="zero-based index in the recipe (the safe stop: "
                                            "past the last)")]
    type: Annotated[str, Field(description="the step type (`safe_stop` for the safe stop)")]
    start_s: NotRequired[Annotated[float, Field(description="run time it started, s")]]
    end_s: NotRequired[Annotated[float | None, Field(description="run time it ended, s "
                                                                 "(null: it did not)")]]
    figures: NotRequired[Annotated[dict[str, Figure], Field(
        description="the step's figures, each with its unit in its name")]]
    error: NotRequired[Annotated[str, Field(description="why the step failed")]]
    plot: NotRequired[Annotated[dict[str, Any], Field(
        description="the step's plot series (identification curves and fits, mu against "
                    "distance)")]]


class RunSummary(TypedDict, total=False):
    """A run's end summary. The engine writes status to stribeck_fit; the control process
    adds io and loop_timing; a headless run adds recipe, seed, test, recipe_snapshot, rig and
    io."""

    __pydantic_config__ = ConfigDict(extra="allow")  # type: ignore[misc]
    status: Annotated[str, Field(description="how the run ended (a run status)")]
    reason: Annotated[str | None, Field(description="why it ended so (null: it completed)")]
    duration_s: Annotated[float, Field(description="run time, s (samples x the period)")]
    samples: Annotated[int, Field(description="rows the run wrote, one per period")]
    tuning: Annotated[dict[str, float], Field(description="the controller gains it ran with")]
    model_source: Annotated[str, Field(description="the rig model that tuned it: nominal or "
                                                   "identified")]
    steps: list[StepResult]
    events: list[EventRecord]
    io_fault: Annotated[str, Field(description="the rig I/O fault that ended it")]
    interlock: Annotated[dict[str, Any], Field(description="the interlock that tripped: name, "
                                                           "title, message, values, safe path")]
    stribeck_fit: Annotated[dict[str, float | None], Field(
        description="the last Stribeck curve's fit parameters")]
    recipe: Annotated[str, Field(description="the recipe's name (headless runs)")]
    seed: Annotated[int, Field(description="the simulated rig's noise seed (headless runs)")]
    test: Annotated[dict[str, Any] | None, Field(description="the run's test section "
                                                             "(headless runs)")]
    recipe_snapshot: Annotated[dict[str, Any], Field(description="the recipe that ran "
                                                                 "(headless runs)")]
    rig: Annotated[dict[str, Any], Field(description="the rig it ran on (headless runs)")]
    io: Annotated[dict[str, Any], Field(description="the rig link's statistics (a bridged "
                                                    "rig)")]
    loop_timing: Annotated[dict[str, Any], Field(description="the control loop's timing over "
                                                             "the run (the console)")]


RUN_SUMMARY: TypeAdapter[RunSummary] = TypeAdapter(RunSummary)


def readable_summary(stored: object) -> RunSummary | None:
    """A stored summary as the API shows it, or None when it is not one this version can
    read (a record must never break a list; the store keeps it as it was)."""
    if stored is None:
        return None
    try:
        return RUN_SUMMARY.validate_python(stored)
    except ValidationError:
        return None
