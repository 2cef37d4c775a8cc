"""The rig file field by field (GET /api/rig/fields) and the dry run of a rig change (POST
/api/rig/config/validate): what the dashboard's Rig form is built from and checks against,
so its kinds, defaults, ranges and messages must be the server's own."""

from __future__ import annotations

import math

import pytest

from tests.localclient import local_client
from tests.waiting import wait_until
from tribo.controller.faults import MAX_FAULTS
from tribo.controller.model import RigModel
from tribo.controller.rig_facts import InterlockConfig, rig_file_facts
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.server.api.app import create_app
from tribo.server.api.routes.rig_config import rig_fields
from tribo.server.storage import Store

UNTUNABLE = {"vertical": {"stiffness_n_per_m": 1e10}}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    db = tmp_path_factory.mktemp("rig_config") / "tribo.db"
    app = create_app(Store(f"sqlite:///{db}"), load_rig(None), "fast")
    with local_client(app) as c:
        yield c


def by_path(client) -> dict[str, dict]:
    r = client.get("/api/rig/fields")
    assert r.status_code == 200, r.text
    return {f["path"]: f for f in r.json()}


def validate(client, body) -> dict:
    r = client.post("/api/rig/config/validate", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def state(client) -> tuple:
    """What a dry run must leave as it was: the rig and the control process running it."""
    health = client.get("/api/health").json()
    return (client.get("/api/rig").json()["rig"], health["control_process_pid"],
            health["control_process_restarts"])


def _changed(value: float) -> float:
    """Another value of the same type (the rig model does not validate it)."""
    if isinstance(value, int):
        return value * 2 if value else 1
    return value * 1.5 if value else 0.5


def _with_leaf(part, path: list[str], value):
    """A copy of a rig (or of a section or group of it) with the leaf at `path` set,
    unvalidated (the rig model does not validate it)."""
    name, *rest = path
    new = _with_leaf(getattr(part, name), rest, value) if rest else value
    return part.model_copy(update={name: new})


def test_the_facts_are_exactly_what_the_rig_model_takes_from_the_rig_file():
    """Each leaf changed alone: the rig model (nominal) changes if and only if it is a
    fact; so `kind` can never call the plant's truth something the controllers know."""
    rig = RigConfig()
    base = RigModel.build(rig).model_dump()
    facts = rig_file_facts()
    leaves = {f.path for f in rig_fields(rig)}
    # 18 of the hardware, 2 of the specimen (its contact area and thermal lengthening),
    # and every trip limit of the interlocks
    assert facts <= leaves and len(facts) == 18 + 2 + len(InterlockConfig.model_fields)
    assert {"friction_pair.pin_contact_area_mm2", "friction_pair.pin_expansion_um_per_k"
            } <= facts
    assert "friction_pair.specific_wear_rate_mm3_per_n_m" not in facts  # the result
    assert {f"interlocks.{name}" for name in InterlockConfig.model_fields} <= facts
    for f in rig_fields(rig):
        if f.path == "faults":  # the file's top-level list: the simulated rig's faults
            changed = rig.model_copy(update={"faults": RigConfig.model_validate(
                {"faults": [{"type": "io_timeout", "at_s": 1.0}]}).faults})
            model = RigModel.build(changed).model_dump()
            assert (model != base) is False and f.kind == "simulation"
            continue
        if f.type == "list":
            new: object = []
        elif f.type == "boolean":
            new = not f.value
        elif f.type == "choice":
            new = next(c for c in f.choices if c != f.value)
        else:
            new = _changed(f.value)
        model = RigModel.build(_with_leaf(rig, f.path.split("."), new)).model_dump()
        assert (model != base) == (f.path in facts), f.path
        assert f.kind == ("fact" if f.path in facts else "simulation")


def test_fields_report_default_unit_range_and_kind(client):
    fields = by_path(client)
    # 2 sampling, 14 vertical, 3 suspension, 12 disk, 9 friction pair and its 5 dynamics,
    # 5 load cell, the interlocks' limits, 11 thermal, and the faults list
    assert len(fields) == (2 + 14 + 3 + 12 + 9 + 5 + 5 + len(InterlockConfig.model_fields)
                           + 11 + 1)
    model = fields["friction_pair.dynamics.model"]
    assert model == {**model, "name": "model", "type": "choice", "kind": "simulation",
                     "choices": ["static", "lugre"], "value": "static", "default": "static",
                     "unit": ""}
    sigma0 = fields["friction_pair.dynamics.sigma0_per_m"]
    assert (sigma0["unit"], sigma0["minimum"], sigma0["maximum"], sigma0["default"]) == (
        "1/m", 1e3, 1e7, 5e4)
    assert fields["thermal.ambient_temp_c"]["unit"] == "degC"
    assert fields["friction_pair.specific_wear_rate_mm3_per_n_m"]["unit"] == "mm^3/(N m)"
    radius = fields["disk.track_radius_m"]
    assert radius == {**radius, "kind": "fact", "type": "number", "value": 0.1, "default": 0.1,
                      "differs_from_default": False, "unit": "m", "minimum": 0.001,
                      "minimum_exclusive": False, "maximum": 1.0, "maximum_exclusive": False}
    assert radius["description"].startswith("wear-track radius")
    damping = fields["vertical.contact_damping_ratio"]
    assert (damping["kind"], damping["minimum"], damping["maximum"],
            damping["maximum_exclusive"]) == ("simulation", 0.0, 1.0, True)
    assert fields["vertical.inertia_kgm2"]["kind"] == "simulation"  # measured, not told
    assert fields["vertical.inertia_kgm2"]["unit"] == "kg m^2"
    assert fields["sampling.integration_substeps"]["type"] == "integer"
    assert fields["sampling.integration_substeps"]["kind"] == "simulation"
    fitted = fields["suspension.fitted"]
    assert (fitted["type"], fitted["kind"], fitted["value"], fitted["minimum"]) == (
        "boolean", "fact", False, None)
    assert fields["vertical.spindle_ratio_rad_per_mm"]["default"] == pytest.approx(2 * math.pi)
    profile = fields["disk.profile_um"]
    assert (profile["type"], profile["kind"], profile["max_items"]) == ("list", "simulation", 64)
    assert profile["value"][0] == {"harmonic": 1, "amplitude_um": 20.0, "phase_rad": 0.3}
    items = {i["name"]: i for i in profile["items"]}
    assert items["harmonic"]["required"] and items["harmonic"]["maximum"] == 360
    assert items["amplitude_um"]["unit"] == "um" and items["phase_rad"]["default"] == 0.0
    limit = fields["interlocks.normal_force_limit_pct"]
    assert (limit["kind"], limit["type"], limit["unit"], limit["value"], limit["maximum"]) == (
        "fact", "number", "%", 90.0, 100)
    faults = fields["faults"]
    assert faults == {**faults, "name": "faults", "type": "list", "kind": "simulation",
                      "value": [], "default": [], "items": None, "max_items": MAX_FAULTS,
                      "differs_from_default": False}
    assert not any(f["differs_from_default"] for f in fields.values())


def test_a_rigs_faults_are_one_field_of_json(client):
    faults = [{"type": "load_cell_saturated", "at_s": 1e5, "duration_s": 0.5}]
    try:
        r = client.put("/api/rig/config", json={"faults": faults})
        assert r.status_code == 200, r.text
        field = by_path(client)["faults"]
        assert field["differs_from_default"] and field["value"] == [
            {**faults[0], "channel": "normal", "direction": "positive"}]
        assert validate(client, {"faults": field["value"]}) == {"valid": True, "errors": []}
    finally:
        assert client.put("/api/rig/config", json={}).status_code == 200
    assert by_path(client)["faults"]["value"] == []
    # a list is the rig file's shape: anything else is no rig file (422); a bad entry is
    # the operator's to fix at the field
    r = client.post("/api/rig/config/validate", json={"faults": {}})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["faults"]
    result = validate(client, {"faults": [{"type": "io_timeout", "at_s": -1}]})
    assert result["valid"] is False
    assert [e["field"].split(".")[0] for e in result["errors"]] == ["faults"]


def test_an_override_differs_from_the_default(client):
    try:
        r = client.put("/api/rig/config", json={"disk": {"track_radius_m": 0.05},
                                                "friction_pair": {"mu_static": 0.5}})
        assert r.status_code == 200, r.text
        fields = by_path(client)
        assert fields["disk.track_radius_m"]["value"] == 0.05
        assert fields["disk.track_radius_m"]["default"] == 0.1
        differing = {p for p, f in fields.items() if f["differs_from_default"]}
        assert differing == {"disk.track_radius_m", "friction_pair.mu_static"}
    finally:
        assert client.put("/api/rig/config", json={}).status_code == 200
    assert not any(f["differs_from_default"] for f in by_path(client).values())


def test_out_of_range_names_the_field_and_the_limit_as_put_does(client):
    before = state(client)
    body = {"disk": {"track_radius_m": 5}, "vertical": {"inertia_kgm2": -1}}
    result = validate(client, body)
    assert result["valid"] is False
    assert sorted(result["errors"], key=lambda e: e["field"]) == [
        {"field": "disk.track_radius_m", "message": "must be at most 1 m, got 5"},
        {"field": "vertical.inertia_kgm2", "message": "must be at least 1e-07 kg m^2, got -1"}]
    put = client.put("/api/rig/config", json=body)
    assert put.status_code == 422
    assert sorted((".".join(e["loc"]), e["msg"]) for e in put.json()["detail"]) == sorted(
        (e["field"], e["message"]) for e in result["errors"])
    assert state(client) == before


def test_an_untunable_rig_gives_the_tunability_message(client):
    before = state(client)
    result = validate(client, UNTUNABLE)
    assert result["valid"] is False and len(result["errors"]) == 1
    error = result["errors"][0]
    assert error["field"] == "vertical.stiffness_n_per_m"
    assert "1e+10 N/m leaves no stable damping_optimum tuning" in error["message"]
    assert "it must stay below 5.757e+07 N/m" in error["message"]
    assert client.put("/api/rig/config", json=UNTUNABLE).json()["detail"][0]["msg"] == (
        error["message"])
    assert state(client) == before


def test_validate_never_changes_the_rig(client):
    before = state(client)
    for body in ({}, {"disk": {"track_radius_m": 0.05}}, {"suspension": {"fitted": True}},
                 {"load_cell": {"noise_n": 1.0}}):
        assert validate(client, body) == {"valid": True, "errors": []}
    assert state(client) == before
    assert client.get("/api/rig").json()["rig"]["disk"]["track_radius_m"] == 0.1
    assert not any(f["differs_from_default"] for f in by_path(client).values())


@pytest.mark.parametrize("text,loc,needle", [
    ('{"disk": {"radius_m": 0.1}}', ["disk", "radius_m"], "track_radius_m"),
    ('{"wheel": {}}', ["wheel"], "allowed"),
    ('{"disk": 5}', ["disk"], "valid dictionary"),
    ('[1]', [], "valid dictionary"),
    ('{"disk": {"track_radius_m": 0.1, "track_radius_m": 0.2}}', ["body"],
     "duplicate key 'track_radius_m'"),
    ('{"disk": ', ["body"], "invalid JSON"),
    ('', ["body"], "a JSON body is required"),
])
def test_a_body_that_is_no_rig_file_is_422_naming_the_field(client, text, loc, needle):
    before = state(client)
    r = client.post("/api/rig/config/validate", content=text,
                    headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    errors = r.json()["detail"]
    assert errors[0]["loc"] == loc and needle in errors[0]["msg"], errors
    assert state(client) == before


def test_wrong_types_are_reported_not_refused(client):
    """A value of the wrong type is the operator's to fix at its field, like a range."""
    r = client.post("/api/rig/config/validate", headers={"content-type": "application/json"},
                    content='{"suspension": {"fitted": 1}, "sampling": {"period_s": 1e400}}')
    assert r.status_code == 200, r.text
    result = r.json()
    fields = {e["field"]: e["message"] for e in result["errors"]}
    assert result["valid"] is False and set(fields) == {"suspension.fitted", "sampling.period_s"}
    assert "valid boolean" in fields["suspension.fitted"]
    assert "finite number" in fields["sampling.period_s"]


def test_not_json_is_415(client):
    r = client.post("/api/rig/config/validate", content="x", headers={"content-type": "text/plain"})
    assert r.status_code == 415


def test_the_document_declares_both_routes(client):
    paths = client.get("/openapi.json").json()["paths"]
    assert set(paths["/api/rig/fields"]) == {"get"}
    validate_op = paths["/api/rig/config/validate"]["post"]
    body = validate_op["requestBody"]["content"]["application/json"]["schema"]
    assert body["additionalProperties"] is False
    assert set(body["properties"]) == set(RigConfig.model_fields)
    assert body["properties"]["faults"]["type"] == "array"
    assert body["properties"]["disk"]["type"] == "object"
    assert {"200", "413", "415", "422"} <= set(validate_op["responses"])


@pytest.mark.parametrize("load_cell,field,reading,limit", [
    # the tester's PUT: the idle cell would read ~99 N, over the 15 N contact threshold
    ({"normal_offset_n": 99}, "normal_offset_n", 99 + 6 * 0.3, 15),
    ({"normal_offset_n": -14}, "normal_offset_n", 14 + 6 * 0.3, 15),  # either sign
    ({"noise_n": 3.0}, "noise_n", 0.6 + 6 * 3.0, 15),  # a noisy idle cell flickers
    # a small range: the normal_force interlock's 90 % of 10 N is under the threshold
    ({"normal_range_n": 10, "normal_offset_n": 9}, "normal_offset_n", 9 + 6 * 0.3, 9),
    ({"tangential_range_n": 5, "tangential_offset_n": -4.9}, "tangential_offset_n",
     4.9 + 6 * 0.3, 4.75),
])
def test_a_rig_whose_idle_cell_looks_pressed_is_refused_naming_the_field(
        client, load_cell, field, reading, limit):
    """PUT would otherwise wedge the simulated console: an idle cell reading at or above
    the contact threshold holds every later rig change and every reset refused (409 'the
    specimen is not lifted') until a restart."""
    before = state(client)
    body = {"load_cell": load_cell}
    put = client.put("/api/rig/config", json=body)
    assert put.status_code == 422, put.text
    (error,) = put.json()["detail"]
    assert error["loc"] == ["load_cell", field] and error["type"] == "idle_unsafe"
    assert f"would read up to {reading:.4g} N" in error["msg"], error["msg"]
    assert f"not under {limit:.4g} N" in error["msg"], error["msg"]
    assert state(client) == before
    result = validate(client, body)  # the dry run says the same
    assert result == {"valid": False, "errors": [{"field": f"load_cell.{field}",
                                                  "message": error["msg"]}]}


def test_the_idle_rig_stays_resettable_and_changeable_after_an_accepted_offset(client):
    """The largest normal offset the check takes still leaves the idle rig safe: a later
    rig change and an E-STOP's reset are accepted."""
    offset = 15 - 6 * 0.3 - 0.1  # just under the threshold with the reference noise
    try:
        r = client.put("/api/rig/config", json={"load_cell": {"normal_offset_n": offset}})
        assert r.status_code == 200, r.text
        assert client.post("/api/estop").status_code == 200
        wait_until(lambda: client.get("/api/estop").json()["resettable"], 60,
                   lambda: f"the rig to be safe to reset: {client.get('/api/estop').json()}")
        assert client.post("/api/estop/reset").status_code == 200
        r = client.put("/api/rig/config", json={"disk": {"track_radius_m": 0.05}})
        assert r.status_code == 200, r.text
    finally:
        assert client.put("/api/rig/config", json={}).status_code == 200
