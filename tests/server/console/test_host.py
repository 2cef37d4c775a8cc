"""The control host: a control process that exited is replaced, latched if the console
was, and the latch then holds in the new one until a reset it accepts."""

from __future__ import annotations

from tests.server.console.waits import BLIP, reset_when_safe, run_of
from tests.waiting import wait_until


def test_a_replaced_control_process_keeps_the_latch(client):
    console = client.app.state.console
    client.post("/api/estop")
    pid = console.host.control.pid
    console.host.control.pause_heartbeat()  # the child stops safe and exits: it is replaced
    wait_until(lambda: client.get("/api/health").json()["control_process_pid"] not in (pid, None)
             and client.get("/api/health").json()["control_process_alive"], 60, "a new process")
    assert client.get("/api/estop").json()["latched"] is True
    assert client.post("/api/runs", json={"recipe": BLIP}).status_code == 409
    state = reset_when_safe(client)  # the new process holds the latch too, until reset
    assert state["latched"] is False
    nxt = client.post("/api/runs", json={"recipe": BLIP}).json()
    wait_until(lambda: run_of(client, nxt["id"])["status"] == "completed", 60, "the next run")
