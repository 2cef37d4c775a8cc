"""GET /api/interlocks end to end (the console in fast pace on the simulated rig): every
interlock with its limit on the current rig, the newest sample's reading, and the trip the
latch holds for, from the run event that said it until the reset releases the latch; the
live stream's status carries the same trip. Every wait is for a state of the console."""

from __future__ import annotations

import json
import math

import pytest

from tests import waiting
from tests.waiting import wait_until
from tribo.controller.config import ControllerConfig
from tribo.controller.interlock_monitor import Monitor
from tribo.controller.interlocks import INTERLOCKS
from tribo.controller.model import RigModel
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.api.routes.interlocks import interlocks_state
from tribo.server.console.supervisor import Console
from tribo.server.control.messages import StateChanged

WAIT_S = 60.0
ENDED = {"completed", "failed", "aborted"}
OVERLOAD = {"name": "overload", "max_normal_force_n": 150,
            "steps": [{"type": "touchdown", "force_n": 150},
                      {"type": "disk_speed", "rpm": 100, "duration_s": 2.0}]}
"""A touchdown overshoots its force (about 230 N for 150 N): past the recipe's own limit."""
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 100, "duration_s": 86400}]}
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 0.5},
                                    {"type": "lift_off"}]}


def wait_for(what: str, get, predicate, timeout_s: float = WAIT_S):
    """`get()` polled until `predicate` holds of it."""
    return waiting.wait_for(what, get, predicate, timeout_s, interval_s=0.02)


def ended(client, run_id: int) -> dict:
    return wait_for(f"run {run_id} ends", lambda: client.get(f"/api/runs/{run_id}").json(),
                    lambda r: r["status"] in ENDED)


def interlocks(client) -> dict:
    r = client.get("/api/interlocks")
    assert r.status_code == 200, r.text
    return r.json()


def tripped(state: dict) -> list[str]:
    return [i["name"] for i in state["interlocks"] if i["state"] == "tripped"]


def reset_once_safe(client) -> None:
    wait_for("the rig's safe state", lambda: client.get("/api/estop").json(),
             lambda e: e["resettable"])
    r = client.post("/api/estop/reset")
    assert r.status_code == 200, r.text


def assert_cleared(client) -> None:
    state = interlocks(client)
    assert (state["latched"], state["latch_reason"], state["trip"]) == (False, None, None)
    assert tripped(state) == []
    assert client.get("/api/rig").json()["interlock"] is None


def live_status(client, predicate) -> dict:
    """The first status frame of the live stream for which `predicate` holds (a new client
    gets the latest at once; the stream builds a new one within a frame of a change)."""
    with client.websocket_connect("/ws/live") as ws:
        def status() -> dict | None:  # samples frames come 25 times a second
            frame = json.loads(ws.receive_text())
            return frame if frame["type"] == "status" and predicate(frame) else None

        return wait_until(status, WAIT_S, "such a status frame", interval_s=0)


def test_every_interlock_with_its_limit_on_the_default_rig(client):
    state = wait_for("a sample", lambda: interlocks(client),
                     lambda s: s["interlocks"][0]["value"] is not None)
    assert (state["latched"], state["latch_reason"], state["trip"]) == (False, None, None)
    by_name = {i["name"]: i for i in state["interlocks"]}
    assert list(by_name) == [i.name for i in INTERLOCKS]
    limits = Monitor(RigModel.build(RigConfig()), ControllerConfig().contact_threshold_n
                     ).limits()
    for spec in INTERLOCKS:
        got = by_name[spec.name]
        assert got == {**got, "title": spec.title, "unit": spec.unit, "reading": spec.reading,
                       "detection": spec.detection, "safe_path": spec.safe_path,
                       "what_to_do": spec.what_to_do, "state": "clear"}
        assert got["limit"] == (pytest.approx(limits[spec.name]) if spec.name in limits
                                else None), spec.name
        if spec.reading is None:
            assert got["value"] is None
        else:
            assert isinstance(got["value"], float) and math.isfinite(got["value"]), spec.name
    assert (by_name["normal_force"]["limit"], by_name["normal_force"]["unit"]) == (1800.0, "N")
    assert (by_name["tangential_force"]["limit"], by_name["tangential_force"]["unit"]) == (
        570.0, "N")
    assert by_name["rig_io"]["limit"] is None
    # a following error's limit is its band's share of the reference, with floor and cap
    assert (by_name["disk_following_error"]["limit"],
            by_name["disk_following_error"]["unit"]) == (20.0, "% of the reference")
    assert by_name["disk_following_error"]["band"] == {
        "pct_of_reference": 20.0, "floor_rpm": 0.5, "cap_rpm": 100.0}
    assert by_name["vertical_following_error"]["band"] == {
        "pct_of_reference": 20.0, "floor_rpm": 10.0, "cap_rpm": 300.0}
    assert by_name["normal_force"]["band"] is None
    # the idle rig reads next to nothing: the specimen is lifted
    assert abs(by_name["normal_force"]["value"]) < 5.0
    op = client.get("/openapi.json").json()["paths"]["/api/interlocks"]["get"]
    schema = op["responses"]["200"]["content"]["application/json"]["schema"]
    assert schema == {"$ref": "#/components/schemas/InterlocksState"}


def test_a_trip_is_reported_latched_and_cleared_by_the_reset(client):
    run = client.post("/api/runs", json={"recipe": OVERLOAD}).json()
    done = ended(client, run["id"])
    assert done["status"] == "failed"
    assert done["reason"].startswith("interlock normal_force: the normal force read ")
    state = wait_for("the latch", lambda: interlocks(client), lambda s: s["latched"])
    assert state["latch_reason"] == "interlock trip (normal_force)"
    trip = state["trip"]
    assert trip["name"] == "normal_force" and trip["title"] == "normal force"
    assert trip["run_id"] == run["id"] and trip["t_s"] > 0
    values = trip["values"]
    assert values["limit_n"] == 150.0 and values["normal_force_n"] > 150.0
    assert trip["message"] == (f"the normal force read {values['normal_force_n']:.1f} N, "
                               "beyond the limit 150.0 N")
    assert done["reason"] == f"interlock normal_force: {trip['message']}"
    assert trip["untrusted"] == [] and trip["safe_path"] == "lift the specimen, stop the disk"
    assert tripped(state)[0] == "normal_force"
    # the run's event says the same
    events = client.get(f"/api/runs/{run['id']}/events").json()
    event = next(e for e in events if e["kind"] == "interlock")
    assert event["data"]["values"] == values and event["t_s"] == trip["t_s"]
    # the header's text, the live stream's status
    assert client.get("/api/rig").json()["interlock"] == done["reason"]
    status = live_status(client, lambda f: f["estop"]["latched"])
    assert status["trip"] == trip and status["tripped"][0] == "normal_force"
    assert status["interlock"] == done["reason"]

    # latched like the emergency stop: no run can be queued
    refused = client.post("/api/runs", json={"recipe": SHORT})
    assert refused.status_code == 409, refused.text
    assert "interlock trip (normal_force) is latched" in refused.json()["detail"]

    reset_once_safe(client)
    assert_cleared(client)
    # the console's own record: the trip latched, then the reset
    reset, latched = client.get("/api/events", params={"limit": 2}).json()["items"]
    assert (reset["kind"], reset["message"]) == (
        "estop_reset", "interlock trip (normal_force) reset by local")
    assert (latched["kind"], latched["message"], latched["run_id"]) == (
        "interlock", done["reason"], run["id"])
    assert latched["data"] == {"name": "normal_force", "trip": trip}
    status = live_status(client, lambda f: not f["estop"]["latched"])
    assert (status["trip"], status["tripped"], status["interlock"]) == (None, [], None)
    again = client.post("/api/runs", json={"recipe": SHORT})
    assert again.status_code == 201, again.text
    assert ended(client, again.json()["id"])["status"] == "completed"
    assert_cleared(client)


def test_a_fault_injected_during_a_run_trips_its_interlock(client):
    run = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_for("the disk_speed step", lambda: client.get("/api/rig").json(),
             lambda s: s["active_run_id"] == run["id"] and s["step_index"] == 1)
    r = client.post("/api/sim/faults", json={"faults": [
        {"type": "load_cell_saturated", "at_s": 0, "duration_s": 0.3}]})
    assert r.status_code == 200, r.text
    assert [f["type"] for f in r.json()["faults"]] == ["load_cell_saturated"]
    done = ended(client, run["id"])
    assert done["status"] == "failed"
    assert done["reason"].startswith("interlock load_cell_saturated: ")
    state = wait_for("the latch", lambda: interlocks(client), lambda s: s["latched"])
    assert state["latch_reason"] == "interlock trip (load_cell_saturated)"
    trip = state["trip"]
    assert (trip["name"], trip["run_id"], trip["untrusted"]) == (
        "load_cell_saturated", run["id"], ["load_cell"])
    # the normal channel read its full range, at or beyond the saturation limit
    assert trip["values"]["channel"] == "normal"
    assert trip["values"]["raw_n"] >= trip["values"]["saturation_n"] == pytest.approx(
        state["interlocks"][0]["limit"])
    assert "lift by the carrier position" in trip["safe_path"]
    assert "load_cell_saturated" in tripped(state)
    assert client.post("/api/runs", json={"recipe": SHORT}).status_code == 409

    reset_once_safe(client)
    assert_cleared(client)


def test_a_latch_without_a_run_event_names_its_interlock_only(store):
    """The rig I/O fault of an idle rig: the control process latches, no run says why."""
    console = Console(store, RigConfig())
    console.dispatch.handle(StateChanged("idle", None, None, "interlock trip (rig_io)", True))
    state = interlocks_state(console)
    assert (state["latched"], state["latch_reason"], state["trip"]) == (
        True, "interlock trip (rig_io)", None)
    assert tripped(state) == ["rig_io"]
    assert all(i["value"] is None for i in state["interlocks"])  # no sample: not started
    assert console.latch.trips.interlock == "interlock trip (rig_io)"
    # an emergency stop names no interlock
    other = Console(store, RigConfig())
    other.dispatch.handle(StateChanged("idle", None, None, "emergency stop", True))
    assert tripped(interlocks_state(other)) == [] and other.latch.trips.interlock is None


def test_a_fault_injected_while_idle_is_the_next_runs(client):
    """With no run active a fault waits for the next run (its at_s from the run's start):
    the idle rig does not develop it, the run it is given trips on it."""
    r = client.post("/api/sim/faults", json={"faults": [
        {"type": "load_cell_saturated", "at_s": 0.5, "duration_s": 0.3}]})
    assert r.status_code == 200, r.text
    assert r.json()["t_s"] == 0.0 and r.json()["faults"][0]["state"] == "pending"
    assert interlocks(client)["latched"] is False
    run = client.post("/api/runs", json={"recipe": LONG}).json()
    assert ended(client, run["id"])["reason"].startswith("interlock load_cell_saturated: ")
    state = wait_for("the latch", lambda: interlocks(client), lambda s: s["latched"])
    assert state["latch_reason"] == "interlock trip (load_cell_saturated)"
    assert state["trip"]["run_id"] == run["id"]
    # the idle loop steps on the run's rig: the fault ends at its end (0.8 s of rig time),
    # after the run's trip; none left acting then
    listed = wait_for("the fault's end", lambda: client.get("/api/sim/faults").json(),
                      lambda got: all(f["state"] == "ended" for f in got["faults"]))
    assert listed["t_s"] == 0.0 and [(f["type"], f["state"], f["scope"]) for f in listed[
        "faults"]] == [("load_cell_saturated", "ended", "idle_rig")]
    reset_once_safe(client)
    assert_cleared(client)
