"""A run's report (HTML page and PDF) and its download bundle (zip).

Made for a run that has ended (completed, failed, aborted, interrupted): a queued or
running run is refused with 409, since its figures come at each step's end and its trace
is still growing; a report is the record of a test, not a live view (the dashboard is).
A run that ended before it started gets a report that says so.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, Response
from starlette.concurrency import run_in_threadpool

from tribo.controller.lifecycle import RunStatus
from tribo.server.api.admission import give_back
from tribo.server.api.errors import responses
from tribo.server.api.routes import RunId
from tribo.server.api.routes.runs import get_run_or_404
from tribo.server.auth.guard import VIEWER
from tribo.server.console.supervisor import Console
from tribo.server.report.pool import REPORT_QUEUE, Busy, ReportPool

router = APIRouter(tags=["results"])

CHUNK_BYTES = 1 << 20
"""A cached file is sent a megabyte at a time (Starlette's default is 64 kB: sixteen times
the event loop's turns for the same bundle)."""
UNFINISHED = (RunStatus.QUEUED, RunStatus.RUNNING)


class PDFResponse(Response):
    media_type = "application/pdf"


class ZipResponse(Response):
    media_type = "application/zip"


class CachedFile(FileResponse):
    chunk_size = CHUNK_BYTES


def _binary(media: str, what: str) -> dict[int | str, dict[str, Any]]:
    return {200: {"content": {media: {"schema": {"type": "string", "format": "binary"}}},
                  "description": what}}


HTML = {200: {"content": {"text/html": {"schema": {"type": "string"}}},
              "description": "the report as one HTML page that stands alone (inline styles "
              "and SVG plots, no script)"}}
PDF = _binary("application/pdf", "the report as a PDF (A4)")
ZIP = _binary("application/zip", "trace.csv, metadata.json, results.json, stribeck.csv "
              "(when the run recorded a curve), report.html and report.pdf")
BUSY = {429: {"description": "Every report worker is busy and the queue is full: retry "
              "after Retry-After seconds", "headers": {"Retry-After": {
                  "description": "seconds to wait", "schema": {"type": "integer"}}},
              "content": {"application/json": {
                  "schema": {"$ref": "#/components/schemas/ErrorMessage"}}}}}
ENDED = ("The run must have ended (completed, failed, aborted or interrupted): a queued or "
         "running run gets 409. A run that ended before it started gets a report saying so. "
         "Built in a worker process (at most `tribo serve --report-workers` at once, "
         f"{REPORT_QUEUE} more waiting, beyond that 429 with Retry-After) and kept for the "
         "next request while the run's record is unchanged.")


def _ended(console: Console, run_id: int) -> dict[str, Any]:
    run = get_run_or_404(console, run_id)
    if run["status"] in UNFINISHED:
        raise HTTPException(409, f"run {run_id} is {run['status']}: its report and bundle "
                            "are made once it has ended (its figures come at each step's "
                            "end)")
    return run


def _disposition(kind: str, run_id: int, name: str) -> dict[str, str]:
    return {"Content-Disposition": f'{kind}; filename="run-{run_id}-{name}"'}


async def _cached(request: Request, run_id: int, name: str, media: str,
                  disposition: str) -> CachedFile:
    """`name` of the ended run `run_id` from the report pool (built if need be)."""
    run = await run_in_threadpool(_ended, request.app.state.console, run_id)
    pool: ReportPool = request.app.state.reports
    give_back(request.state)  # the build may take minutes: others take the place meanwhile
    try:
        path = await pool.file(run, name)
    except Busy as exc:
        raise HTTPException(429, str(exc), headers={"Retry-After": str(exc.retry_after_s)}
                            ) from None
    return CachedFile(path, media_type=media,
                      headers=_disposition(disposition, run_id, name))


@router.get("/api/runs/{run_id}/report.html", dependencies=[VIEWER],
            response_class=HTMLResponse, responses={**HTML, **responses(404, 409, 422), **BUSY},
            summary="The run's test report as an HTML page", description=ENDED)
async def report_html(request: Request, run_id: RunId) -> CachedFile:
    return await _cached(request, run_id, "report.html", "text/html", "inline")


@router.get("/api/runs/{run_id}/report.pdf", dependencies=[VIEWER],
            response_class=PDFResponse, responses={**PDF, **responses(404, 409, 422), **BUSY},
            summary="The run's test report as a PDF", description=ENDED)
async def report_pdf(request: Request, run_id: RunId) -> CachedFile:
    return await _cached(request, run_id, "report.pdf", "application/pdf", "inline")


@router.get("/api/runs/{run_id}/bundle.zip", dependencies=[VIEWER],
            response_class=ZipResponse, responses={**ZIP, **responses(404, 409, 422), **BUSY},
            summary="The run's files and report in one zip", description=ENDED)
async def bundle_zip(request: Request, run_id: RunId) -> CachedFile:
    return await _cached(request, run_id, "bundle.zip", "application/zip", "attachment")
