"""The interlocks: each one's limit on the current rig, the reading it judges, whether it
tripped, and the trip the latch holds for."""

from __future__ import annotations

import math
from typing import Any

from fastapi import APIRouter

from tribo.controller.config import ControllerConfig
from tribo.controller.interlock_monitor import Monitor
from tribo.controller.interlocks import INTERLOCKS
from tribo.server.api.models import InterlocksState
from tribo.server.api.routes import ConsoleDep
from tribo.server.auth.guard import VIEWER
from tribo.server.console.supervisor import Console

router = APIRouter(tags=["interlocks"])


def _number(value: Any) -> float | None:
    """A finite number, or None (JSON has no NaN or infinity)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def interlocks_state(console: Console) -> dict[str, Any]:
    """GET /api/interlocks's body (see its description)."""
    monitor = Monitor(console.rig_setup.active.model, ControllerConfig().contact_threshold_n)
    limits, bands = monitor.limits(), monitor.bands()
    state = console.latch.interlock_state()
    sample = console.host.latest_sample() or {}
    tripped = set(state["tripped"])
    return {
        "latched": state["latched"], "latch_reason": state["latch_reason"],
        "trip": state["trip"],
        "interlocks": [{
            "name": i.name, "title": i.title, "limit": _number(limits.get(i.name)),
            "unit": i.unit, "band": bands.get(i.name), "reading": i.reading,
            "value": _number(sample.get(i.reading)) if i.reading else None,
            "detection": i.detection, "safe_path": i.safe_path, "what_to_do": i.what_to_do,
            "state": "tripped" if i.name in tripped else "clear"} for i in INTERLOCKS]}


@router.get("/api/interlocks", dependencies=[VIEWER], response_model=InterlocksState,
            summary="The interlocks: limits, current readings, the trip the latch holds for",
            description="Every interlock the control process checks each period of a run, "
            "with its limit on the console's rig and its active rig model (with the default "
            "controller settings; a recipe's own max_normal_force_n may lower the normal "
            "force limit for its run), the trace column it judges and that column's value "
            "in the newest sample, how soon it trips, how the safe stop brings the rig to "
            "rest after it and what to do. A trip fails the run into its safe stop and "
            "latches like the emergency stop: `trip` is the first trip since the last reset "
            "(its interlock's `state` tripped, with those the safe stop met after it) until "
            "POST /api/estop/reset releases the latch once the rig is in its safe state.")
def get_interlocks(console: ConsoleDep) -> dict[str, Any]:
    return interlocks_state(console)
