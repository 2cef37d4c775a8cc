"""The audit trail: every state-changing action leaves exactly one record naming who did
it, from where and what came of it; runs name who queued and who stopped them; passwords
are never stored or logged in clear."""

from __future__ import annotations

import logging

import pytest

from tests.localclient import ORIGIN
from tests.server.api.lab import LONG, PASSWORDS, SHORT
from tests.server.api.test_rig_models import measured
from tests.waiting import wait_until
from tribo.server.console.rig_model import rig_key


def records(lab, **filters) -> list[dict]:
    r = lab.client.get("/api/audit", params={"limit": 1000, **filters},
                       headers=lab.token("ada"))
    assert r.status_code == 200, r.text
    return r.json()["items"]


def only_new(lab, action: str, before: int) -> dict:
    """The one record of `action` added since there were `before` of them."""
    found = records(lab, action=action)
    assert len(found) == before + 1, found[:3]
    return found[0]


def count(lab, action: str) -> int:
    return len(records(lab, action=action))


def act(lab, action: str, method: str, path: str, who: str, **kw) -> tuple[dict, dict]:
    before = count(lab, action)
    r = lab.client.request(method, path, headers=lab.session(who), **kw)
    assert r.status_code < 400, (action, r.status_code, r.text)
    record = only_new(lab, action, before)
    assert record["actor"] == who and record["via"] == "session", record
    assert record["source"] == "127.0.0.1" and record["status_code"] == r.status_code
    return record, (r.json() if r.content else {})


def test_each_run_action_leaves_one_record_and_the_runs_name_who(lab):
    rec, first = act(lab, "run.queue", "POST", "/api/runs", "otto", json={"recipe": LONG})
    assert rec["target"] == f"run {first['id']}" and rec["detail"]["recipe"] == "long"
    _, second = act(lab, "run.queue", "POST", "/api/runs", "otto", json={"recipe": SHORT})
    lab.wait_status(first["id"], {"running"})
    rec, cancelled = act(lab, "run.cancel", "DELETE", f"/api/runs/{second['id']}", "otto")
    assert rec["target"] == f"run {second['id']}"
    assert cancelled["stopped_by"] == "otto" and "by otto" in cancelled["reason"]
    rec, _ = act(lab, "run.abort", "POST", f"/api/runs/{first['id']}/abort", "otto")
    ended = lab.wait_status(first["id"], {"aborted"})
    assert ended["queued_by"] == "otto" and ended["stopped_by"] == "otto"
    assert ended["reason"] == "aborted by otto"


def test_the_emergency_stop_and_its_reset_are_recorded_with_the_stopped_run(lab):
    _, run = act(lab, "run.queue", "POST", "/api/runs", "otto", json={"recipe": LONG})
    _, queued = act(lab, "run.queue", "POST", "/api/runs", "otto", json={"recipe": SHORT})
    lab.wait_status(run["id"], {"running"})
    before = count(lab, "estop")
    stop = lab.client.post("/api/estop", headers=lab.token("otto"))
    assert stop.status_code == 200
    rec = only_new(lab, "estop", before)
    assert (rec["actor"], rec["via"], rec["token_id"]) == ("otto", "token", rec["token_id"])
    assert rec["token_id"] is not None
    ended = lab.wait_status(run["id"], {"aborted", "failed"})
    assert ended["stopped_by"] == f"otto (token {rec['token_id']})"
    cleared = lab.wait_status(queued["id"], {"aborted"})  # cleared from the queue by it
    assert cleared["stopped_by"] == ended["stopped_by"]
    assert cleared["reason"] == f"queue cleared by the emergency stop by {ended['stopped_by']}"
    wait_until(lambda: lab.client.get("/api/estop", headers=lab.token("vera")).json()
             ["resettable"], 60, "the safe state")
    rec, _ = act(lab, "estop.reset", "POST", "/api/estop/reset", "otto")
    events = lab.client.get("/api/events", headers=lab.token("vera")).json()["items"]
    assert events[0]["message"].endswith("reset by otto")
    assert events[1]["message"].startswith("emergency stop by otto (token")


def test_a_run_that_ends_before_the_stops_bookkeeping_still_names_who_stopped_it(
        lab, monkeypatch):
    """The stop reaches the control process first; on a loaded machine the run can end
    before the console's bookkeeping of the stop takes its lock. It is made to here."""
    console = lab.client.app.state.console
    _, run = act(lab, "run.queue", "POST", "/api/runs", "otto", json={"recipe": LONG})
    lab.wait_status(run["id"], {"running"})
    # the store says running before the console's own view names the run (one thread
    # books both): the stop names the run the console knows to be active
    wait_until(lambda: console.state.active_run_id == run["id"], 60, "the console's active run")
    bookkeeping = console.latch.emergency_stop

    def after_the_run_ended(sent_to, by, wait=True, record=True):
        if not wait:  # the event loop's fast path: leave it to the bookkeeping thread
            return None
        wait_until(lambda: console.store.get_run(run["id"])["status"] != "running", 60,
                   "the stopped run's end")
        return bookkeeping(sent_to, by, wait=wait, record=record)

    monkeypatch.setattr(console.latch, "emergency_stop", after_the_run_ended)
    stop = lab.client.post("/api/estop", headers=lab.token("otto"))
    assert stop.status_code == 200 and stop.json()["stopping_run_id"] == run["id"]
    monkeypatch.undo()
    ended = lab.wait_status(run["id"], {"aborted", "failed"})
    assert ended["stopped_by"].startswith("otto (token ")
    # the stop's console event is stored by its bookkeeping, which may come after the end
    stopped = wait_until(lambda: next((
        e for e in lab.client.get("/api/events", headers=lab.token("vera")).json()["items"]
        if e["kind"] == "estop" and e["run_id"] == run["id"]), None), 60,
        "the stop's console event")
    assert stopped["message"].startswith(f"emergency stop by {ended['stopped_by']}: run "
                                         f"{run['id']} stopped")
    wait_until(lambda: lab.client.get("/api/estop", headers=lab.token("vera")).json()
             ["resettable"], 60, "the safe state")
    act(lab, "estop.reset", "POST", "/api/estop/reset", "otto")


def test_rig_changes_are_recorded_with_their_diff(lab):
    rec, rig = act(lab, "rig.change", "PUT", "/api/rig/config", "ada",
                   json={"suspension": {"fitted": True}})
    assert rec["detail"]["diff"]["suspension.fitted"] == {"from": False, "to": True}
    assert len(rec["detail"]["diff"]) == 1
    rec, _ = act(lab, "rig.change", "PUT", "/api/rig/config", "ada", json={})
    assert rec["detail"]["diff"]["suspension.fitted"] == {"from": True, "to": False}


def test_model_activation_is_recorded(lab):
    console = lab.client.app.state.console
    vid = console.store.create_model_version(rig_key(console.rig_setup.rig), None, measured(),
                                             {"note": "stored by the test"})["id"]
    rec, _ = act(lab, "model.activate", "POST", f"/api/rig/models/{vid}/activate", "ada")
    assert rec["target"] == f"version {vid}"


def test_recipe_create_update_delete_are_recorded(lab):
    rec, saved = act(lab, "recipe.create", "POST", "/api/recipes", "otto",
                     json={**SHORT, "name": "audited"})
    assert rec["target"] == f"recipe {saved['id']}" and rec["detail"]["name"] == "audited"
    changed = {**SHORT, "name": "audited", "steps": [{"type": "lift_off"}]}
    rec, _ = act(lab, "recipe.update", "PUT", f"/api/recipes/{saved['id']}", "otto",
                 json=changed)
    assert "steps" in rec["detail"]["diff"]
    rec, _ = act(lab, "recipe.delete", "DELETE", f"/api/recipes/{saved['id']}", "otto")
    assert rec["detail"]["name"] == "audited"


def test_user_and_token_changes_are_recorded(lab):
    rec, user = act(lab, "user.add", "POST", "/api/users", "ada",
                    json={"name": "temp", "role": "viewer", "password": "temp-password-9"})
    assert rec["target"] == "user temp" and rec["detail"] == {"role": "viewer"}
    rec, token = act(lab, "token.create", "POST", "/api/tokens", "ada",
                     json={"user": "temp", "label": "script"})
    assert rec["target"] == f"token {token['id']}"
    assert token["token"] not in str(records(lab))  # the secret is not in the trail
    rec, _ = act(lab, "token.revoke", "DELETE", f"/api/tokens/{token['id']}", "ada")
    assert rec["target"] == f"token {token['id']}"
    rec, _ = act(lab, "user.remove", "DELETE", "/api/users/temp", "ada")
    assert rec["target"] == "user temp"


def test_failed_logins_are_recorded_with_the_name_tried_and_refusals_too(lab):
    before = count(lab, "login")
    r = lab.client.post("/api/auth/login", json={"name": "mallory", "password": "guess"},
                        headers=ORIGIN)
    assert r.status_code == 401
    rec = only_new(lab, "login", before)
    assert (rec["actor"], rec["via"], rec["status_code"]) == ("mallory", "none", 401)
    # a viewer may stop the rig but not reset it: the reset is refused, and on record
    before = count(lab, "estop.reset")
    assert lab.client.post("/api/estop/reset", headers=lab.session("vera")).status_code == 403
    rec = only_new(lab, "estop.reset", before)
    assert (rec["actor"], rec["status_code"]) == ("vera", 403)
    assert {r["id"] for r in records(lab, refused="true")} >= {rec["id"]}


def test_the_trail_filters_pages_and_is_admin_only(lab):
    for _ in range(3):  # records of its own, whatever ran before
        act(lab, "recipe.validate", "POST", "/api/recipes/validate", "otto", json=SHORT)
    everything = records(lab)
    assert everything == sorted(everything, key=lambda r: -r["id"])
    mine = records(lab, actor="otto")
    assert mine and all(r["actor"] == "otto" for r in mine)
    page = lab.client.get("/api/audit", params={"limit": 2, "offset": 1},
                          headers=lab.token("ada")).json()
    assert page["total"] == len(everything) and [r["id"] for r in page["items"]] == [
        r["id"] for r in everything[1:3]]
    since = everything[0]["at"]
    assert [r["id"] for r in records(lab, since=since)] == [
        r["id"] for r in everything if r["at"] >= since]
    assert lab.client.get("/api/audit", params={"limit": 0}, headers=lab.token("ada")
                          ).status_code == 422
    assert lab.client.get("/api/audit", headers=lab.token("otto")).status_code == 403


def test_passwords_are_never_stored_or_logged_in_clear(lab, caplog):
    caplog.set_level(logging.DEBUG)
    secret = "never-in-clear-77"
    r = lab.client.post("/api/users", json={"name": "pat", "role": "viewer",
                                            "password": secret}, headers=lab.session("ada"))
    assert r.status_code == 201 and secret not in r.text
    for attempt in (secret, "a wrong " + secret):
        lab.client.post("/api/auth/login", json={"name": "pat", "password": attempt},
                        headers=ORIGIN)
    engine = lab.client.app.state.console.store.engine
    import sqlalchemy as sa

    dump = []
    with engine.connect() as conn:
        for table in sa.inspect(engine).get_table_names():
            dump += [str(row) for row in conn.execute(sa.text(f"SELECT * FROM {table}"))]
    text = "\n".join(dump)
    assert "pat" in text and "$argon2id$" in text  # the account is there, hashed
    for password in (secret, *PASSWORDS.values()):
        assert password not in text
        assert password not in caplog.text


@pytest.mark.parametrize("value", ["0.5", "1765800000", "2026-13-01", "yesterday",
                                   "2026-12-15T25:00", "2026-12-15+02:00"])
def test_a_time_filter_must_be_an_iso_8601_date_or_time(lab, value):
    r = lab.client.get("/api/audit", params={"until": value}, headers=lab.token("ada"))
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "until"]


def test_a_date_filter_means_its_midnight_utc(lab):
    assert records(lab, since="2000-01-01") == records(lab)
    assert records(lab, until="2000-01-01") == []
    assert records(lab, since="2999-01-01T00:00:00+02:00") == []
