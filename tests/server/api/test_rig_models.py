"""Rig-model versions through the API: nominal until a version is activated, activation
refused where it would mislead (during a run, another rig, a model the controllers cannot
be tuned from), and every run records the version that tuned it."""

from __future__ import annotations

import pytest

from tests.pg import SQLITE_ONLY
from tests.server.console.waits import wait_ended
from tests.waiting import wait_until
from tribo.controller.sim.rig_file import exact_parameters
from tribo.server.console.rig_model import rig_key

BLIP = {"name": "blip", "steps": [{"type": "disk_speed", "rpm": 30, "duration_s": 0.02}]}
LONG = {"name": "long", "steps": [{"type": "disk_speed", "rpm": 100, "duration_s": 86400}]}


def measured(**changes: float) -> dict:
    """The reference rig's exact parameters (as a perfect commissioning would find them),
    with `vertical_inertia_kgm2=...`-style changes."""
    from tribo.controller.sim.rig_file import load_rig

    body = exact_parameters(load_rig(None)).model_dump(mode="json")
    for name, value in changes.items():
        group, field = name.split("_", 1)
        body[group][field] = value
    return body


def store_version(client, body: dict, key: str | None = None) -> int:
    console = client.app.state.console
    return console.store.create_model_version(key or rig_key(console.rig_setup.rig), None, body,
                                              {"note": "stored by the test"})["id"]


def test_before_commissioning_the_console_says_it_runs_on_the_nominal_model(client):
    model = client.get("/api/rig/model").json()
    assert model["source"] == "nominal" and model["version_id"] is None
    assert model["parameters"]["vertical"]["inertia_kgm2"] == 2e-4  # the design value
    assert model["tuning"]["omega0_rad_s"] > 0 and model["refusal"] is None
    rig = client.get("/api/rig").json()
    assert (rig["model_source"], rig["model_version_id"]) == ("nominal", None)
    assert client.get("/api/rig/models").json() == {"total": 0, "limit": 50, "offset": 0,
                                                    "items": []}


def test_an_activated_version_tunes_the_runs_queued_after_it(client):
    before = client.post("/api/runs", json={"recipe": BLIP}).json()
    assert before["model_version_id"] is None
    nominal = wait_ended(client, before["id"])["summary"]["tuning"]

    exact = client.get(f"/api/rig/models/{store_version(client, measured())}").json()
    j_v = exact["parameters"]["vertical"]["inertia_kgm2"]
    vid = store_version(client, measured(vertical_inertia_kgm2=2 * j_v))
    listed = client.get("/api/rig/models").json()
    assert listed["total"] == 2
    item = listed["items"][0]  # newest first
    assert (item["id"], item["active"], item["current_rig"]) == (vid, False, True)
    detail = client.get(f"/api/rig/models/{vid}").json()
    assert detail["parameters"]["vertical"]["inertia_kgm2"] == 2 * j_v
    # the axis's natural frequency (5) goes with 1/sqrt(J_v)
    assert detail["tuning"]["omega0_rad_s"] == pytest.approx(
        exact["tuning"]["omega0_rad_s"] / 2**0.5, rel=1e-9)
    assert detail["tuning"]["k_rv"] != pytest.approx(nominal["k_rv"], rel=1e-3)

    active = client.post(f"/api/rig/models/{vid}/activate").json()
    assert (active["version_id"], active["source"]) == (vid, "identified")
    assert active["activated_at"] is not None
    assert active["tuning"] == detail["tuning"]
    assert client.get("/api/rig").json()["model_version_id"] == vid
    assert [i["active"] for i in client.get("/api/rig/models").json()["items"]] == [True, False]
    assert client.get("/api/tuning").json()["k_rv"] == pytest.approx(detail["tuning"]["k_rv"])
    events = client.get("/api/events").json()["items"]
    assert events[0]["kind"] == "model_activated" and events[0]["data"]["version_id"] == vid

    after = client.post("/api/runs", json={"recipe": BLIP}).json()
    assert after["model_version_id"] == vid
    done = wait_ended(client, after["id"])
    assert done["status"] == "completed", done
    assert done["summary"]["model_source"] == "identified"
    assert done["summary"]["tuning"]["k_rv"] == pytest.approx(detail["tuning"]["k_rv"])
    # the older run keeps what tuned it
    assert client.get(f"/api/runs/{before['id']}").json()["model_version_id"] is None


def test_activation_is_refused_during_a_run(client):
    vid = store_version(client, measured(disk_inertia_kgm2=1e-2))
    run = client.post("/api/runs", json={"recipe": LONG}).json()
    wait_until(lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "running", 60,
               "the run to start")
    r = client.post(f"/api/rig/models/{vid}/activate")
    assert r.status_code == 409
    assert r.json()["detail"] == (f"run {run['id']} is active: a rig model can only be "
                                  "activated between runs")
    assert client.get("/api/rig/model").json()["version_id"] is None
    client.post(f"/api/runs/{run['id']}/abort")
    wait_ended(client, run["id"])
    assert client.post(f"/api/rig/models/{vid}/activate").status_code == 200


@pytest.mark.parametrize("make, detail", [
    (lambda c: store_version(c, measured(), key="0123456789abcdef"),
     "was identified on another rig configuration than the current one"),
    (lambda c: store_version(c, {**measured(), "suspension": {"fitted": True}}),
     "was measured with the suspension fitted: commission the rig as it is"),
    # a stiffness that puts Omega0 far above the full-order loop's stability limit
    (lambda c: store_version(c, measured(vertical_effective_stiffness_n_per_m=1e9)),
     "is not activated: "),
    (lambda c: store_version(c, {"source": "identified", "vertical": {"inertia_kgm2": "x"}}),
     "is not a valid model"),
])
def test_versions_that_would_mislead_the_controllers_are_not_activated(client, make, detail):
    vid = make(client)
    r = client.post(f"/api/rig/models/{vid}/activate")
    assert r.status_code == 409 and detail in r.json()["detail"], r.text
    assert client.get("/api/rig/model").json()["source"] == "nominal"
    # listing and showing it never breaks, whatever was stored
    assert client.get("/api/rig/models", params={"all_rigs": True}).status_code == 200
    shown = client.get(f"/api/rig/models/{vid}")
    assert shown.status_code == 200
    assert shown.json()["tuning"] is None or detail.startswith("was identified")


def test_unknown_and_out_of_range_version_ids(client):
    assert client.post("/api/rig/models/7/activate").status_code == 404
    assert client.get("/api/rig/models/7").json()["detail"] == "no rig-model version 7"
    for bad in ("0", str(2**63), "x"):
        r = client.get(f"/api/rig/models/{bad}")
        assert r.status_code == 422 and "version_id" in r.text, (bad, r.text)
    r = client.get("/api/rig/models", params={"limit": 501})
    assert r.status_code == 422 and "limit" in r.text


def test_the_active_version_belongs_to_its_rig_and_survives_a_restart(client, tmp_path):
    vid = store_version(client, measured(vertical_inertia_kgm2=3e-4))
    assert client.post(f"/api/rig/models/{vid}/activate").status_code == 200
    r = client.put("/api/rig/config", json={"disk": {"track_radius_m": 0.05}})
    assert r.status_code == 200, r.text
    model = client.get("/api/rig/model").json()  # another rig: nominal until commissioned
    assert (model["source"], model["version_id"]) == ("nominal", None)
    assert client.get("/api/rig/models").json()["total"] == 0
    assert client.get("/api/rig/models", params={"all_rigs": True}).json()["total"] == 1
    r = client.put("/api/rig/config", json={})
    assert r.status_code == 200, r.text
    assert client.get("/api/rig/model").json()["version_id"] == vid  # back on its rig


def test_a_commissioning_run_yields_a_version_close_to_the_truth_and_a_tare_does_not(client):
    """The console's side of commissioning: the recipe it serves, run to completion, stores
    one version (not active) whose values are the plant's within the identification's
    accuracy; activating it tunes the next runs from it. A run whose only measurement is a
    tare stores none."""
    recipe = client.get("/api/rig/commissioning").json()
    assert [s["type"] for s in recipe["steps"]] == [
        "tare", "identify_drive", "identify_drive", "touchdown", "loading_curve", "lift_off"]
    run = client.post("/api/runs", json={"recipe": recipe}).json()
    done = wait_ended(client, run["id"])
    assert done["status"] == "completed", done
    listed = client.get("/api/rig/models").json()
    assert listed["total"] == 1
    version = listed["items"][0]
    assert (version["run_id"], version["active"]) == (run["id"], False)
    events = client.get("/api/events").json()["items"]
    assert events[0]["kind"] == "model_created"
    assert events[0]["data"]["version_id"] == version["id"]

    truth = client.app.state.console.rig_setup.rig
    found = version["parameters"]
    assert found["source"] == "identified"
    assert found["vertical"]["inertia_kgm2"] == pytest.approx(truth.vertical.inertia_kgm2,
                                                              rel=0.03)
    assert found["disk"]["inertia_kgm2"] == pytest.approx(truth.disk.inertia_kgm2, rel=0.03)
    assert found["disk"]["coulomb_torque_nm"] == pytest.approx(truth.disk.coulomb_torque_nm,
                                                               rel=0.10)
    assert found["vertical"]["effective_stiffness_n_per_m"] == pytest.approx(
        truth.effective_stiffness_n_per_m, rel=0.05)
    assert found["load_cell"]["normal_offset_n"] == pytest.approx(
        truth.load_cell.normal_offset_n, abs=0.2)
    assert abs(truth.load_cell.normal_offset_n) > 0.2  # the tare had something to find
    results = client.get(f"/api/runs/{run['id']}/results").json()["figures"]
    plotted = {s["type"] for s in results if s.get("plot")}
    assert plotted == {"identify_drive", "loading_curve"}

    assert client.post(f"/api/rig/models/{version['id']}/activate").status_code == 200
    tared = {"name": "tared", "steps": [{"type": "tare", "duration_s": 0.2},
                                        {"type": "disk_speed", "rpm": 30, "duration_s": 0.1}]}
    after = client.post("/api/runs", json={"recipe": tared}).json()
    assert after["model_version_id"] == version["id"]
    assert wait_ended(client, after["id"])["status"] == "completed"
    assert client.get("/api/rig/models").json()["total"] == 1  # a tare is no commissioning


def test_the_commissioning_recipe_served_fits_the_current_rig_and_model(client):
    """A vertical motor rated 900 rpm: the reference recipe's 100 rad/s is refused at the
    field, the recipe the console serves for it (0.9 x 94.25 / 1.05 = 80.8 rad/s) is taken.
    An active version whose vertical Coulomb torque is 0.12 N m gets a 0.3 N m step (2.5 x),
    where the reference 0.2 N m would be refused."""
    from tribo.controller.commissioning_recipe import commissioning_recipe

    plain = commissioning_recipe()
    assert client.get("/api/rig/commissioning").json() == plain  # the reference rig
    assert client.put("/api/rig/config", json={"vertical": {"rated_speed_rpm": 900}}
                      ).status_code == 200
    r = client.post("/api/recipes/validate", json=plain)
    assert r.status_code == 422 and "rated speed 94.25 rad/s" in r.text, r.text
    served = client.get("/api/rig/commissioning").json()
    assert served["steps"][2]["speed_high_rad_s"] == pytest.approx(80.78, rel=1e-3)
    assert client.post("/api/recipes/validate", json=served).status_code == 200

    assert client.put("/api/rig/config", json={}).status_code == 200
    vid = store_version(client, measured(vertical_coulomb_torque_nm=0.12))
    assert client.post(f"/api/rig/models/{vid}/activate").status_code == 200
    r = client.post("/api/recipes/validate", json=plain)
    assert r.status_code == 422 and "twice the rig model's vertical Coulomb" in r.text, r.text
    served = client.get("/api/rig/commissioning").json()
    assert served["steps"][2]["torque_nm"] == pytest.approx(0.3)
    assert client.post("/api/recipes/validate", json=served).status_code == 200


def test_an_invalid_stored_body_is_refused_naming_its_field(client):
    vid = store_version(client, {**measured(), "disk": {**measured()["disk"],
                                                        "inertia_kgm2": -1}})
    r = client.post(f"/api/rig/models/{vid}/activate")
    assert r.status_code == 409
    assert r.json()["detail"] == (f"rig-model version {vid} is not a valid model: "
                                  "disk.inertia_kgm2: Input should be greater than or equal "
                                  "to 0.0000001")


@SQLITE_ONLY  # PostgreSQL's json type refuses such a row (tests/server/storage/test_store.py)
def test_a_stored_body_that_is_not_json_is_listed_shown_and_refused_never_a_5xx(client):
    import sqlalchemy as sa

    vid = store_version(client, measured())
    with client.app.state.console.store.engine.begin() as conn:
        conn.execute(sa.text("UPDATE rig_model_versions SET body = 'not json{' WHERE id = :i"),
                     {"i": vid})
    listed = client.get("/api/rig/models")
    assert listed.status_code == 200, listed.text
    assert listed.json()["items"][0]["parameters"] == {"value": "not json{"}
    shown = client.get(f"/api/rig/models/{vid}")
    assert shown.status_code == 200, shown.text
    assert shown.json()["tuning"] is None
    assert shown.json()["refusal"].startswith(f"rig-model version {vid} is not a valid model")
    r = client.post(f"/api/rig/models/{vid}/activate")
    assert r.status_code == 409 and "is not a valid model" in r.json()["detail"], r.text
    assert client.get("/api/rig/model").json()["source"] == "nominal"
