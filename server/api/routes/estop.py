"""The emergency stop: always accepted from anyone signed in, latched until an operator
resets it.

Its path waits for nothing the rest of the server does: the role check takes credentials
seen valid lately at once (`Authenticator.identify_urgent`; others are looked up in threads
of its own), the command goes to the control process from the event loop itself
(`EstopLatch.stop_now`: no lock, no store, no thread-pool token), and the bookkeeping is done
on the loop when it needs neither a wait for the console's lock nor the store (a repeated
stop the control process took), otherwise in a thread of its own (which sends a stop that
reached no control process again, to the one running then), never behind the thread pool
the other routes share, and the answer waits for it at most BOOKKEEPING_WAIT_S; the console
event is stored behind the answer."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

from fastapi import APIRouter, Request

from tribo.server.api.errors import responses
from tribo.server.api.models import EstopResult, EstopState
from tribo.server.api.routes import ConsoleDep
from tribo.server.auth.guard import OPERATOR, STOPPER, VIEWER, label
from tribo.server.console.latch import EstopLatch

router = APIRouter(tags=["emergency stop"])

BOOKKEEPING_THREADS = 2
"""Threads for the stops' bookkeeping only (two people pressing at once; more wait for the
console's lock anyway)."""
BOOKKEEPING_WAIT_S = 0.025
"""How long the answer waits for the bookkeeping (the console's lock, the queue cleared in
the store; a few ms on an idle console): a quarter of the stop's latency bound (README,
Safety). Beyond it the answer goes (`complete: false`) and the bookkeeping follows."""
_bookkeeping = ThreadPoolExecutor(BOOKKEEPING_THREADS, thread_name_prefix="tribo-estop")


@router.post("/api/estop", dependencies=[STOPPER],
             response_model=EstopResult, summary="Emergency stop: always accepted",
             description="Anyone signed in (viewer or above) can stop: stopping is always "
             "safe; only an operator resets (POST /api/estop/reset) and starts runs. The "
             "control process aborts the active run into the safe stop (the specimen "
             "lifted, the disk stopped) and latches; the queue is cleared (every run not yet "
             "offered to the control process is aborted); no run can be queued or starts "
             "until POST /api/estop/reset. The command goes to the control process before "
             "anything else, on a path no other request, report or bundle waits on; "
             "`sequence` names the stop in GET /api/estop's `receipts`. A software stop is "
             "not a safety-rated stop: the rig needs its own hardware emergency-stop chain.")
async def estop(request: Request) -> dict:
    """The stop goes to the control process from the event loop itself, whatever the
    thread pool is doing; the bookkeeping then runs on the loop when it needs no wait,
    otherwise in a thread of its own, waited for at most BOOKKEEPING_WAIT_S."""
    # not ConsoleDep: a sync dependency would wait for a thread-pool token
    latch: EstopLatch = request.app.state.console.latch
    by = label(request)
    sent = latch.stop_now(by)
    if sent is not None:  # else no control process took it: the thread sends it again
        result = latch.emergency_stop(sent, by, wait=False, record=False)
        if result is not None:  # done on the loop: a repeated stop
            _bookkeeping.submit(latch.record_stop, result, by)
            return result
    job = asyncio.wrap_future(_bookkeeping.submit(latch.emergency_stop, sent, by))
    done, _ = await asyncio.wait({job}, timeout=BOOKKEEPING_WAIT_S)
    return job.result() if done else latch.stop_sent(sent)


@router.get("/api/estop", dependencies=[VIEWER],
            response_model=EstopState, summary="The emergency-stop latch",
            description="With `receipts`: the last stops sent and when the control loop took "
            "each one (CLOCK_MONOTONIC): the software stop's latency to the loop, measured.")
def estop_state(console: ConsoleDep) -> dict:
    return {**console.latch.status(), "receipts": console.latch.receipts.listed()}


@router.post("/api/estop/reset", dependencies=[OPERATOR],
             response_model=EstopState, responses=responses(409),
             summary="Release the emergency-stop latch (starts nothing)",
             description="Accepted only when the control process reports the rig in its safe "
             "state: the stopped run's safe stop is over, the specimen lifted, the disk "
             "stopped. 409 with the reason otherwise, or when nothing is latched.")
def estop_reset(console: ConsoleDep, request: Request) -> dict:
    return console.latch.reset(by=label(request))
