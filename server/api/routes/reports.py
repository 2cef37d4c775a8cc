"""A run's report (HTML page and PDF) and its download bundle (zip).

Made for a run that has ended (completed, failed, aborted, interrupted): a queued or
running run is refused with 409, since its figures come at each step's end and its trace
is still growing; a report is the record of a test, not a live view (the dashboard is).
A run that ended before it started gets a report that says so.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from typing import IO, Any

from fastapi import APIRouter, HTTPException
from fastapi.responses import HTMLResponse, Response, StreamingResponse

from controller.lifecycle import RunStatus
from server.api.errors import responses
from server.api.routes import ConsoleDep, RunId
from server.api.routes.runs import get_run_or_404
from server.auth.guard import VIEWER
from server.console.supervisor import Console
from server.report.bundle import write_bundle
from server.report.content import build_content, from_store
from server.report.html import render_html
from server.report.pdf import render_pdf

router = APIRouter(tags=["results"])

CHUNK_BYTES = 1 << 20
"""The bundle is streamed from its temporary file a megabyte at a time."""
UNFINISHED = (RunStatus.QUEUED, RunStatus.RUNNING)


class PDFResponse(Response):
    media_type = "application/pdf"


class ZipResponse(StreamingResponse):
    media_type = "application/zip"


def _binary(media: str, what: str) -> dict[int | str, dict[str, Any]]:
    return {200: {"content": {media: {"schema": {"type": "string", "format": "binary"}}},
                  "description": what}}


HTML = {200: {"content": {"text/html": {"schema": {"type": "string"}}},
              "description": "the report as one HTML page that stands alone (inline styles "
              "and SVG plots, no script)"}}
PDF = _binary("application/pdf", "the report as a PDF (A4)")
ZIP = _binary("application/zip", "trace.csv, metadata.json, results.json, stribeck.csv "
              "(when the run recorded a curve), report.html and report.pdf")
ENDED = ("The run must have ended (completed, failed, aborted or interrupted): a queued or "
         "running run gets 409. A run that ended before it started gets a report saying so.")


def _ended(console: Console, run_id: int) -> dict[str, Any]:
    run = get_run_or_404(console, run_id)
    if run["status"] in UNFINISHED:
        raise HTTPException(409, f"run {run_id} is {run['status']}: its report and bundle "
                            "are made once it has ended (its figures come at each step's "
                            "end)")
    return run


def _disposition(kind: str, run_id: int, name: str) -> dict[str, str]:
    return {"Content-Disposition": f'{kind}; filename="run-{run_id}-{name}"'}


@router.get("/api/runs/{run_id}/report.html", dependencies=[VIEWER],
            response_class=HTMLResponse, responses={**HTML, **responses(404, 409, 422)},
            summary="The run's test report as an HTML page", description=ENDED)
def report_html(console: ConsoleDep, run_id: RunId) -> HTMLResponse:
    _ended(console, run_id)
    page = render_html(build_content(from_store(console.store, run_id)))
    return HTMLResponse(page, headers=_disposition("inline", run_id, "report.html"))


@router.get("/api/runs/{run_id}/report.pdf", dependencies=[VIEWER],
            response_class=PDFResponse, responses={**PDF, **responses(404, 409, 422)},
            summary="The run's test report as a PDF", description=ENDED)
def report_pdf(console: ConsoleDep, run_id: RunId) -> PDFResponse:
    _ended(console, run_id)
    body = render_pdf(build_content(from_store(console.store, run_id)))
    return PDFResponse(body, headers=_disposition("inline", run_id, "report.pdf"))


def _stream(f: IO[bytes]) -> Iterator[bytes]:
    try:
        while chunk := f.read(CHUNK_BYTES):
            yield chunk
    finally:
        f.close()


@router.get("/api/runs/{run_id}/bundle.zip", dependencies=[VIEWER],
            response_class=ZipResponse, responses={**ZIP, **responses(404, 409, 422)},
            summary="The run's files and report in one zip", description=ENDED)
def bundle_zip(console: ConsoleDep, run_id: RunId) -> ZipResponse:
    _ended(console, run_id)
    f = tempfile.TemporaryFile()  # noqa: SIM115 - closed by _stream once sent
    try:
        write_bundle(console.store, run_id, f)
        size = f.tell()
        f.seek(0)
    except BaseException:
        f.close()
        raise
    return ZipResponse(_stream(f), headers={**_disposition("attachment", run_id, "bundle.zip"),
                                            "Content-Length": str(size)})
