"""A run's test section through the API: stored and returned as given, its operator from the
account that queued the run, refused naming the field and the limit; the history's search
and filters; zero-based step indices named step_index; a run stored with the first 14
trace columns streamed at today's width; the Stribeck CSV's file name. On SQLite and on
PostgreSQL."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from tests.server.api.lab import SHORT
from tests.waiting import wait_until
from tribo.controller.trace import FIRST_TRACE_COLUMNS, TRACE_COLUMNS
from tribo.server.storage import Store

FULL = {"specimen": {"material": "AISI 52100 steel", "id": "pin 17"},
        "counterface": {"material": "grey cast iron", "id": "disk 3"},
        "lubricant": "dry", "ambient": {"temperature_c": -3.5, "humidity_pct": 100},
        "operator": "Dr. Kranjčević", "notes": "run-in track\n\ttwo passes",
        "tags": ["series A", "brake"]}
ENDED = {"completed", "aborted", "failed", "interrupted"}


def _ended(client, run_id: int, headers: dict | None = None) -> dict:
    def run() -> dict:
        return client.get(f"/api/runs/{run_id}", headers=headers).json()

    return wait_until(lambda: (r := run())["status"] in ENDED and r, 120,
                      lambda: f"run {run_id} to end (still {run()['status']})", interval_s=0.02)


def test_every_field_round_trips_and_the_local_mode_names_no_operator(client):
    r = client.post("/api/runs", json={"recipe": SHORT, "test": FULL})
    assert r.status_code == 201, r.text
    run = r.json()
    assert run["test"] == FULL
    assert client.get(f"/api/runs/{run['id']}").json()["test"] == FULL
    page = client.get("/api/runs").json()
    assert [i["test"] for i in page["items"] if i["id"] == run["id"]] == [FULL]
    # without an operator, the local mode (no account) gives none
    bare = client.post("/api/runs", json={"recipe": SHORT, "test": {"tags": ["x"]}}).json()
    assert bare["test"] == {"tags": ["x"]} and bare["queued_by"] == "local"
    none = client.post("/api/runs", json={"recipe": SHORT}).json()
    assert none["test"] is None
    # zero-based step indices are step_index everywhere the API names one
    done = _ended(client, none["id"])
    assert done["status"] == "completed" and "current_step" not in done
    assert done["step_index"] is None and done["step_type"] is None
    events = client.get(f"/api/runs/{none['id']}/events").json()
    started = [e["step_index"] for e in events if e["kind"] == "step_started"]
    assert started == [0, 1, 2, 3]  # 3: the safe stop, past the last step
    assert all("step" not in e for e in events)
    assert "step_index" in client.get("/api/rig").json()
    spec = client.get("/openapi.json").json()["components"]["schemas"]
    for model in ("RunOut", "RigState", "RunEventOut"):
        assert "zero-based" in spec[model]["properties"]["step_index"]["description"]
        assert "step_index + 1" in spec[model]["properties"]["step_index"]["description"]


def test_an_old_runs_trace_csv_has_every_column_and_the_stribeck_csv_a_file_name(client,
                                                                                db_url):
    other = Store(db_url, rig_name="old-rig")  # not this console's: it never starts it
    try:
        run_id = other.create_run({"name": "old", "steps": []}, {}, 1)["id"]
        rows = np.full((500, FIRST_TRACE_COLUMNS), 0.5)
        rows[:, 0] = np.arange(500) * 0.002
        other.append_trace_blocks(run_id, [(0, rows)])
        other.set_results(run_id, [], {"sliding_speed_m_s": [0.01, 0.1],
                                       "friction_coefficient": [0.4, 0.3]}, None)
    finally:
        other.close()
    r = client.get(f"/api/runs/{run_id}/trace.csv")
    assert r.status_code == 200
    table = list(csv.reader(io.StringIO(r.text)))
    assert table[0] == list(TRACE_COLUMNS) and len(table) == 501
    assert all(len(row) == len(TRACE_COLUMNS) for row in table[1:])
    assert table[1][FIRST_TRACE_COLUMNS:] == ["nan"] * (len(TRACE_COLUMNS)
                                                        - FIRST_TRACE_COLUMNS)
    assert table[1][2] == "0.500"  # normal_force_n, recorded
    s = client.get(f"/api/runs/{run_id}/stribeck.csv")
    assert s.status_code == 200
    assert s.headers["content-disposition"] == (
        f'attachment; filename="run-{run_id}-stribeck.csv"')
    # an old run kept no branches: nan in their columns
    assert s.text.splitlines()[1:] == ["0.010000,0.400000,nan,nan", "0.100000,0.300000,nan,nan"]


# --- an authenticated console -----------------------------------------------------------
def test_the_operator_defaults_to_the_account_and_a_given_one_is_kept(lab):
    c = lab.client
    by_session = c.post("/api/runs", headers=lab.session("otto"),
                        json={"recipe": SHORT, "test": {"lubricant": "dry"}}).json()
    assert by_session["test"] == {"lubricant": "dry", "operator": "otto"}
    by_token = c.post("/api/runs", headers=lab.token("otto"), json={"recipe": SHORT}).json()
    assert by_token["test"] == {"operator": "otto"}  # the account, not "otto (token N)"
    assert by_token["queued_by"].startswith("otto (token ")
    given = c.post("/api/runs", headers=lab.token("ada"),
                   json={"recipe": SHORT, "test": {**FULL, "operator": "a visitor"}}).json()
    assert given["test"] == {**FULL, "operator": "a visitor"}
    viewer = lab.token("vera")
    assert c.get(f"/api/runs/{by_token['id']}", headers=viewer).json()["test"] == {
        "operator": "otto"}
    for run in (by_session, by_token, given):
        lab.wait_status(run["id"], ENDED)


@pytest.mark.parametrize("test,loc,words", [
    ({"specimen": {"colour": "red"}}, ["test", "specimen", "colour"], "unknown field"),
    ({"surface": "polished"}, ["test", "surface"], "unknown field"),
    ({"specimen": {"material": "x" * 201}}, ["test", "specimen", "material"],
     "at most 200 characters"),
    ({"counterface": {"id": ""}}, ["test", "counterface", "id"], "at least 1 character"),
    ({"ambient": {"humidity_pct": 101}}, ["test", "ambient", "humidity_pct"],
     "must be at most 100 %, got 101"),
    ({"ambient": {"humidity_pct": True}}, ["test", "ambient", "humidity_pct"], "number"),
    ({"ambient": {"temperature_c": -50.5}}, ["test", "ambient", "temperature_c"],
     "must be at least -50"),
    ({"lubricant": "oil\x07"}, ["test", "lubricant"], "control character"),
    ({"operator": "a\nb"}, ["test", "operator"], "control character"),
    ({"lubricant": "oil\x85"}, ["test", "lubricant"], "U+0085 (a control character)"),
    ({"specimen": {"id": "pin\x9b2J"}}, ["test", "specimen", "id"], "U+009B"),
    ({"tags": ["ok", "\u202ekrab"]}, ["test", "tags", 1], "U+202E (RIGHT-TO-LEFT OVERRIDE)"),
    ({"notes": "fine\nthen \u202e"}, ["test", "notes"], "U+202E (RIGHT-TO-LEFT OVERRIDE)"),
    ({"notes": "n" * 4001}, ["test", "notes"], "at most 4000 characters"),
    ({"notes": "bell\x07"}, ["test", "notes"], "U+0007 (a control character); line breaks"),
    ({"tags": [f"t{i}" for i in range(21)]}, ["test", "tags"], "at most 20 items"),
    ({"tags": ["t" * 51]}, ["test", "tags", 0], "at most 50 characters"),
    ({"tags": ["ok", " padded"]}, ["test", "tags", 1], "begin or end with a space"),
    ({"tags": ["Brake", "x", "brake"]}, ["test", "tags"], "tags[2] repeats tags[0]"),
    ({"tags": "brake"}, ["test", "tags"], "list"),
    ("dry", ["test"], "TestMetadata"),
])
def test_a_wrong_test_section_is_refused_naming_the_field(lab, test, loc, words):
    r = lab.client.post("/api/runs", headers=lab.token("otto"),
                        json={"recipe": SHORT, "test": test})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == loc
    assert words.lower() in error["msg"].lower(), error["msg"]


def test_the_history_finds_runs_by_text_and_filters(lab):
    """Runs of another rig on the same database (its console is not running: they stay
    queued), found through this console's API with rig_name."""
    c, viewer = lab.client, lab.token("vera")
    other = Store(c.app.state.console.store.url, rig_name="lab-b")
    try:
        tests = {"a": FULL, "b": {"specimen": {"material": "PTFE"}, "tags": ["Series A"],
                                  "counterface": {"material": "AISI 52100 steel"},
                                  "lubricant": "ISO VG 32"},
                 "c": {"notes": "AISI 52100 steel mentioned in the notes only"}, "d": None}
        ids = {k: other.create_run({"name": f"find-{k}", "steps": []}, {}, 1, test=t)["id"]
               for k, t in tests.items()}
    finally:
        other.close()

    def found(**query) -> list[int]:
        page = c.get("/api/runs", headers=viewer, params={"rig_name": "lab-b", **query})
        assert page.status_code == 200, page.text
        body = page.json()
        assert body["total"] == len(body["items"])
        return [r["id"] for r in body["items"]]  # newest first

    assert found() == [ids["d"], ids["c"], ids["b"], ids["a"]]
    assert found(q="52100 STEEL") == [ids["c"], ids["b"], ids["a"]]
    assert found(q="52100 ptfe") == [ids["b"]]
    assert found(q="kranjčević") == [ids["a"]]
    assert found(q="find-d") == [ids["d"]]
    assert found(q="") == found()
    assert found(material="aisi 52100 steel") == [ids["b"], ids["a"]]
    assert found(material="Grey Cast Iron") == [ids["a"]]
    assert found(tag="series a") == [ids["b"], ids["a"]]
    assert found(tag="brake") == [ids["a"]]
    assert found(lubricant="DRY") == [ids["a"]]
    assert found(lubricant="iso vg 32", tag="series a") == [ids["b"]]
    assert found(material="PTFE", q="notes") == []
    page = c.get("/api/runs", headers=viewer,
                 params={"rig_name": "lab-b", "tag": "series a", "limit": 1}).json()
    assert page["total"] == 2 and [r["id"] for r in page["items"]] == [ids["b"]]
    assert found(tag="series a", status="completed") == []
    # this console's own rig has none of them
    own = c.get("/api/runs", headers=viewer, params={"q": "find-"}).json()
    assert own["total"] == 0


@pytest.mark.parametrize("query,loc,words", [
    ({"q": "x" * 201}, ["query", "q"], "at most 200 characters"),
    ({"q": " ".join("w" * 11)}, ["query", "q"], "at most 10 words, got 11"),
    ({"q": "tab\there"}, ["query", "q"], "control or format character U+0009"),
    ({"material": ""}, ["query", "material"], "at least 1 character"),
    ({"material": "m" * 201}, ["query", "material"], "at most 200 characters"),
    ({"tag": "t" * 51}, ["query", "tag"], "at most 50 characters"),
    ({"lubricant": "\x00"}, ["query", "lubricant"], "control or format character U+0000"),
])
def test_search_parameters_are_bounded_naming_the_parameter(lab, query, loc, words):
    r = lab.client.get("/api/runs", headers=lab.token("vera"), params=query)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == loc
    assert words in error["msg"], error["msg"]
