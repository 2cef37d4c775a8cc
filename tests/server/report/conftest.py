"""Fixtures of the report's tests: one console (SQLite, fast pace) per module with one
ended run of a short wear test carrying a full test section, and one run refused before
it started."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from tests.localclient import ORIGIN, local_client
from tests.waiting import wait_until
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.storage import Store

TEST = {"specimen": {"material": "AISI 52100 steel", "id": "P-17"},
        "counterface": {"material": "grey cast iron <GG25> & co", "id": "D-3"},
        "lubricant": "dry", "ambient": {"temperature_c": 22.5, "humidity_pct": 45.0},
        "operator": "Ana Kovač", "notes": "first series\nsecond line", "tags": ["wear", "g99"]}
"""Every field of the test section; a material with markup characters (escaped, never
markup) and a name beyond ASCII."""
WEAR = {"name": "wear-short", "steps": [
    {"type": "touchdown", "force_n": 100},
    {"type": "wear_test", "force_n": 120, "rpm": 60, "distance_m": 1.5},
    {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
     "periods": 2, "stribeck": True},
    {"type": "lift_off"}]}
ENDED = {"completed", "failed", "aborted", "interrupted"}


def wait_ended(client, run_id: int, timeout_s: float = 300.0) -> dict:
    def run() -> dict:
        return client.get(f"/api/runs/{run_id}").json()

    return wait_until(lambda: (r := run())["status"] in ENDED and r, timeout_s,
                      lambda: f"run {run_id} to end (still {run()['status']})")


@dataclass
class Lab:
    client: object
    store: Store
    run: dict
    """The wear test, ended (completed)."""
    failed: dict
    """A run that failed before it started (its recipe refused by the control process)."""
    queued: dict
    """A run still queued."""


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    store = Store(f"sqlite:///{tmp_path_factory.mktemp('report') / 'tribo.db'}")
    app = create_app(store, load_rig(None), "fast")
    with local_client(app) as client:
        r = client.post("/api/runs", json={"recipe": WEAR, "test": TEST, "seed": 3},
                        headers=ORIGIN)
        assert r.status_code == 201, r.text
        run = wait_ended(client, r.json()["id"])
        assert run["status"] == "completed", run["reason"]
        # a run that never started, queued for another rig (this console never takes
        # it), then failed with a long reason; and one left queued
        other = Store(store.engine.url, rig_name="other-rig")
        failed = other.create_run(run["recipe_snapshot"], run["rig_snapshot"], seed=0)
        other.set_status(failed["id"], "failed", reason="the control process refused the "
                         "run: " + "a very long explanation of why " * 12)
        queued = other.create_run(run["recipe_snapshot"], run["rig_snapshot"], seed=0)
        yield Lab(client, store, run, other.get_run(failed["id"]), queued)
        other.close()
    store.close()
