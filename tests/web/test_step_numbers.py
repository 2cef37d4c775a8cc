"""Step numbers as people read them: one run of a 3-step recipe shows the same 1-based
number for the same step in the recipe editor, the live header, the active-run list, the
run's events and the Rig tab (the API's index is zero-based)."""

from __future__ import annotations

from tests.web.test_dashboard import open_dashboard, wait_run

THREE = {"name": "three-steps", "steps": [
    {"type": "tare", "duration_s": 0.5},
    {"type": "touchdown", "force_n": 120},
    {"type": "disk_speed", "rpm": 40, "duration_s": 600}]}


def test_the_same_step_has_the_same_number_on_every_view(page, live_server):
    recipe_id = live_server.api("POST", "/api/recipes", json=THREE).json()["id"]
    open_dashboard(page, live_server)
    run_id = live_server.api("POST", "/api/runs", json={"recipe_id": recipe_id}).json()["id"]
    try:
        # the third step (index 2 in the API) is "step 3" everywhere
        page.wait_for_function("() => document.querySelector('#hdr-step').textContent === "
                               "'step 3/3 · disk_speed'", timeout=30_000)
        assert page.get_attribute("#hdr-step", "data-step-index") == "2"
        current = page.locator('#active-steps li.current')
        current.wait_for()
        assert current.get_attribute("data-type") == "disk_speed"
        assert current.locator(".idx").inner_text() == "3"
        numbers = page.eval_on_selector_all("#active-steps li .idx",
                                            "ns => ns.map(n => n.textContent)")
        assert numbers == ["1", "2", "3"]
        events = page.locator("#active-events")
        page.wait_for_function("() => document.querySelector('#active-events').textContent"
                               ".includes('step 3 (disk_speed) started')", timeout=10_000)
        text = events.inner_text()
        assert "step 2 (touchdown) started" in text and "step 2 (touchdown) ended" in text
        assert "step 0" not in text
        api_events = live_server.api("GET", f"/api/runs/{run_id}/events").json()
        started = [e for e in api_events if e["kind"] == "step_started"]
        assert [e["step_index"] for e in started[:3]] == [0, 1, 2]  # the API's: zero-based

        page.evaluate("location.hash = '#/rig'")
        page.wait_for_function("() => document.querySelector('[data-rig=\"current_step\"]')"
                               "?.textContent === 'step 3/3 · disk_speed'", timeout=10_000)

        page.evaluate(f"location.hash = '#/recipes/{recipe_id}'")
        page.wait_for_function(f"() => document.querySelector('#ed-title').textContent === "
                               f"'recipe #{recipe_id}' && document.querySelector("
                               "'#ed-form[data-schema=\"loaded\"] .ed-step[data-index=\"2\"]')",
                               timeout=10_000)
        rows = page.eval_on_selector_all(
            ".ed-step", "rs => rs.map(r => [r.querySelector('.idx').textContent, "
            "r.querySelector('[data-field$=\".type\"]').value])")
        assert rows == [["1", "tare"], ["2", "touchdown"], ["3", "disk_speed"]]
    finally:
        live_server.api("POST", f"/api/runs/{run_id}/abort")
        assert wait_run(live_server, run_id, {"aborted", "failed", "completed"})["status"] \
            == "aborted"
    # the run page: its step records by the same numbers, the safe stop after them
    page.evaluate(f"location.hash = '#/runs/{run_id}'")
    page.wait_for_function("() => document.querySelectorAll('tr.step-row').length >= 4",
                           timeout=30_000)
    shown = page.eval_on_selector_all(
        "tr.step-row", "rs => rs.map(r => [r.dataset.step, r.querySelector('.step-no')"
        ".textContent, r.querySelector('th').textContent])")
    assert [s[:2] for s in shown[:3]] == [["0", "step 1"], ["1", "step 2"], ["2", "step 3"]]
    assert "tare" in shown[0][2] and "touchdown" in shown[1][2] and "disk_speed" in shown[2][2]
    assert shown[3][1] == "safe stop" and "after step 3" in shown[3][2]
