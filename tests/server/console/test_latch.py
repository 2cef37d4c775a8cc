"""The emergency-stop latch: one owner for a run's life whatever the moment of the stop.

An emergency stop at any moment never wedges the sequencer and never makes a record lie:
a run the control process started has its start, one it never started has no data, an
aborted run never becomes running or completed. The latch holds until a reset the control
process accepts; while it holds nothing is queued and nothing starts.
"""

from __future__ import annotations

import logging
import os
import random
import signal
import threading
import time

from tests.server.console.waits import (
    BLIP,
    LONG,
    assert_records_agree,
    reset_when_safe,
    run_of,
    wait_ended,
)
from tests.waiting import wait_until
from tribo.server.api.routes import checked_recipe


def _queue(console, recipe: dict, n: int) -> list[int]:
    """`n` runs of `recipe` queued as POST /api/runs queues them (validated on the active
    model, by the local mode's operator), without the HTTP round trips: the stops must find
    the queue in every state, not wait behind 80 requests."""
    active = console.rig_setup.active
    checked = checked_recipe(console, recipe)
    return [console.queue.add(checked, 0, None, active, by="local")["id"] for _ in range(n)]


def test_emergency_stops_at_random_moments_never_wedge_and_never_lie(client, caplog):
    """Issue 8, item 1: 50 rounds of "queue 80 short runs, E-STOP at a random moment within
    1 s, reset, queue one more"."""
    caplog.set_level(logging.WARNING, logger="tribo")
    console = client.app.state.console
    store = console.store
    rng = random.Random(8)
    totals: dict[str, int] = {}
    for _ in range(50):
        ids = _queue(console, BLIP, 80)
        time.sleep(rng.uniform(0.0, 1.0))  # the moment of the stop: any, on purpose
        stop = client.post("/api/estop")
        assert stop.status_code == 200 and stop.json()["latched"] is True
        assert set(stop.json()["cleared_runs"]) <= set(ids)
        refused = client.post("/api/runs", json={"recipe": BLIP})
        assert refused.status_code == 409 and "latched" in refused.json()["detail"]
        assert reset_when_safe(client)["latched"] is False
        last = client.post("/api/runs", json={"recipe": BLIP}).json()["id"]
        done = wait_ended(client, last)
        assert done["status"] == "completed", done
        for key, n in assert_records_agree(store, [*ids, last]).items():
            totals[key] = totals.get(key, 0) + n
        rig = client.get("/api/rig").json()
        assert rig["active_run_id"] is None and rig["starting_run_id"] is None
    print(f"50 rounds of 80 + 1 runs: {totals}")
    assert totals["ran, completed"] >= 50  # the last of each round, at least
    assert totals["cleared"] > 0
    troubles = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert not troubles, [r.getMessage() for r in troubles]
    assert "InvalidTransition" not in caplog.text


def test_the_latch_holds_until_a_reset_the_control_process_accepts(client):
    console = client.app.state.console
    assert client.post("/api/estop/reset").status_code == 409  # nothing latched
    run = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_until(lambda: run_of(client, run["id"])["status"] == "running", 60, "the run to start")
    # the control process is held still while the stop and the reset reach its pipe, so it
    # takes both in one go: the reset meets the safe stop just begun, whatever the speed
    os.kill(console.host.control.pid, signal.SIGSTOP)
    try:
        stop = client.post("/api/estop").json()
        early: dict = {}
        asker = threading.Thread(target=lambda: early.update(
            r=client.post("/api/estop/reset")))
        asker.start()
        wait_until(lambda: console.host.asking("ResetLatch"), 60, "the reset to be sent")
    finally:
        os.kill(console.host.control.pid, signal.SIGCONT)
    asker.join(30)
    assert stop["stopping_run_id"] == run["id"] and stop["cleared_runs"] == []
    assert early["r"].status_code == 409
    assert early["r"].json()["detail"] == ("not reset: the run's safe stop is still lifting "
                                           "the specimen and stopping the disk")
    state = client.get("/api/estop").json()
    assert state["latched"] and state["reason"] == "emergency stop"
    assert state["run_id"] == run["id"]
    ended = wait_until(lambda: run_of(client, run["id"])["status"] == "aborted"
                     and run_of(client, run["id"]), 60, "the run to end")
    assert ended["reason"] == "emergency stop" and ended["started_at"] is not None
    assert client.post("/api/runs", json={"recipe": BLIP}).status_code == 409
    rig = client.get("/api/rig").json()
    assert rig["estop"]["latched"] is True
    assert abs(rig["sample"]["normal_force_n"]) < 15 and abs(rig["sample"]["disk_speed_rpm"]) < 0.1
    reset_when_safe(client)
    assert client.get("/api/runs", params={"status": "queued"}).json()["total"] == 0
    events = client.get("/api/events").json()["items"]
    assert [e["kind"] for e in events[:2]] == ["estop_reset", "estop"]
    assert events[1]["run_id"] == run["id"]
    nxt = client.post("/api/runs", json={"recipe": BLIP}).json()
    wait_until(lambda: run_of(client, nxt["id"])["status"] == "completed", 60, "the next run")
    assert console.state.latched is None


def test_a_stop_that_missed_a_replaced_process_reaches_its_successor(client, monkeypatch):
    latch = client.app.state.console.latch
    sent: list[int] = []
    original = latch.stop_now

    def stop_now(by=None):
        sent.append(len(sent))
        return None if len(sent) == 1 else original(by)  # the first went to a dead process

    monkeypatch.setattr(latch, "stop_now", stop_now)
    stop = client.post("/api/estop")
    assert stop.status_code == 200 and len(sent) == 2  # sent again to the running one
    wait_until(lambda: client.get("/api/estop").json()["latched"], 60, "the latch")
    monkeypatch.undo()
    run = client.post("/api/runs", json={"recipe": BLIP})
    assert run.status_code == 409
    reset_when_safe(client)
