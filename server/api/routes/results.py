"""A run's data: its trace and Stribeck curve as CSV, its figures, its events."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import StreamingResponse

from tribo.server.api.errors import invalid, responses
from tribo.server.api.models import Results, RunEventOut
from tribo.server.api.routes import ConsoleDep, RunId
from tribo.server.api.routes.runs import get_run_or_404
from tribo.server.auth.guard import VIEWER
from tribo.server.results.csv_writer import HEADER, format_rows, stribeck_lines

router = APIRouter(tags=["results"])

MAX_TIME_S = 1e9


class CSVResponse(StreamingResponse):
    media_type = "text/csv"


CSV = {200: {"content": {"text/csv": {"schema": {"type": "string"}}},
             "description": "CSV text with a header line"}}


@router.get("/api/runs/{run_id}/trace.csv", dependencies=[VIEWER], response_class=CSVResponse,
            responses={**CSV, **responses(404, 422)},
            summary="The run's trace, streamed (the columns of GET /api/trace/columns, as "
            "tribo run writes them)",
            description="Rows with start_s <= t_s < end_s; every: every n-th of those rows.")
def trace_csv(console: ConsoleDep, run_id: RunId,
              start_s: Annotated[float | None, Query(ge=0, le=MAX_TIME_S,
                                                     allow_inf_nan=False)] = None,
              end_s: Annotated[float | None, Query(ge=0, le=MAX_TIME_S,
                                                   allow_inf_nan=False)] = None,
              every: Annotated[int, Query(ge=1, le=100000)] = 1) -> CSVResponse:
    get_run_or_404(console, run_id)
    if start_s is not None and end_s is not None and end_s < start_s:
        raise invalid(["query", "end_s"], f"must be at least start_s ({start_s:g} s), got "
                      f"{end_s:g} s", "less_than_start")
    blocks = console.records.trace_rows(run_id, start_s=start_s, end_s=end_s, every=every)

    def body() -> Iterator[bytes]:
        yield HEADER.encode()
        for block in blocks:
            yield format_rows(block)

    return CSVResponse(body(), headers={
        "Content-Disposition": f'attachment; filename="run-{run_id}-trace.csv"'})


@router.get("/api/runs/{run_id}/results", dependencies=[VIEWER], response_model=Results,
            responses=responses(404, 422),
            summary="Per-step figures, Stribeck points and fit, recorded profile")
def results(console: ConsoleDep, run_id: RunId) -> dict[str, Any]:
    get_run_or_404(console, run_id)
    return console.records.results(run_id) or {
        "run_id": run_id, "figures": None, "stribeck_points": None, "stribeck_fit": None,
        "profile": None}


@router.get("/api/runs/{run_id}/stribeck.csv", dependencies=[VIEWER], response_class=CSVResponse,
            responses={**CSV, **responses(404, 422)},
            summary="The run's Stribeck curve: friction coefficient against sliding speed, "
            "the mean of the accelerating and the decelerating branch and each branch")
def stribeck_csv(console: ConsoleDep, run_id: RunId) -> CSVResponse:
    get_run_or_404(console, run_id)
    res = console.records.results(run_id)
    points = res and res.get("stribeck_points")
    if not isinstance(points, dict) or not points:
        raise HTTPException(404, f"run {run_id} recorded no Stribeck curve")
    lines = stribeck_lines(points)
    return CSVResponse(iter([s.encode() for s in lines]), headers={
        "Content-Disposition": f'attachment; filename="run-{run_id}-stribeck.csv"'})


@router.get("/api/runs/{run_id}/events", dependencies=[VIEWER], response_model=list[RunEventOut],
            responses=responses(404, 422), summary="The run's events, in time order")
def events(console: ConsoleDep, run_id: RunId) -> list[dict[str, Any]]:
    get_run_or_404(console, run_id)
    return console.records.events(run_id)
