"""Waiting for the console's states through its API, and the recipes the console tests
queue: every wait is for a state, polled, never a fixed sleep."""

from __future__ import annotations

from tests.waiting import wait_until
from tribo.controller.lifecycle import TERMINAL_STATUSES, RunStatus

BLIP = {"name": "blip", "steps": [{"type": "disk_speed", "rpm": 30, "duration_s": 0.02}]}
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 100, "duration_s": 86400}]}



def run_of(client, run_id: int) -> dict:
    return client.get(f"/api/runs/{run_id}").json()


def wait_ended(client, run_id: int) -> dict:
    def ended() -> dict | None:
        run = run_of(client, run_id)
        return run if run["status"] in {"completed", "failed", "aborted"} else None

    return wait_until(ended, 60, f"run {run_id} to end")


def reset_when_safe(client) -> dict:
    wait_until(lambda: client.get("/api/estop").json()["resettable"], 60, "a resettable latch")
    r = client.post("/api/estop/reset")
    assert r.status_code == 200, r.text
    return r.json()


def wait_idle(client) -> None:
    """The console as a test leaves it for the next: nothing latched, running or queued
    (a run's end is recorded a moment before the console goes idle)."""
    def idle() -> bool:
        rig = client.get("/api/rig").json()
        return (not rig["estop"]["latched"] and rig["active_run_id"] is None
                and rig["starting_run_id"] is None
                and client.get("/api/runs", params={"status": "queued"}).json()["total"] == 0)

    wait_until(idle, 60, "the console idle, unlatched, nothing queued")


def assert_records_agree(store, run_ids: list[int]) -> dict[str, int]:
    """Every run ended, and its record agrees with its events and its data (the records
    read in one page, the newest: `run_ids` are usually the console's last runs)."""
    seen: dict[str, int] = {}
    listed = {r["id"]: r for r in store.list_runs(limit=len(run_ids), newest_first=True)}
    for run_id in run_ids:
        run = listed.get(run_id) or store.get_run(run_id)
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
