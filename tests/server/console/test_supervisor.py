"""The console's supervisor: one owner for a run's life.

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

import sqlalchemy as sa

from tribo.controller.lifecycle import TERMINAL_STATUSES, RunStatus

BLIP = {"name": "blip", "steps": [{"type": "disk_speed", "rpm": 30, "duration_s": 0.02}]}
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 100, "duration_s": 86400}]}


def wait_for(predicate, what: str, timeout_s: float = 60.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def run_of(client, run_id: int) -> dict:
    return client.get(f"/api/runs/{run_id}").json()


def wait_ended(client, run_id: int) -> dict:
    def ended() -> dict | None:
        run = run_of(client, run_id)
        return run if run["status"] in {"completed", "failed", "aborted"} else None

    return wait_for(ended, f"run {run_id} to end")


def reset_when_safe(client) -> dict:
    wait_for(lambda: client.get("/api/estop").json()["resettable"], "a resettable latch")
    r = client.post("/api/estop/reset")
    assert r.status_code == 200, r.text
    return r.json()


def assert_records_agree(store, run_ids: list[int]) -> dict[str, int]:
    """Every run ended, and its record agrees with its events and its data."""
    seen: dict[str, int] = {}
    for run_id in run_ids:
        run = store.get_run(run_id)
        status = RunStatus(run["status"])
        assert status in TERMINAL_STATUSES, run
        kinds = [e["kind"] for e in store.list_events(run_id)]
        rows = store.trace_row_count(run_id)
        if "run_started" in kinds:  # the control process ran it
            assert run["started_at"] is not None, run
            assert kinds[-1] == "run_ended", (run, kinds)
            assert run["summary"]["status"] == status, run
            assert rows == run["summary"]["samples"] and run["samples_lost"] == 0, run
            assert status in (RunStatus.COMPLETED, RunStatus.ABORTED), run
            if status is RunStatus.ABORTED:
                assert run["reason"] == "emergency stop", run
            key = f"ran, {status}"
        else:  # it never reached the loop: no start, no data, cleared by the E-STOP
            assert (status, run["started_at"], rows) == (RunStatus.ABORTED, None, 0), run
            assert run["reason"] in ("queue cleared by the emergency stop by local",
                                     "not started: the emergency stop is latched"), run
            key = "cleared"
        seen[key] = seen.get(key, 0) + 1
    return seen


def test_emergency_stops_at_random_moments_never_wedge_and_never_lie(client, caplog):
    """Issue 8, item 1: 50 rounds of "queue 80 short runs, E-STOP at a random moment within
    1 s, reset, queue one more"."""
    caplog.set_level(logging.WARNING, logger="tribo")
    store = client.app.state.console.store
    rng = random.Random(8)
    totals: dict[str, int] = {}
    for _ in range(50):
        ids = [client.post("/api/runs", json={"recipe": BLIP}).json()["id"] for _ in range(80)]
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
    wait_for(lambda: run_of(client, run["id"])["status"] == "running", "the run to start")
    # the control process is held still while the stop and the reset reach its pipe, so it
    # takes both in one go: the reset meets the safe stop just begun, whatever the speed
    os.kill(console.control.pid, signal.SIGSTOP)
    try:
        stop = client.post("/api/estop").json()
        early: dict = {}
        asker = threading.Thread(target=lambda: early.update(
            r=client.post("/api/estop/reset")))
        asker.start()
        wait_for(lambda: console._requests, "the reset to be sent")
    finally:
        os.kill(console.control.pid, signal.SIGCONT)
    asker.join(30)
    assert stop["stopping_run_id"] == run["id"] and stop["cleared_runs"] == []
    assert early["r"].status_code == 409
    assert early["r"].json()["detail"] == ("not reset: the run's safe stop is still lifting "
                                           "the specimen and stopping the disk")
    state = client.get("/api/estop").json()
    assert state["latched"] and state["reason"] == "emergency stop"
    assert state["run_id"] == run["id"]
    ended = wait_for(lambda: run_of(client, run["id"])["status"] == "aborted"
                     and run_of(client, run["id"]), "the run to end")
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
    wait_for(lambda: run_of(client, nxt["id"])["status"] == "completed", "the next run")
    assert console.latch is None


def test_a_replaced_control_process_keeps_the_latch(client):
    console = client.app.state.console
    client.post("/api/estop")
    pid = console.control.pid
    console.control.pause_heartbeat()  # the child stops safe and exits: it is replaced
    wait_for(lambda: client.get("/api/health").json()["control_process_pid"] not in (pid, None)
             and client.get("/api/health").json()["control_process_alive"], "a new process")
    assert client.get("/api/estop").json()["latched"] is True
    assert client.post("/api/runs", json={"recipe": BLIP}).status_code == 409
    state = reset_when_safe(client)  # the new process holds the latch too, until reset
    assert state["latched"] is False
    nxt = client.post("/api/runs", json={"recipe": BLIP}).json()
    wait_for(lambda: run_of(client, nxt["id"])["status"] == "completed", "the next run")


def test_an_estop_with_thousands_queued_clears_them_in_one_statement(client):
    console = client.app.state.console
    rig = console.rig.model_dump(mode="json")
    first = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_for(lambda: run_of(client, first["id"])["status"] == "running", "the long run")
    queued = [console.store.create_run(BLIP, rig, seed=0)["id"] for _ in range(2000)]
    statements: list[str] = []

    def count(conn, cursor, statement, parameters, *args):
        if (statement.lstrip().upper().startswith("UPDATE RUNS")
                and "queue cleared by the emergency stop" in str(parameters)):
            statements.append(statement)

    sa.event.listen(console.store.engine, "before_cursor_execute", count)
    try:
        stop = client.post("/api/estop").json()
        if not stop["complete"]:  # the answer did not wait for the clearing: it follows
            wait_for(lambda: console._cleared_latch is console.latch, "the queue's clearing")
    finally:
        sa.event.remove(console.store.engine, "before_cursor_execute", count)
    assert sorted(stop["cleared_runs"]) == (queued if stop["complete"] else [])
    assert len(statements) == 1  # one UPDATE for the 2000, not one per run
    wait_for(lambda: run_of(client, first["id"])["status"] == "aborted", "the long run's end")
    page = client.get("/api/runs", params={"status": "aborted", "limit": 500}).json()
    assert page["total"] == 2001 and len(page["items"]) == 500  # with the long run
    assert [r["id"] for r in page["items"]] == queued[::-1][:500]  # newest first
    last = client.get("/api/runs", params={"status": "aborted", "limit": 500,
                                           "offset": 2000}).json()
    assert [r["id"] for r in last["items"]] == [first["id"]]


def test_the_queue_is_cleared_while_the_console_is_held(client):
    """A reset, or the offer of a run, cannot slip in between the latch and the clearing:
    the emergency stop clears the queue with the console's lock held."""
    console = client.app.state.console
    original = console.store.clear_queue
    held: list[bool] = []

    def clear_queue(reason, keep=None, stopped_by=None):
        held.append(console._lock._is_owned())
        return original(reason, keep, stopped_by)

    console.store.clear_queue = clear_queue
    try:
        client.post("/api/estop")
    finally:
        console.store.clear_queue = original
    assert held == [True]
    reset_when_safe(client)


def test_a_stop_that_missed_a_replaced_process_reaches_its_successor(client, monkeypatch):
    console = client.app.state.console
    sent: list[int] = []
    original = console.stop_now

    def stop_now(by=None):
        sent.append(len(sent))
        return None if len(sent) == 1 else original(by)  # the first went to a dead process

    monkeypatch.setattr(console, "stop_now", stop_now)
    stop = client.post("/api/estop")
    assert stop.status_code == 200 and len(sent) == 2  # sent again to the running one
    wait_for(lambda: console.control_state is not None and client.get("/api/estop").json()[
        "latched"], "the latch")
    monkeypatch.undo()
    run = client.post("/api/runs", json={"recipe": BLIP})
    assert run.status_code == 409
    reset_when_safe(client)


def test_a_store_that_fails_once_wedges_nothing(client, monkeypatch):
    """A drain or a results write that raises once: the run still ends in its record, the
    console goes idle and the next run starts."""
    console = client.app.state.console
    failures = {"drain": 1, "results": 1}

    def failing(name, method):
        def wrapped(*args, **kwargs):
            if failures[name]:
                failures[name] -= 1
                raise RuntimeError(f"injected {name} failure")
            return method(*args, **kwargs)
        return wrapped

    monkeypatch.setattr(console.recorder, "drain", failing("drain", console.recorder.drain))
    monkeypatch.setattr(console.store, "set_results",
                        failing("results", console.store.set_results))
    first = client.post("/api/runs", json={"recipe": BLIP}).json()
    done = wait_ended(client, first["id"])
    assert done["status"] == "completed" and failures == {"drain": 0, "results": 0}
    assert done["samples_lost"] == 0  # the failed drain lost no row: stored at the next one
    nxt = client.post("/api/runs", json={"recipe": BLIP}).json()
    assert wait_ended(client, nxt["id"])["status"] == "completed"
