"""The control loop latches on an interlock trip like on an emergency stop: no run starts
until a reset, and the reset waits for the rig to read safe; the simulated rig's faults
can be changed while it runs (`SimFaults`). In this process: `ControlLoop` stepped by the
test, its messages collected."""

from __future__ import annotations

import pytest

from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.server.control.commands import ResetLatch, SimFaults, StartRun
from tribo.server.control.messages import RefusalCause, Refused, Reply, RunEnded, RunEvent

RECIPE = {"name": "press", "steps": [
    {"type": "touchdown", "force_n": 200.0},
    {"type": "disk_speed", "rpm": 100.0, "duration_s": 2.0}]}
MAX_PERIODS = 20_000


def _until(loop, predicate) -> None:
    for _ in range(MAX_PERIODS):
        if predicate():
            return
        loop._period()
    raise AssertionError("the loop never got there")


def _sent(loop, kind):
    return [m for m in loop.sent if isinstance(m, kind)]


def test_a_trip_latches_until_a_reset_the_rig_reads_safe_for(loop):
    rig = {"faults": [{"type": "load_cell_saturated", "at_s": 1.0}]}
    loop._handle(StartRun(1, RECIPE, rig, 0))
    _until(loop, lambda: _sent(loop, RunEnded))
    (ended,) = _sent(loop, RunEnded)
    assert ended.status is RunStatus.FAILED
    assert ended.reason.startswith("interlock load_cell_saturated: ")
    assert ended.summary["interlock"]["values"]["raw_n"] == 2000.0
    assert loop.latch == "interlock trip (load_cell_saturated)"
    # the trip first; then, once each, what the cell's failure trips besides (not acted on:
    # the safe stop already does without the load cell)
    events = [e for e in _sent(loop, RunEvent) if e.kind == "interlock"]
    assert events[0].data["name"] == "load_cell_saturated" and events[0].data["what_to_do"]
    names = [e.data["name"] for e in events]
    assert len(names) == len(set(names))
    assert all(set(e.data["untrusted"]) <= {"load_cell"} for e in events)
    # latched: the next run is refused
    loop._handle(StartRun(2, RECIPE, {}, 0))
    refused = _sent(loop, Refused)[-1]
    assert refused.cause is RefusalCause.LATCHED and refused.run_id == 2
    assert "interlock trip (load_cell_saturated) is latched" in refused.message
    # the saturated cell still reads its range: the reset is refused, naming why
    loop._handle(ResetLatch(5))
    refused = _sent(loop, Refused)[-1]
    assert refused.cause is RefusalCause.UNSAFE and "load cell reads" in refused.message
    assert loop.latch is not None
    # the rig file's fault has no duration: it outlives its run on the idle rig, and the
    # fault list says so (it is what holds the reset refused)
    loop._handle(SimFaults(4))
    fault = {"type": "load_cell_saturated", "at_s": 1.0, "duration_s": None,
             "channel": "normal", "direction": "positive"}
    assert _sent(loop, Reply)[-1].data == {"t_s": 0.0, "faults": [
        fault | {"state": "active", "scope": "idle_rig"}]}
    # the fault cleared (the operator fixed the cable): the reset goes through
    loop._handle(SimFaults(6, clear=True))
    assert _sent(loop, Reply)[-1].data == {"t_s": 0.0, "faults": [
        fault | {"state": "ended", "scope": "idle_rig"}]}
    loop._period()
    loop._period()
    loop._handle(ResetLatch(7))
    assert _sent(loop, Reply)[-1].request_id == 7 and loop.latch is None
    loop._handle(StartRun(3, RECIPE, {}, 0))
    assert loop.run_id == 3 and loop.engine.state is EngineState.RUNNING


def test_sim_faults_injected_into_a_running_run_trip_it(loop):
    loop._handle(StartRun(1, RECIPE, {}, 0))
    _until(loop, lambda: loop.engine.k * 0.002 >= 1.0)
    loop._handle(SimFaults(3, add=({"type": "specimen_break", "at_s": 0.0},)))
    reply = _sent(loop, Reply)[-1]
    assert reply.request_id == 3 and reply.data["t_s"] == pytest.approx(1.0, abs=0.003)
    assert [f["type"] for f in reply.data["faults"]] == ["specimen_break"]
    _until(loop, lambda: _sent(loop, RunEnded))
    assert _sent(loop, RunEnded)[0].reason.startswith("interlock contact_lost: ")
    assert loop.latch == "interlock trip (contact_lost)"


def test_a_bad_fault_is_refused_naming_its_field(loop):
    loop._handle(SimFaults(4, add=({"type": "disk_jam", "at_s": -1.0},)))
    refused = _sent(loop, Refused)[-1]
    assert refused.cause is RefusalCause.INVALID and refused.request_id == 4
    assert "at_s" in refused.message and "greater than or equal to 0" in refused.message


def test_faults_injected_while_idle_are_the_next_runs_and_an_idle_rig_has_none(loop):
    """A rig file's faults, and those injected with no run active, are a run's, timed from
    its start: the idle rig between runs develops none of them (it would latch itself)."""
    assert loop.session.backend.rig_io.rig.faults == []  # the idle rig's own
    loop._handle(SimFaults(1, add=({"type": "drive_fault", "at_s": 0.5},)))
    reply = _sent(loop, Reply)[-1]
    assert reply.data["t_s"] == 0.0 and reply.data["faults"][0]["state"] == "pending"
    for _ in range(500):  # 1 s of the idle rig: nothing trips
        loop._period()
    assert loop.latch is None and not loop.engine.io.faults()
    loop._handle(StartRun(1, RECIPE, {"faults": [{"type": "disk_jam", "at_s": 60.0}]}, 0))
    states = loop.session.backend.fault_injection().fault_states()
    assert [(f["type"], f["at_s"]) for f in states] == [("disk_jam", 60.0), ("drive_fault", 0.5)]
    _until(loop, lambda: _sent(loop, RunEnded))
    assert _sent(loop, RunEnded)[0].reason.startswith("interlock rig_io: vertical drive fault")
    assert loop.session.next_faults == []

