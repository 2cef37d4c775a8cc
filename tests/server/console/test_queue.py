"""The queue: cleared by an emergency stop in one statement, with the console held, so
that neither a reset nor the offer of a run slips in between the latch and the clearing."""

from __future__ import annotations

import sqlalchemy as sa

from tests.server.console.waits import BLIP, LONG, reset_when_safe, run_of
from tests.waiting import wait_until


def _aborted(client, **params) -> dict:
    return client.get("/api/runs", params={"status": "aborted", **params}).json()


def test_an_estop_with_thousands_queued_clears_them_in_one_statement(client):
    console = client.app.state.console
    rig = console.rig_setup.rig.model_dump(mode="json")
    before = _aborted(client, limit=1)["total"]  # the module's earlier tests' runs
    first = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_until(lambda: run_of(client, first["id"])["status"] == "running", 60, "the long run")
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
            wait_until(lambda: console.latch.queue_cleared, 60, "the queue's clearing")
    finally:
        sa.event.remove(console.store.engine, "before_cursor_execute", count)
    assert sorted(stop["cleared_runs"]) == (queued if stop["complete"] else [])
    assert len(statements) == 1  # one UPDATE for the 2000, not one per run
    wait_until(lambda: run_of(client, first["id"])["status"] == "aborted", 60, "the long run's end")
    page = _aborted(client, limit=500)
    assert page["total"] == before + 2001 and len(page["items"]) == 500  # with the long run
    assert [r["id"] for r in page["items"]] == queued[::-1][:500]  # newest first
    last = _aborted(client, limit=500, offset=2000)
    assert [r["id"] for r in last["items"]][:1] == [first["id"]]  # then the earlier ones
    assert len(last["items"]) == min(500, 1 + before)
    reset_when_safe(client)


def test_the_queue_is_cleared_while_the_console_is_held(client):
    """A reset, or the offer of a run, cannot slip in between the latch and the clearing:
    the emergency stop clears the queue with the console's lock held."""
    console = client.app.state.console
    original = console.store.clear_queue
    held: list[bool] = []

    def clear_queue(reason, keep=None, stopped_by=None):
        held.append(console.state.lock._is_owned())
        return original(reason, keep, stopped_by)

    console.store.clear_queue = clear_queue
    try:
        client.post("/api/estop")
    finally:
        console.store.clear_queue = original
    assert held == [True]
    reset_when_safe(client)
