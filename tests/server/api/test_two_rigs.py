"""Two consoles, one per rig ("rig-a", "rig-b"), on one PostgreSQL database: each runs its
own queue to completion, lists its own runs (another rig's by name, every rig's with `*`),
reads any rig's run by id, and changes none of the other's."""

from __future__ import annotations

import pytest

from tests.localclient import local_client
from tests.pg import POSTGRESQL_ONLY
from tests.server.api.test_app import LONG, SHORT, wait_status
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.storage import Store

pytestmark = POSTGRESQL_ONLY
RIGS = ("rig-a", "rig-b")
ENDED = {"completed", "failed", "aborted", "interrupted"}


@pytest.fixture
def consoles(db_url):
    """The two consoles (fast pace, the reference rig), started, as {rig name: client}."""
    stores = [Store(db_url, rig_name=name) for name in RIGS]
    apps = [create_app(store, load_rig(None), "fast") for store in stores]
    with local_client(apps[0]) as a, local_client(apps[1]) as b:
        yield dict(zip(RIGS, (a, b), strict=True))
    for store in stores:
        store.close()


def _queue(client, seed: int, recipe=SHORT) -> dict:
    r = client.post("/api/runs", json={"recipe": recipe, "seed": seed})
    assert r.status_code == 201, r.text
    return r.json()


def test_each_console_runs_its_own_queue_to_completion(consoles):
    a, b = consoles["rig-a"], consoles["rig-b"]
    queued = {"rig-a": [_queue(a, s) for s in (1, 2, 3)],
              "rig-b": [_queue(b, s) for s in (4, 5)]}
    for rig, runs in queued.items():
        assert {r["rig_name"] for r in runs} == {rig}
        assert runs[0]["queue_position"] == 1  # each queue starts at the front
        assert runs[0]["queued_by"] is not None and runs[0]["stopped_by"] is None

    for rig, runs in queued.items():
        client = consoles[rig]
        for run in runs:
            done = wait_status(client, run["id"], ENDED)
            assert done["status"] == "completed", done["reason"]
            assert done["rig_name"] == rig
            assert done["samples_lost"] == 0
            rows = client.get(f"/api/runs/{run['id']}/trace.csv").text.count("\n") - 1
            assert rows == done["summary"]["samples"] > 0
        # in queue order on its rig
        ended = [wait_status(client, r["id"], ENDED) for r in runs]
        assert all(x["ended_at"] <= y["started_at"]
                   for x, y in zip(ended, ended[1:], strict=False))

    ids = {rig: [r["id"] for r in runs] for rig, runs in queued.items()}
    for rig, client in consoles.items():
        other = "rig-b" if rig == "rig-a" else "rig-a"
        own = client.get("/api/runs").json()
        assert own["total"] == len(ids[rig])
        assert [r["id"] for r in own["items"]] == ids[rig][::-1]  # newest first
        theirs = client.get("/api/runs", params={"rig_name": other}).json()
        assert [r["id"] for r in theirs["items"]] == ids[other][::-1]
        every = client.get("/api/runs", params={"rig_name": "*", "limit": 500}).json()
        assert every["total"] == 5
        assert sorted(r["id"] for r in every["items"]) == sorted(ids["rig-a"] + ids["rig-b"])
        assert client.get("/api/runs", params={"rig_name": "rig-c"}).json()["total"] == 0
        # any rig's run by id
        run = client.get(f"/api/runs/{ids[other][0]}").json()
        assert run["rig_name"] == other and run["status"] == "completed"
    assert a.get("/api/runs", params={"rig_name": "no/such rig"}).status_code == 422
    assert a.get("/api/runs", params={"rig_name": "x" * 65}).status_code == 422


def test_a_console_changes_none_of_the_other_rigs_runs(consoles):
    a, b = consoles["rig-a"], consoles["rig-b"]
    long = _queue(b, 1, LONG)
    waiting = _queue(b, 2)  # behind the long run in rig-b's queue
    wait_status(b, long["id"], {"running"})
    # rig-a's console neither cancels rig-b's queued run nor aborts its running one
    assert a.delete(f"/api/runs/{waiting['id']}").status_code == 409
    assert a.post(f"/api/runs/{long['id']}/abort").status_code == 409
    assert b.get(f"/api/runs/{waiting['id']}").json()["status"] == "queued"
    # rig-a's emergency stop clears rig-a's queue only
    assert a.post("/api/estop").json()["cleared_runs"] == []
    assert b.get(f"/api/runs/{waiting['id']}").json()["status"] == "queued"
    assert b.get(f"/api/runs/{long['id']}").json()["status"] == "running"
    # rig-b's own console does
    assert b.delete(f"/api/runs/{waiting['id']}").json()["status"] == "aborted"
    assert b.post(f"/api/runs/{long['id']}/abort").status_code == 200
    assert wait_status(b, long["id"], ENDED)["status"] == "aborted"
