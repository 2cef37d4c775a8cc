"""The simulation-only fault API (POST, GET, DELETE /api/sim/faults): a strict body whose
refusals name the field, the simulated rig's faults listed with their states, cleared on
request; refused with 409 on a console whose rig I/O is a bridge."""

from __future__ import annotations

import re

import pytest
from fastapi import HTTPException

from tests import waiting
from tests.localclient import local_client
from tests.server.bridge.conftest import PlantProcess
from tribo.controller.faults import FAULT_TYPES, MAX_FAULTS
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.server.api.app import create_app
from tribo.server.api.routes.sim_faults import _send
from tribo.server.console.errors import ConflictError
from tribo.server.console.supervisor import Console
from tribo.server.control.messages import RefusalCause, Refused, Reply
from tribo.server.storage import Store

LATER = 1e5
WAIT_S = 60.0  # what a test waits for a state at most (never reached when all is well)
PRESSED = {"name": "pressed", "steps": [{"type": "touchdown", "force_n": 200},
                                        {"type": "disk_speed", "rpm": 60, "duration_s": 3600}]}
"""An at_s no test reaches: the fault stays pending (the idle rig's clock runs too)."""


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    db = tmp_path_factory.mktemp("sim_faults") / "tribo.db"
    app = create_app(Store(f"sqlite:///{db}"), load_rig(None), "fast")
    with local_client(app) as c:
        yield c


@pytest.fixture(autouse=True)
def no_faults(client):
    """Each test starts and ends with every fault of the rig ended."""
    assert client.delete("/api/sim/faults").status_code == 200
    yield
    assert client.delete("/api/sim/faults").status_code == 200
    assert not client.get("/api/estop").json()["latched"]  # nothing here may trip


def post(client, body):
    return client.post("/api/sim/faults", json=body)


def refusal(response) -> tuple[list, str]:
    assert response.status_code == 422, response.text
    errors = response.json()["detail"]
    assert len(errors) == 1, errors
    return errors[0]["loc"], errors[0]["msg"]


def live(listing: dict) -> list[dict]:
    return [f for f in listing["faults"] if f["state"] != "ended"]


def test_a_fault_is_added_listed_and_cleared(client):
    r = post(client, {"faults": [{"type": "load_cell_saturated", "at_s": LATER,
                                  "duration_s": 0.3}]})
    assert r.status_code == 200, r.text
    body = r.json()
    assert isinstance(body["t_s"], float) and body["t_s"] >= 0
    assert live(body) == [{"type": "load_cell_saturated", "at_s": LATER, "duration_s": 0.3,
                           "channel": "normal", "direction": "positive", "state": "pending",
                           "scope": "next_run"}]
    # added to those it has; GET adds nothing
    r = post(client, {"faults": [{"type": "disk_jam", "at_s": LATER, "torque_nm": 5}]})
    assert [f["type"] for f in live(r.json())] == ["load_cell_saturated", "disk_jam"]
    listed = client.get("/api/sim/faults")
    assert listed.status_code == 200
    assert live(listed.json()) == live(r.json())
    assert listed.json()["t_s"] >= body["t_s"]
    # `clear`: instead of them
    r = post(client, {"faults": [{"type": "io_timeout", "at_s": LATER}], "clear": True})
    assert [f["type"] for f in live(r.json())] == ["io_timeout"]
    # DELETE ends every one of them
    cleared = client.delete("/api/sim/faults")
    assert cleared.status_code == 200 and live(cleared.json()) == []
    assert live(client.get("/api/sim/faults").json()) == []


def test_every_fault_type_is_taken_with_its_defaults(client):
    r = post(client, {"faults": [{"type": t, "at_s": LATER} for t in FAULT_TYPES]})
    assert r.status_code == 200, r.text
    faults = live(r.json())
    assert [f["type"] for f in faults] == list(FAULT_TYPES)
    assert all(f["state"] == "pending" and f["duration_s"] is None for f in faults)
    jump = next(f for f in faults if f["type"] == "encoder_jump")
    assert (jump["encoder"], jump["counts"]) == ("vertical", 100_000)


@pytest.mark.parametrize("fault,loc,needle", [
    ({"type": "load_cell_melted", "at_s": 0}, ["faults", 0, "type"],
     "unknown fault type 'load_cell_melted'; expected one of: load_cell_stuck"),
    ({"at_s": 0}, ["faults", 0, "type"], "missing fault type"),
    ({"type": "io_timeout", "at_s": 0, "where": "x"}, ["faults", 0, "where"],
     "unknown field 'where'; allowed: at_s, duration_s, type"),
    ({"type": "io_timeout", "at_s": -1}, ["faults", 0, "at_s"], "must be at least 0 s, got -1"),
    ({"type": "io_timeout", "at_s": 2e6}, ["faults", 0, "at_s"], "must be at most"),
    ({"type": "io_timeout", "at_s": "1"}, ["faults", 0, "at_s"], "valid number"),
    ({"type": "io_timeout", "at_s": True}, ["faults", 0, "at_s"], "valid number"),
    ({"type": "io_timeout"}, ["faults", 0, "at_s"], "required"),
    ({"type": "io_timeout", "at_s": 0, "duration_s": 0}, ["faults", 0, "duration_s"],
     "must be more than 0 s"),
    ({"type": "encoder_jump", "at_s": 0, "counts": 1.5}, ["faults", 0, "counts"],
     "valid integer"),
    ({"type": "load_cell_saturated", "at_s": 0, "channel": "both"}, ["faults", 0, "channel"],
     "'normal' or 'tangential'"),
    ({"type": "drive_fault", "at_s": 0, "drive": "spindle"}, ["faults", 0, "drive"],
     "'vertical' or 'disk'"),
    (5, ["faults", 0], "a fault must be an object with a 'type' field"),
])
def test_a_bad_fault_is_422_naming_its_field(client, fault, loc, needle):
    got_loc, msg = refusal(post(client, {"faults": [fault]}))
    assert got_loc == loc and needle in msg, msg
    assert live(client.get("/api/sim/faults").json()) == []  # nothing was added


@pytest.mark.parametrize("body,loc,needle", [
    ({"faults": [{"type": "io_timeout", "at_s": 0}], "now": True}, ["now"],
     "unknown field 'now'; allowed: faults, clear"),
    ({"faults": [{"type": "io_timeout", "at_s": 0}], "clear": "yes"}, ["clear"],
     "valid boolean"),
    ({"faults": []}, ["faults"], "at least 1 item"),
    ({"faults": [{"type": "io_timeout", "at_s": LATER}] * (MAX_FAULTS + 1)}, ["faults"],
     f"at most {MAX_FAULTS} items"),
    ({"faults": {"type": "io_timeout", "at_s": 0}}, ["faults"], "valid list"),
    ({"clear": True}, ["faults"], "required"),
    ([], [], "valid dictionary"),
])
def test_a_bad_body_is_422_naming_its_field(client, body, loc, needle):
    got_loc, msg = refusal(post(client, body))
    assert got_loc == loc and needle in msg, msg


class AnsweringControl:
    """A control process stand-in that answers each command at once with `answer(cmd)`
    (None: never)."""

    def __init__(self, console: Console, answer) -> None:
        self.console, self.answer, self.ids = console, answer, 0

    def next_request_id(self) -> int:
        self.ids += 1
        return self.ids

    def send(self, cmd) -> None:
        msg = self.answer(cmd)
        if msg is not None:
            self.console.dispatch.handle(msg)


@pytest.mark.parametrize("io,answer,status,needle", [
    ("sim", lambda c: Refused("SimFaults", RefusalCause.INVALID, "fault refused: at_s: no",
                              request_id=c.request_id), 422, "fault refused: at_s: no"),
    ("udp://127.0.0.1:1", lambda c: Refused("SimFaults", RefusalCause.INVALID, "a bridge",
                                            request_id=c.request_id), 409, "a bridge"),
    ("sim", lambda c: Refused("SimFaults", RefusalCause.FAILED, "SimFaults failed: full",
                              request_id=c.request_id), 409, "SimFaults failed: full"),
    ("sim", lambda c: None, 409, "did not answer in 0.05 s"),
])
def test_the_control_processs_refusals_are_422_or_409(store, monkeypatch, io, answer, status,
                                                      needle):
    monkeypatch.setattr("tribo.server.console.host.REPLY_TIMEOUT_S", 0.05)
    console = Console(store, RigConfig(), io=io)
    console.host.control = AnsweringControl(console, answer)
    with pytest.raises(HTTPException if status == 422 else ConflictError) as refused:
        _send(console, ({"type": "io_timeout", "at_s": 0.0},))
    if status == 422:
        assert refused.value.status_code == 422
        assert refused.value.detail == [{"loc": ["faults"], "msg": needle,
                                         "type": "value_error"}]
    else:
        assert needle in str(refused.value)
    # answered: the faults as the control process lists them
    console.host.control = AnsweringControl(console, lambda c: Reply(
        "SimFaults", c.request_id, {"t_s": 1.5, "faults": []}))
    assert _send(console, clear=True) == {"t_s": 1.5, "faults": []}


def test_a_body_that_is_not_json_is_refused(client):
    r = client.post("/api/sim/faults", content="x", headers={"content-type": "text/plain"})
    assert r.status_code == 415
    r = client.post("/api/sim/faults", content='{"faults": [{"type": "io_timeout", '
                    '"at_s": NaN}]}', headers={"content-type": "application/json"})
    assert refusal(r)[0] == ["faults", 0, "at_s"]
    r = client.post("/api/sim/faults", content='{"faults": [], "faults": []}',
                    headers={"content-type": "application/json"})
    assert "duplicate key" in refusal(r)[1]


def test_the_document_declares_the_routes(client):
    paths = client.get("/openapi.json").json()["paths"]
    ops = paths["/api/sim/faults"]
    assert set(ops) == {"get", "post", "delete"}
    assert all(op["tags"] == ["simulation"] for op in ops.values())
    post_op = ops["post"]
    assert post_op["requestBody"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/SimFaultsIn"}
    assert {"200", "409", "413", "415", "422"} <= set(post_op["responses"])
    assert "run time on the simulated rig's clock" in post_op["description"]
    assert "already past begins at the next period" in post_op["description"]
    assert "no run active, the faults added are the next run's" in post_op["description"]
    assert "those of the idle rig (the last run's" in post_op["description"]
    assert "409" in ops["get"]["responses"] and "409" in ops["delete"]["responses"]
    recover = paths["/api/sim/recover"]["post"]
    assert recover["tags"] == ["simulation"] and "409" in recover["responses"]
    assert "Admin, simulated console only" in recover["description"]


def test_a_console_on_a_bridge_refuses_with_409(tmp_path):
    plant = PlantProcess("--seed", "7")
    try:
        app = create_app(Store(f"sqlite:///{tmp_path / 'tribo.db'}"), load_rig(None),
                         "realtime", io=plant.url)
        with local_client(app) as c:
            for r in (c.post("/api/sim/faults", json={"faults": [
                          {"type": "io_timeout", "at_s": 0}]}),
                      c.get("/api/sim/faults"), c.delete("/api/sim/faults"),
                      c.post("/api/sim/recover")):
                assert r.status_code == 409, r.text
                assert "rig I/O is a bridge" in r.json()["detail"]
            # still strict first: a bad body is the caller's to fix, wherever it goes
            assert c.post("/api/sim/faults", json={"faults": []}).status_code == 422
            assert not c.get("/api/estop").json()["latched"]
    finally:
        plant.stop()


def wait_for(what: str, get, predicate):
    """`get()` polled until `predicate` holds of it (a state of the console)."""
    return waiting.wait_for(what, get, predicate, WAIT_S, interval_s=0.02)


def stuck_after_a_trip(client) -> dict:
    """A pressed run whose load cell sticks (no duration): load_cell_frozen trips it, the
    safe stop lifts by the carrier's position, and the idle cell still reads ~200 N."""
    run = client.post("/api/runs", json={"recipe": PRESSED, "seed": 3}).json()
    wait_for("the disk turns", lambda: client.get(f"/api/runs/{run['id']}").json(),
             lambda r: r["status"] == "running" and r["step_index"] == 1)
    r = post(client, {"faults": [{"type": "load_cell_stuck", "at_s": 0}]})
    assert r.status_code == 200, r.text
    ended = wait_for("the run ends", lambda: client.get(f"/api/runs/{run['id']}").json(),
                     lambda r: r["status"] in ("completed", "failed", "aborted"))
    assert ended["status"] == "failed" and "load_cell_frozen" in ended["reason"], ended
    return wait_for("the latch's verdict on the idle rig",
                    lambda: client.get("/api/estop").json(),
                    lambda e: e["latched"] and "not lifted" in (e["reset_refusal"] or ""))


def test_a_fault_without_a_duration_outlives_its_run_listed_until_cleared(client):
    latch = stuck_after_a_trip(client)
    # the stuck cell is what holds the reset refused: the list says so, and the reason
    assert latch["reason"] == "interlock trip (load_cell_frozen)" and not latch["resettable"]
    found = re.search(r"the specimen is not lifted: the load cell reads ([\d.]+) N",
                      latch["reset_refusal"])
    assert found and float(found.group(1)) > 100, latch  # the pressed force, held
    listed = client.get("/api/sim/faults").json()
    assert live(listed) == [{"type": "load_cell_stuck", "at_s": 0.0, "duration_s": None,
                             "channel": "both", "state": "active", "scope": "idle_rig"}]
    refused = client.post("/api/estop/reset")
    assert refused.status_code == 409 and refused.json()["detail"] == latch["reset_refusal"]
    # the clear action ends it: the cell reads the lifted specimen, the reset goes through
    cleared = client.delete("/api/sim/faults").json()
    assert [f["state"] for f in cleared["faults"]] == ["ended"]
    wait_for("the rig reads safe", lambda: client.get("/api/estop").json(),
             lambda e: e["resettable"] and e["reset_refusal"] is None)
    assert client.post("/api/estop/reset").status_code == 200


def test_the_recovery_clears_the_faults_restarts_the_idle_rig_and_resets(client):
    stuck_after_a_trip(client)
    post(client, {"faults": [{"type": "disk_jam", "at_s": LATER}]})  # the next run's
    r = client.post("/api/sim/recover")
    assert r.status_code == 200, r.text
    body = r.json()
    assert [(f["type"], f["scope"]) for f in body["faults_cleared"]] == [
        ("load_cell_stuck", "idle_rig"), ("disk_jam", "next_run")]
    assert body["latch"] == "interlock trip (load_cell_frozen)"
    assert body["latch_released"] is True and body["refusal"] is None
    assert body["estop"]["latched"] is False
    assert live(client.get("/api/sim/faults").json()) == []
    event = client.get("/api/events").json()["items"][0]
    assert event["kind"] == "sim_recover" and event["data"]["latch_released"] is True
    assert event["data"]["by"] == "local" and len(event["data"]["faults_cleared"]) == 2
    # nothing latched: the recovery still restarts the idle rig, and says so
    again = client.post("/api/sim/recover").json()
    assert again["faults_cleared"] == [] and again["latch"] is None
    assert again["latch_released"] is False
    # a run's rig is not replaced under it
    run = client.post("/api/runs", json={"recipe": PRESSED, "seed": 3}).json()
    wait_for("the run runs", lambda: client.get(f"/api/runs/{run['id']}").json(),
             lambda r: r["status"] == "running")
    busy = client.post("/api/sim/recover")
    assert busy.status_code == 409 and f"run {run['id']} is active" in busy.json()["detail"]
    client.post(f"/api/runs/{run['id']}/abort")
    wait_for("the run ends", lambda: client.get(f"/api/runs/{run['id']}").json(),
             lambda r: r["status"] == "aborted")
