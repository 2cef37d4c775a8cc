"""The emergency stop: always accepted, latched until an operator resets it."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from server.api.errors import responses
from server.api.models import EstopResult, EstopState
from server.api.routes import ConsoleDep
from server.auth.guard import OPERATOR, VIEWER, label

router = APIRouter(tags=["emergency stop"])


@router.post("/api/estop", dependencies=[OPERATOR],
             response_model=EstopResult, summary="Emergency stop: always accepted",
             description="The control process aborts the active run into the safe stop (the "
             "specimen lifted, the disk stopped) and latches; the queue is cleared (every run "
             "not yet offered to the control process is aborted); no run can be queued or "
             "starts until POST /api/estop/reset. A software stop is not a safety-rated stop: "
             "the rig needs its own hardware emergency-stop chain.")
async def estop(console: ConsoleDep, request: Request) -> dict:
    """The stop goes to the control process from the event loop itself, whatever the
    thread pool is doing; the console's bookkeeping then runs in the pool."""
    by = label(request)
    sent_to = console.stop_now(by)
    return await run_in_threadpool(console.emergency_stop, sent_to, by)


@router.get("/api/estop", dependencies=[VIEWER],
            response_model=EstopState, summary="The emergency-stop latch")
def estop_state(console: ConsoleDep) -> dict:
    return console.latch_state()


@router.post("/api/estop/reset", dependencies=[OPERATOR],
             response_model=EstopState, responses=responses(409),
             summary="Release the emergency-stop latch (starts nothing)",
             description="Accepted only when the control process reports the rig in its safe "
             "state: the stopped run's safe stop is over, the specimen lifted, the disk "
             "stopped. 409 with the reason otherwise, or when nothing is latched.")
def estop_reset(console: ConsoleDep, request: Request) -> dict:
    return console.reset_latch(by=label(request))
