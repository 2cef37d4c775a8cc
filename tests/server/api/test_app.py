"""The console's REST API end to end: the app in `fast` pace on the simulated rig."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from tests.localclient import local_client
from tests.waiting import wait_until
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.control.loop import CONTROL_CPU
from tribo.server.headless.run import write_run
from tribo.server.results.csv_writer import ROW_FORMAT
from tribo.server.storage import Store

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = json.loads((ROOT / "examples" / "stribeck-200N.json").read_text())
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 1.0},
                                    {"type": "lift_off"}]}
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 100, "duration_s": 86400}]}
"""A day of recipe: even at fast pace it outlasts any test (ended by abort or stop)."""


def wait_status(client, run_id, statuses, timeout_s=120.0):
    def run() -> dict:
        return client.get(f"/api/runs/{run_id}").json()

    return wait_until(lambda: (r := run())["status"] in statuses and r, timeout_s,
                      lambda: f"run {run_id} to be {sorted(statuses)} (still {run()['status']})")


def ran_for(client, run_id: int, seconds: float, timeout_s: float = 60.0) -> None:
    """Wait until run `run_id` has run `seconds` of simulated time (its newest sample)."""
    def reached() -> bool:
        sample = client.get("/api/rig").json()["sample"]
        return bool(sample and sample["run_id"] == run_id and sample["t_s"] >= seconds)

    wait_until(reached, timeout_s, f"run {run_id} to reach {seconds} s", interval_s=0.01)


def read_csv(text: str):
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], rows[1:]


def test_example_recipe_runs_and_matches_the_headless_cli(client, tmp_path):
    r = client.post("/api/runs", json={"recipe": EXAMPLE, "seed": 5})
    assert r.status_code == 201, r.text
    run = r.json()
    assert run["status"] == "queued"
    done = wait_status(client, run["id"], {"completed", "failed", "aborted"})
    assert done["status"] == "completed", done["reason"]
    header, rows = read_csv(client.get(f"/api/runs/{run['id']}/trace.csv").text)
    t = [float(row[0]) for row in rows]
    assert all(abs(b - a - 0.002) < 1e-9 for a, b in zip(t, t[1:], strict=False))  # no gap
    rig = load_rig(None)
    summary = write_run(validate_recipe(EXAMPLE, rig), rig, 5, tmp_path / "cli")
    assert len(rows) == summary["samples"]
    with open(tmp_path / "cli" / "trace.csv") as f:
        cli_header, cli_rows = read_csv(f.read())
    assert header == cli_header
    # the same samples: stored as float32, so equal within float32 precision (7 digits)
    # and printed to a column's decimals, where a float32 rounding can flip the last digit
    api, cli = np.array(rows, dtype=float), np.array(cli_rows, dtype=float)
    decimals = [int(f[2:-1]) if f.endswith("f") else 0 for f in ROW_FORMAT.strip().split(",")]
    last_digit = np.array([10.0**-d for d in decimals])
    both_nan = np.isnan(api) & np.isnan(cli)
    err = np.where(both_nan, 0.0, np.abs(api - cli))
    bad = err > 1.01 * last_digit + 1e-6 * np.abs(cli)
    assert not bad.any(), (np.argwhere(bad)[:5], api[bad][:5], cli[bad][:5])
    res = client.get(f"/api/runs/{run['id']}/results").json()
    cli_steps = [s["figures"] for s in summary["steps"]]
    assert [s["figures"] for s in res["figures"]] == json.loads(json.dumps(cli_steps))
    stribeck = client.get(f"/api/runs/{run['id']}/stribeck.csv")
    assert stribeck.status_code == 200
    assert stribeck.text.splitlines()[0] == (
        "sliding_speed_m_s,friction_coefficient,accelerating_mu,decelerating_mu")
    assert 40 < len(stribeck.text.splitlines()) <= 51  # at most a point per speed bin
    events = client.get(f"/api/runs/{run['id']}/events").json()
    assert any(e["kind"] == "touchdown" for e in events)
    part = client.get(f"/api/runs/{run['id']}/trace.csv",
                      params={"start_s": 1.0, "end_s": 2.0, "every": 10})
    assert len(read_csv(part.text)[1]) == 50


def test_two_queued_runs_execute_in_order(client):
    a = client.post("/api/runs", json={"recipe": SHORT, "seed": 1}).json()
    b = client.post("/api/runs", json={"recipe": SHORT, "seed": 2}).json()
    ra = wait_status(client, a["id"], {"completed"})
    rb = wait_status(client, b["id"], {"completed"})
    assert ra["ended_at"] <= rb["started_at"]


def _lifted_and_stopped(client):
    def safe() -> dict | None:
        rig = client.get("/api/rig").json()
        s = rig["sample"]
        if rig["active_run_id"] is None and s and abs(s["normal_force_n"]) < 2 and abs(
                s["disk_speed_rpm"]) < 0.1:
            return s
        return None

    return wait_until(safe, 30,
                      lambda: f"the rig in the safe state: {client.get('/api/rig').json()}")


def test_cancel_abort_and_emergency_stop(client):
    long = client.post("/api/runs", json={"recipe": LONG}).json()
    queued = client.post("/api/runs", json={"recipe": SHORT}).json()
    wait_status(client, long["id"], {"running"})
    cancelled = client.delete(f"/api/runs/{queued['id']}")
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "aborted"
    assert client.delete(f"/api/runs/{long['id']}").status_code == 409  # running
    ran_for(client, long["id"], 1.0)
    assert client.post(f"/api/runs/{long['id']}/abort").status_code == 200
    ended = wait_status(client, long["id"], {"aborted"})
    assert ended["status"] == "aborted"
    _lifted_and_stopped(client)
    trace = client.get(f"/api/runs/{long['id']}/trace.csv").text
    assert len(trace.splitlines()) > 100  # the data so far is kept
    # emergency stop: the active run aborts, the queue is cleared, the latch holds
    first = client.post("/api/runs", json={"recipe": LONG}).json()
    second = client.post("/api/runs", json={"recipe": SHORT}).json()
    wait_status(client, first["id"], {"running"})
    r = client.post("/api/estop")
    # the answer lists the cleared runs unless the console's bookkeeping took longer than
    # the answer waits for it (complete: false); the run's record below says it either way
    assert r.status_code == 200 and r.json()["cleared_runs"] == (
        [second["id"]] if r.json()["complete"] else [])
    assert r.json()["stopping_run_id"] == first["id"] and r.json()["latched"] is True
    assert wait_status(client, first["id"], {"aborted"})["reason"] == "emergency stop"
    cleared = client.get(f"/api/runs/{second['id']}").json()
    assert (cleared["status"], cleared["started_at"]) == ("aborted", None)
    assert cleared["reason"] == "queue cleared by the emergency stop by local"
    _lifted_and_stopped(client)
    refused = client.post("/api/runs", json={"recipe": SHORT})
    assert refused.status_code == 409 and "latched" in refused.json()["detail"]
    assert reset_when_safe(client)["latched"] is False
    nxt = client.post("/api/runs", json={"recipe": SHORT}).json()
    assert wait_status(client, nxt["id"], {"completed"})["status"] == "completed"


def reset_when_safe(client, timeout_s: float = 30.0) -> dict:
    """POST /api/estop/reset once the control process reports the rig safe."""
    wait_until(lambda: client.get("/api/estop").json()["resettable"], timeout_s,
               lambda: f"the rig resettable: {client.get('/api/estop').json()}", interval_s=0.02)
    r = client.post("/api/estop/reset")
    assert r.status_code == 200, r.text
    return r.json()


def wait_restarted(client, old_pid: int, timeout_s: float = 60.0) -> dict:
    def restarted() -> dict | None:
        health = client.get("/api/health").json()
        if (health["control_process_alive"] and health["control_process_pid"] != old_pid
                and health["control_process_restarts"] >= 1):
            return health
        return None

    return wait_until(restarted, timeout_s, lambda: "the control process restarted: "
                      f"{client.get('/api/health').json()}")


def test_a_killed_control_process_is_replaced_its_run_failed_and_the_queue_cleared(client):
    health = client.get("/api/health").json()
    assert health["control_process_restarts"] == 0 and health["control_process_last_exit"] is None
    long = client.post("/api/runs", json={"recipe": LONG}).json()
    queued = client.post("/api/runs", json={"recipe": SHORT}).json()
    wait_status(client, long["id"], {"running"})
    ran_for(client, long["id"], 1.0)
    os.kill(health["control_process_pid"], signal.SIGKILL)
    after = wait_restarted(client, health["control_process_pid"])
    assert after["control_process_restarts"] == 1
    assert after["control_process_last_exit"]["reason"] == "killed by signal 9"
    failed = client.get(f"/api/runs/{long['id']}").json()
    assert failed["status"] == "failed" and failed["ended_at"] is not None
    assert failed["reason"] == "the control process exited during the run (killed by signal 9)"
    trace = client.get(f"/api/runs/{long['id']}/trace.csv").text.splitlines()
    rows, _, _ = client.app.state.console.host.ring.read_since(0)  # all the ring still holds
    mine = rows[rows[:, 1] == long["id"]]
    written = round(mine[-1, 2] / 0.002) + 1  # the run's last row in the ring: its t_s
    assert written > 100 and len(trace) - 1 == written  # every row up to the kill is kept
    assert failed["samples_lost"] == 0
    cleared = client.get(f"/api/runs/{queued['id']}").json()
    assert cleared["status"] == "aborted" and "control process exited" in cleared["reason"]
    # the new control process runs the next recipe from the idle, safe rig
    nxt = client.post("/api/runs", json={"recipe": SHORT}).json()
    assert wait_status(client, nxt["id"], {"completed"})["status"] == "completed"
    assert client.get("/api/health").json()["control_process_restarts"] == 1


def loop_cpu(client, pid: int, timeout_s: float = 30.0):
    """The CPU the control process `pid` pinned itself to, from its timing report."""
    def reported() -> tuple[int] | None:  # a tuple: CPU 0 is a report too
        health = client.get("/api/health").json()
        timing = client.get("/api/rig").json()["loop_timing"]
        if "cpu" in timing and health["control_process_pid"] == pid:
            return (timing["cpu"],)
        return None

    return wait_until(reported, timeout_s, "a timing report from the control process",
                      interval_s=0.1)[0]


def test_a_restarted_control_process_keeps_its_cpu(paced_client):
    """Paced, the loop pins itself to CONTROL_CPU; the server's threads have left that
    CPU, and a child spawned from one of them must still be able to claim it."""
    client = paced_client
    pid = client.get("/api/health").json()["control_process_pid"]
    before = loop_cpu(client, pid)
    os.kill(pid, signal.SIGKILL)
    after = wait_restarted(client, pid)
    assert loop_cpu(client, after["control_process_pid"]) == before
    if (os.cpu_count() or 1) > 1 and CONTROL_CPU in os.sched_getaffinity(0):
        assert before == CONTROL_CPU


def test_a_control_process_that_lost_the_heartbeat_is_replaced(client):
    console = client.app.state.console
    old_pid = console.host.control.pid
    long = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_status(client, long["id"], {"running"})
    console.host.control.pause_heartbeat()  # as if the server had stalled: the child stops safe
    after = wait_restarted(client, old_pid)
    assert "heartbeat" in after["control_process_last_exit"]["reason"]
    ended = client.get(f"/api/runs/{long['id']}").json()
    # ended by the child itself, before it exited (not the console's "exited during")
    assert (ended["status"], ended["reason"]) == ("failed", "server heartbeat lost")
    _lifted_and_stopped(client)
    nxt = client.post("/api/runs", json={"recipe": SHORT}).json()
    assert wait_status(client, nxt["id"], {"completed"})["status"] == "completed"


@pytest.mark.parametrize("recipe,field", [
    ({"name": "n", "steps": [{"type": "touchdown", "force_n": -5}]}, "force_n"),
    ({"name": "n", "steps": [{"type": "touchdown", "force_n": 5000}]}, "force_n"),
    ({"name": "n", "steps": [{"type": "touchdown", "force_n": 100, "bogus": 1}]}, "steps"),
    ({"name": "n", "steps": [{"type": "touchdown", "force_n": 100},
                             {"type": "disk_speed", "rpm": 99999, "duration_s": 1}]}, "rpm"),
])
def test_bad_recipes_get_422_naming_the_field_and_store_nothing(client, recipe, field):
    """Items 3-5 of issue 8 have their own tests (test_validation.py); these are the first
    wave's."""
    before = (client.get("/api/runs").json(), client.get("/api/recipes").json())
    for url, body in (("/api/runs", {"recipe": recipe}), ("/api/recipes", recipe),
                      ("/api/recipes/validate", recipe)):
        r = client.post(url, json=body)
        assert r.status_code == 422, (url, r.text)
        assert any(field in ".".join(map(str, e["loc"])) for e in r.json()["detail"]), r.text
    assert (client.get("/api/runs").json(), client.get("/api/recipes").json()) == before


def test_nan_in_a_recipe_is_422(client):
    body = '{"recipe": {"name": "n", "steps": [{"type": "touchdown", "force_n": NaN}]}}'
    r = client.post("/api/runs", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422


def test_recipes_crud_and_validate(client):
    r = client.post("/api/recipes", json=SHORT)
    assert r.status_code == 201
    rid = r.json()["id"]
    assert client.post("/api/recipes", json=SHORT).status_code == 409  # duplicate name
    v = client.post("/api/recipes/validate", json=EXAMPLE).json()
    assert 60 < v["estimated_duration_s"] < 80
    renamed = dict(SHORT, name="short-2")
    assert client.put(f"/api/recipes/{rid}", json=renamed).json()["name"] == "short-2"
    run = client.post("/api/runs", json={"recipe_id": rid}).json()
    assert run["recipe_name"] == "short-2"
    assert client.delete(f"/api/recipes/{rid}").status_code == 204
    assert client.get(f"/api/recipes/{rid}").status_code == 404
    assert client.get(f"/api/runs/{run['id']}").json()["recipe_snapshot"]["name"] == "short-2"
    assert client.get("/api/runs/99999").status_code == 404


def test_rig_config_422_and_409_while_running(client):
    r = client.put("/api/rig/config", json={"vertical": {"inertia_kgm2": -1}})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["vertical", "inertia_kgm2"]
    assert r.json()["detail"][0]["msg"] == "must be at least 1e-07 kg m^2, got -1"
    ok = client.put("/api/rig/config", json={"suspension": {"fitted": True}})
    assert ok.status_code == 200
    assert client.get("/api/tuning").json()["omega0_rad_s"] == pytest.approx(3.541, abs=1e-3)
    run = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_status(client, run["id"], {"running"})
    r = client.put("/api/rig/config", json={})
    assert r.status_code == 409
    client.post("/api/estop")
    wait_status(client, run["id"], {"aborted"})


def test_openapi_lists_the_endpoints(client):
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/api/health", "/api/rig", "/api/tuning", "/api/rig/config", "/api/recipes",
              "/api/recipes/validate", "/api/runs", "/api/runs/{run_id}/abort", "/api/estop",
              "/api/runs/{run_id}/trace.csv", "/api/runs/{run_id}/results",
              "/api/runs/{run_id}/stribeck.csv", "/api/runs/{run_id}/events",
              "/api/estop/reset", "/api/trace/columns", "/api/schema/recipe", "/api/events"):
        assert p in paths
    for p in ("/api/runs/{run_id}/trace.csv", "/api/runs/{run_id}/stribeck.csv"):
        assert list(paths[p]["get"]["responses"]["200"]["content"]) == ["text/csv"]
    body = paths["/api/runs"]["post"]["requestBody"]["content"]["application/json"]
    assert body["schema"] == {"$ref": "#/components/schemas/RunCreate"}


def test_a_run_the_control_process_refuses_fails_and_the_queue_goes_on(client):
    """The control process validates again: a run it refuses fails with its reason (it is
    not sent again and again), and the next queued run starts."""
    console = client.app.state.console
    # valid on its own, but its feedforward needs a stored disk profile, which this new
    # database has none of: queued behind the API's back (as if the profile went away)
    needs_profile = {"name": "ff", "controller": {"feedforward": True},
                     "steps": [{"type": "touchdown", "force_n": 100},
                               {"type": "disk_speed", "rpm": 33, "duration_s": 1.0}]}
    refused = console.store.create_run(needs_profile, console.rig_setup.rig.model_dump(mode="json"),
                                       seed=0)
    nxt = client.post("/api/runs", json={"recipe": SHORT}).json()
    failed = wait_status(client, refused["id"], {"failed", "running", "completed"})
    assert failed["status"] == "failed" and failed["started_at"] is None
    assert f"run {refused['id']} refused" in failed["reason"]
    assert "feedforward needs a disk profile" in failed["reason"]
    assert failed["queue_position"] is None and failed["ended_at"] is not None
    assert wait_status(client, nxt["id"], {"completed"})["status"] == "completed"


@pytest.fixture
def paced_client(db_url):
    """5x real time: 2500 samples/s, which a live client must receive without a gap."""
    app = create_app(Store(db_url), load_rig(None), 5.0)
    with local_client(app) as c:
        yield c


def test_live_stream_sends_every_sample_and_status(paced_client):
    client = paced_client
    with client.websocket_connect("/ws/live") as ws:
        hello = ws.receive_json()
        assert hello["columns"][:3] == ["run_id", "t_s", "step"]
        run = client.post("/api/runs", json={"recipe": SHORT}).json()
        mine: list[list] = []
        statuses = []
        frames = 0
        dated = 0
        seen_active = False
        while not (seen_active and statuses[-1]["active_run_id"] is None):
            msg = ws.receive_json()
            if msg["type"] == "status":
                statuses.append(msg)
                seen_active = seen_active or msg["active_run_id"] == run["id"]
            elif msg["type"] == "samples":
                frames += 1
                assert msg["skipped"] == 0
                # dated by the ring's wall time of its newest write: in the past, and recent
                # (null only before the ring's first write)
                if msg["newest_wall_s"] is not None:
                    dated += 1
                    assert 0 <= time.time() - msg["newest_wall_s"] < 5.0
                mine += [r for r in msg["rows"] if r[0] == run["id"]]
    done = wait_status(client, run["id"], {"completed"})
    assert any(s["active_run_id"] == run["id"] for s in statuses), statuses
    assert {s["step_type"] for s in statuses} >= {"touchdown", "disk_speed"}
    t = [r[1] for r in mine]
    assert all(abs(b - a - 0.002) < 1e-9 for a, b in zip(t, t[1:], strict=False))
    stored = client.get(f"/api/runs/{done['id']}/trace.csv").text.splitlines()
    assert len(mine) == len(stored) - 1  # every sample of the run reached the client
    assert frames >= 2 and dated >= frames - 1


def test_a_new_live_client_gets_the_last_10_s_first_then_the_live_frames(paced_client):
    client = paced_client
    console = client.app.state.console
    wait_until(lambda: console.host.ring.count >= 6000, 30, "12 s of samples in the ring (2 ms)")
    with client.websocket_connect("/ws/live") as ws:
        hello = ws.receive_json()
        assert hello["backlog_s"] == 10.0 and hello["wall_period_s"] == pytest.approx(0.0004)
        backlog: list[dict] = []
        while True:
            msg = ws.receive_json()
            if msg["type"] != "samples":
                continue
            if not msg["backlog"]:
                live = msg
                break
            backlog.append(msg)
    rows = [r for f in backlog for r in f["rows"]]
    assert 5000 <= len(rows) < 5000 + 1000  # 10 s at 2 ms, plus what came while reading
    assert all(len(f["rows"]) <= 1000 and f["skipped"] == 0 for f in backlog)
    seqs = [(f["first_seq"], f["newest_seq"]) for f in backlog]
    assert all(b[0] == a[1] + 1 for a, b in zip(seqs, seqs[1:], strict=False))  # no gap
    assert live["first_seq"] == seqs[-1][1] + 1 and live["skipped"] == 0
    t = [r[1] for r in rows]  # idle rig: t_s runs on
    assert all(abs(b - a - 0.002) < 1e-9 for a, b in zip(t, t[1:], strict=False))
    # each frame dated by its own newest row: 0.4 ms of wall time per row at pace 5
    walls = [f["newest_wall_s"] for f in backlog]
    for (a, b), f in zip(zip(walls, walls[1:], strict=False), backlog[1:], strict=False):
        assert b - a == pytest.approx(len(f["rows"]) * 0.0004, abs=1e-6)  # 1.7e9 s: 2e-7
    # dated on the wall clock (epoch seconds, not a monotonic clock's), before now and before
    # the first live frame's; how long ago depends on the machine's load, not a bound here
    assert walls[-1] <= live["newest_wall_s"] <= time.time() < walls[-1] + 3600


@pytest.mark.parametrize("body,loc", [
    ('{"vertical": {"inertia_kgm2": NaN}}', ["vertical", "inertia_kgm2"]),
    ('{"vertical": {"inertia_kgm2": -2e-4}}', ["vertical", "inertia_kgm2"]),
    ('{"suspension": {"damping_ratio": 1.5}}', ["suspension", "damping_ratio"]),
    ('{"disk": {"track_radius_m": 0.1, "radius": 3}}', ["disk", "radius"]),
    ('{"load_cell": {"noise_n": 1e9}}', ["load_cell", "noise_n"]),
])
def test_bad_rig_configs_get_422_naming_the_field_and_change_nothing(client, body, loc):
    before = client.get("/api/rig").json()["rig"]
    r = client.put("/api/rig/config", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == loc
    assert client.get("/api/rig").json()["rig"] == before
