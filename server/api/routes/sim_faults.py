"""Simulation only: faults the simulated rig develops, injected while it runs.

The control process's in-process simulated rig takes them at its rig I/O seam, so the
control system meets them only as a real rig's failure would show (its readings, its
drives, its link) and its interlocks judge them; a console on a bridge (`tribo serve --io
udp://...`) refuses them with 409 (a bridge's simulated rig takes its faults from its own
rig file)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Request
from pydantic import ValidationError

from tribo.controller.faults import MAX_FAULTS
from tribo.controller.strict import readable_errors
from tribo.server.api.audit_trail import note
from tribo.server.api.errors import json_body, responses, unprocessable
from tribo.server.api.models import SimFaultsIn, SimFaultsOut, SimRecoverOut
from tribo.server.api.openapi import request_body
from tribo.server.api.routes import ConsoleDep
from tribo.server.auth.guard import ADMIN, OPERATOR, VIEWER, label
from tribo.server.console.simulation import FaultRefused
from tribo.server.console.supervisor import Console

router = APIRouter(tags=["simulation"])

AT_S = ("`at_s` is run time on the simulated rig's clock: the active run's time since it "
        "began (the answer's `t_s` is that clock now); a fault whose at_s is already past "
        "begins at the next period, one with a duration_s ends that long after it began. With "
        "no run active, the faults added are the next run's, timed from its start (`t_s` 0), "
        "and those of the idle rig (the last run's, which go on acting after it: a fault "
        "without a duration_s lasts until cleared) are listed too: each fault's `scope` "
        "says which rig it is of (run, idle_rig, next_run); a clear ends both.")


def faults_body(body: Any) -> SimFaultsIn:
    """The body validated, or a 422 naming every field."""
    try:
        return SimFaultsIn.model_validate(body)
    except ValidationError as exc:
        raise unprocessable(readable_errors(exc.errors(include_url=False), SimFaultsIn)) from None


def _send(console: Console, add: tuple[dict[str, Any], ...] = (), clear: bool = False
          ) -> dict[str, Any]:
    try:
        return console.sim.faults(add, clear)
    except FaultRefused as exc:  # the simulated rig refused a fault the schema took
        raise HTTPException(422, [{"loc": ["faults"], "msg": str(exc),
                                   "type": "value_error"}]) from None


@router.post("/api/sim/faults", dependencies=[OPERATOR], response_model=SimFaultsOut,
             summary="Simulation only: the simulated rig develops these faults",
             description="Adds the faults (or, with `clear`, replaces the simulated rig's "
             "faults by them) and answers the rig's faults with their states. " + AT_S
             + " The faults act at the rig I/O seam: the control system sees only what a "
             "real failure would show, and its interlocks trip on it. Strict: an unknown "
             "field, a wrong type or a value out of range is refused with 422 naming the "
             "field. 409 when the console's rig I/O is a bridge (no in-process simulation), "
             f"when the rig would have more than {MAX_FAULTS} faults not ended, or when the "
             "control process does not answer (it is being restarted).",
             openapi_extra=request_body(SimFaultsIn, "the faults to add"),
             responses=responses(409, 408, 413, 415, 422))
def post_faults(console: ConsoleDep, body: Annotated[Any, Depends(json_body)]
                ) -> dict[str, Any]:
    request = faults_body(body)
    return _send(console, tuple(f.model_dump(mode="json") for f in request.faults),
                 request.clear)


@router.get("/api/sim/faults", dependencies=[VIEWER], response_model=SimFaultsOut,
            summary="Simulation only: the simulated rig's faults and their states",
            description=AT_S + " 409 when the console's rig I/O is a bridge, or the control "
            "process does not answer.", responses=responses(409))
def get_faults(console: ConsoleDep) -> dict[str, Any]:
    return _send(console)


@router.delete("/api/sim/faults", dependencies=[OPERATOR], response_model=SimFaultsOut,
               summary="Simulation only: clear the simulated rig's faults",
               description="Every fault of the simulated rig ends now, pending ones too: its "
               "readings, drives and link are its own again (what a fault tripped stays "
               "latched until POST /api/estop/reset). The answer lists the faults, each "
               "ended. 409 when the console's rig I/O is a bridge, or the control process "
               "does not answer.", responses=responses(409))
def delete_faults(console: ConsoleDep) -> dict[str, Any]:
    return _send(console, clear=True)


@router.post("/api/sim/recover", dependencies=[ADMIN], response_model=SimRecoverOut,
             summary="Simulation only: get the simulated rig out of a latched state",
             description="Admin, simulated console only, no run active: every fault of the "
             "simulated rig ends (the idle rig's and the next run's), the idle rig is "
             "replaced by a new simulated rig of the same rig file (specimen lifted, disk at "
             "rest), and a latch that held is reset as POST /api/estop/reset does, judged on "
             "the new rig (it starts nothing). For a latch the old rig held unresettable: a "
             "fault that outlived its run (a stuck load cell reading the pressed force), a "
             "specimen left pressed by a drive an interlock switched off. Audited, and a "
             "console event `sim_recover`. 409 when the console's rig I/O is a bridge (a real "
             "rig is brought to its safe state by hand), while a run is active, or when the "
             "control process does not answer.", responses=responses(409))
def recover(console: ConsoleDep, request: Request) -> dict[str, Any]:
    result = console.sim.recover(by=label(request))
    note(request, target="simulated rig", faults_cleared=len(result["faults_cleared"]),
         latch=result["latch"], latch_released=result["latch_released"])
    return result
