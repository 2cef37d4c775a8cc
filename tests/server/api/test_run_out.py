"""A run as the API shows it (server.api.routes.runs.run_out): the store's record by field
name, with its summary typed; an odd stored record is listed, never a 5xx."""

from __future__ import annotations

from tribo.server.storage import Store
from tribo.server.storage.models import ALL_RIGS


def test_stored_summaries_are_shown_typed_and_an_unreadable_one_does_not_break_the_list(
        client, db_url) -> None:
    store = Store(db_url, rig_name="archive")  # another rig's runs: never offered to the loop
    recipe = {"name": "odd records", "steps": [{"type": "force", "force_n": 10,
                                                "duration_s": 1}]}
    good = {"status": "completed", "duration_s": 1.0, "samples": 500,
            "steps": [{"index": 0, "type": "force", "start_s": 0.0, "end_s": 1.0,
                       "figures": {"overshoot_n": 0.5, "settled": True}}],
            "events": [{"t_s": 0.0, "kind": "run_started", "step": 0, "message": "started"}],
            "from_a_later_version": {"x": 1}}
    ids = {}
    for name, summary in (("good", good), ("odd", {"steps": "three"}), ("none", None)):
        run_id = store.create_run(recipe, {}, seed=1)["id"]
        store.set_status(run_id, "running")
        store.set_status(run_id, "completed", summary=summary)
        ids[name] = run_id
    store.close()
    listed = client.get("/api/runs", params={"rig_name": ALL_RIGS})
    assert listed.status_code == 200, listed.text
    by_id = {r["id"]: r for r in listed.json()["items"]}
    assert by_id[ids["good"]]["summary"] == good
    assert by_id[ids["odd"]]["summary"] is None and by_id[ids["none"]]["summary"] is None
    one = client.get(f"/api/runs/{ids['odd']}")
    assert one.status_code == 200 and one.json()["status"] == "completed"
    assert one.json()["recipe_name"] == "odd records" and one.json()["progress"] == 1.0
    assert one.json()["rig_name"] == "archive" and one.json()["step_index"] is None
