"""Refused at the door: every body strict, every id in range, every stored record listable.

Issue 8's items 3 (rigs the loop cannot run), 4 (5xx and lists broken by one record), 5
(input that should be refused) and 9 (a reversed trace window, the live sample's types):
each case here answered 200 or 500 before.
"""

from __future__ import annotations

import json

import pytest

from tests.localclient import local_client
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.storage import Store

SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 0.2},
                                    {"type": "lift_off"}]}
BIG_ID = 9223372036854775808  # 2**63: one past a 64-bit id
ID_ROUTES = [("GET", "/api/runs/{}"), ("DELETE", "/api/runs/{}"),
             ("POST", "/api/runs/{}/abort"), ("GET", "/api/runs/{}/trace.csv"),
             ("GET", "/api/runs/{}/results"), ("GET", "/api/runs/{}/stribeck.csv"),
             ("GET", "/api/runs/{}/events"), ("GET", "/api/recipes/{}"),
             ("DELETE", "/api/recipes/{}")]


@pytest.fixture(scope="module")
def client(module_db_url):
    app = create_app(Store(module_db_url), load_rig(None), "fast")
    with local_client(app) as c:
        yield c


def post_raw(client, url: str, text: str, method: str = "POST"):
    return client.request(method, url, content=text,
                          headers={"content-type": "application/json"})


def snapshot(client) -> tuple:
    return (client.get("/api/runs").json()["total"], client.get("/api/recipes").json(),
            client.get("/api/rig").json()["rig"])


def detail(r) -> list[dict]:
    assert r.status_code == 422, (r.status_code, r.text)
    return r.json()["detail"]


@pytest.mark.parametrize("method,url", ID_ROUTES)
def test_ids_beyond_64_bits_are_422_not_500(client, method, url):
    for bad in (BIG_ID, 0, -1):
        r = client.request(method, url.format(bad))
        errors = detail(r)
        assert errors[0]["loc"][0] == "path", errors
    assert client.request(method, url.format(2**63 - 1)).status_code == 404


@pytest.mark.parametrize("text,loc,needle", [
    (f'{{"recipe_id": {BIG_ID}}}', ["recipe_id"], f"at most {2**63 - 1}"),
    ('{"recipe_id": true}', ["recipe_id"], "valid integer"),
    ('{"recipe_id": Infinity}', ["recipe_id"], "valid integer"),
    ('{"recipe_id": 1, "seed": NaN}', ["seed"], "valid integer"),
    ('{"recipe_id": 1, "seed": "7"}', ["seed"], "valid integer"),
    ('{"recipe_id": 1, "seed": 5.0}', ["seed"], "valid integer"),
    ('{"recipe_id": 1, "sede": 7}', ["sede"], "unknown field 'sede'"),
    ('{"recipe_id": 1, "recipe_id": 2}', ["body"], "duplicate key 'recipe_id'"),
    ('[1, 2]', [], "valid dictionary"),
    ('"{\\"recipe_id\\": 1}"', [], "valid dictionary"),
    ('{"recipe_id": 1', ["body"], "invalid JSON"),
])
def test_run_bodies_are_strict(client, text, loc, needle):
    before = snapshot(client)
    errors = detail(post_raw(client, "/api/runs", text))
    assert errors[0]["loc"] == loc and needle in errors[0]["msg"], errors
    assert snapshot(client) == before


@pytest.mark.parametrize("change,loc,needle", [
    ({"steps": [{"type": "touchdown", "force_n": 100, "lowering_speed_rpm": 5e-324}]},
     ["steps", 0, "lowering_speed_rpm"], "must be at least 1 rpm"),
    ({"steps": [{"type": "hold", "duration_s": True}]}, ["steps", 0, "duration_s"],
     "valid number"),
    ({"steps": [{"type": "hold", "duration_s": "5"}]}, ["steps", 0, "duration_s"],
     "valid number"),
    ({"steps": [{"type": "touchdown", "force_n": 100, "speed_reversal": "yes"}]},
     ["steps", 0, "speed_reversal"], "valid boolean"),
    ({"name": "nul\x00name"}, ["name"], "U+0000"),
    ({"name": "gpj.\u202eexe"}, ["name"], "U+202E (RIGHT-TO-LEFT OVERRIDE)"),
    ({"controller": {"d2_omega": 0.9, "d3_omega": 0.9}}, ["controller", "tuning"],
     "no stable damping_optimum tuning"),
    ({"steps": [{"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 10,
                 "frequency_hz": 1e-300, "periods": 1}]},
     ["steps", 0, "frequency_hz"], "must be at least 0.001 Hz"),
])
def test_recipes_are_strict_everywhere_and_nothing_is_stored(client, change, loc, needle):
    recipe = {**SHORT, **change}
    before = snapshot(client)
    for url, body in (("/api/recipes", recipe), ("/api/recipes/validate", recipe),
                      ("/api/runs", {"recipe": recipe})):
        errors = detail(client.post(url, json=body))
        prefix = ["recipe"] if url == "/api/runs" else []
        assert errors[0]["loc"] == prefix + loc and needle in errors[0]["msg"], (url, errors)
    assert snapshot(client) == before


def test_duplicate_keys_inside_a_recipe_are_refused(client):
    text = ('{"name": "dup", "steps": [{"type": "hold", "duration_s": 1, '
            '"duration_s": 2}]}')
    for url in ("/api/recipes", "/api/recipes/validate"):
        errors = detail(post_raw(client, url, text))
        assert errors == [{"loc": ["body"], "msg": "invalid JSON: duplicate key 'duration_s'",
                           "type": "json_invalid"}]


def test_a_body_that_is_not_json_is_415_and_one_nested_too_deep_is_422(client):
    r = client.post("/api/recipes/validate", content=b"name=x",
                    headers={"content-type": "application/x-www-form-urlencoded"})
    assert r.status_code == 415 and "application/json" in r.json()["detail"]
    r = client.post("/api/estop/reset", content=b"")  # no body taken: its state decides
    assert r.status_code == 409
    deep = "[" * 5000 + "]" * 5000  # few values (the count's bound is 50 000), too deep
    errors = detail(post_raw(client, "/api/recipes/validate", deep))
    assert errors[0]["loc"] == ["body"] and "nested deeper than 32" in errors[0]["msg"]
    many = "[" + ",".join(["0"] * 60_000) + "]"  # shallow, too many values
    errors = detail(post_raw(client, "/api/recipes/validate", many))
    assert errors[0]["loc"] == ["body"] and "more than 50000" in errors[0]["msg"]
    huge = json.dumps({**SHORT, "name": "x" * (3 * 1024 * 1024)})
    assert post_raw(client, "/api/recipes", huge).status_code == 413


@pytest.mark.parametrize("text,loc,needle", [
    ('{"sampling": {"period_s": 1e-10}}', ["sampling", "period_s"],
     "must be at least 0.0001 s, got 1e-10"),
    ('{"vertical": {"torque_lag_s": 0.03}}', ["vertical", "torque_lag_s"],
     "it must stay below 0.007597 s"),
    ('{"vertical": {"stiffness_n_per_m": 1e12}}', ["vertical", "stiffness_n_per_m"],
     "must be at most 1e+10 N/m, got 1e+12"),
    ('{"vertical": {"stiffness_n_per_m": 6e7}}', ["vertical", "stiffness_n_per_m"],
     "it must stay below 5.757e+07 N/m"),
    ('{"disk": {"belt_ratio": 1.3e209}}', ["disk", "belt_ratio"], "must be at most 100"),
    ('{"load_cell": {"normal_range_n": 5e307}}', ["load_cell", "normal_range_n"],
     "must be at most 100000 N"),
    ('{"friction_pair": {"exponent": true}}', ["friction_pair", "exponent"], "valid number"),
    ('{"sampling": {"integration_substeps": 8.0}}', ["sampling", "integration_substeps"],
     "valid integer"),
    ('{"vertical": {"inertia_kgm2": 1e400}}', ["vertical", "inertia_kgm2"], "finite number"),
    ('{"suspension": {"fitted": 1}}', ["suspension", "fitted"], "valid boolean"),
    ('{"disk": {"track_radius_m": 0.1, "track_radius_m": 0.2}}', ["body"],
     "duplicate key 'track_radius_m'"),
])
def test_rigs_the_loop_cannot_run_are_refused_in_one_line(client, text, loc, needle):
    before = snapshot(client)
    pid = client.get("/api/health").json()["control_process_pid"]
    errors = detail(post_raw(client, "/api/rig/config", text, method="PUT"))
    assert len(errors) == 1 and errors[0]["loc"] == loc, errors
    assert needle in errors[0]["msg"] and "\n" not in errors[0]["msg"], errors
    assert snapshot(client) == before
    health = client.get("/api/health").json()
    assert health["control_process_alive"] and health["control_process_pid"] == pid
    assert health["control_process_restarts"] == 0
    assert client.post("/api/recipes/validate", json=SHORT).status_code == 200


def test_a_saved_recipe_a_later_rig_change_invalidates_is_listed_not_a_500(client):
    fast = {"name": "fast disk", "steps": [{"type": "disk_speed", "rpm": 1500,
                                            "duration_s": 1}]}
    saved = client.post("/api/recipes", json=fast).json()
    assert saved["valid"] is True and saved["errors"] == []
    try:
        assert client.put("/api/rig/config",
                          json={"disk": {"rated_speed_rpm": 3000}}).status_code == 200
        listed = {r["id"]: r for r in client.get("/api/recipes").json()}
        entry = listed[saved["id"]]
        assert entry["valid"] is False and entry["estimated_duration_s"] is None
        assert entry["errors"][0]["loc"] == ["steps", 0, "rpm"]
        assert "exceeds the maximum disk speed 1000 rpm" in entry["errors"][0]["msg"]
        assert client.get(f"/api/recipes/{saved['id']}").json()["valid"] is False
        queued = detail(client.post("/api/runs", json={"recipe_id": saved["id"]}))
        assert queued[0]["loc"] == ["recipe", "steps", 0, "rpm"]
    finally:
        assert client.put("/api/rig/config", json={}).status_code == 200
    assert client.get(f"/api/recipes/{saved['id']}").json()["valid"] is True
    assert client.delete(f"/api/recipes/{saved['id']}").status_code == 204


def test_odd_stored_records_never_break_a_list(client):
    store = client.app.state.console.store
    odd = store.create_recipe("odd", {"name": "odd", "steps": "not a list", "extra": 1})
    broken_run = store.create_run({"steps": [{"type": "touchdown", "force_n": 5e-324}]},
                                  {"no": "rig"}, seed=0)
    store.set_status(broken_run["id"], "aborted", reason="made by the test")
    try:
        recipes = {r["id"]: r for r in client.get("/api/recipes").json()}
        assert recipes[odd["id"]]["valid"] is False and recipes[odd["id"]]["errors"]
        page = client.get("/api/runs", params={"limit": 500}).json()
        mine = [r for r in page["items"] if r["id"] == broken_run["id"]]
        assert mine and mine[0]["recipe_name"] == "" and mine[0]["step_type"] is None
        assert client.get(f"/api/runs/{broken_run['id']}").status_code == 200
    finally:
        store.delete_recipe(odd["id"])


def test_a_reversed_trace_window_is_422_and_the_live_sample_has_integer_ids(client):
    run = client.post("/api/runs", json={"recipe": SHORT}).json()
    errors = detail(client.get(f"/api/runs/{run['id']}/trace.csv",
                               params={"start_s": 50, "end_s": 10}))
    assert errors[0]["loc"] == ["query", "end_s"]
    assert "at least start_s (50 s)" in errors[0]["msg"]
    assert detail(client.get(f"/api/runs/{run['id']}/trace.csv",
                             params={"start_s": "nan"}))[0]["loc"] == ["query", "start_s"]
    sample = client.get("/api/rig").json()["sample"]
    assert isinstance(sample["seq"], int) and isinstance(sample["step"], int)
    assert sample["run_id"] is None or isinstance(sample["run_id"], int)
    assert client.get("/api/runs", params={"limit": 0}).status_code == 422
    assert client.get("/api/runs", params={"status": "bogus"}).status_code == 422
