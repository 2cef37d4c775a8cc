"""The emergency-stop latch, the paged run history, invalid saved recipes and lost samples
in the dashboard (headless Chromium), against a console of their own: `tribo serve
--pace 2` on a rig whose specimen starts, and is lifted back to, 50 mm above the disk.
Lifting it takes 9 s of rig time (4.5 s of wall time), so the safe stop after an E-STOP
is long enough for the page to show, and the server to refuse, a reset before it is over.
"""

from __future__ import annotations

import re

import pytest

from tests.liveserver import LiveServer
from tests.waiting import wait_for
from tests.web.test_dashboard import open_dashboard, wait_run

RIG = {"vertical": {"initial_gap_mm": 50, "lift_height_mm": 50}}
LONG = {"name": "long-spin", "steps": [{"type": "touchdown", "force_n": 150},
                                       {"type": "disk_speed", "rpm": 100, "duration_s": 600}]}
HOLD = {"name": "hold", "steps": [{"type": "hold", "duration_s": 600}]}
TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv = LiveServer(tmp_path_factory.mktemp("latch"), pace="2")
    try:
        r = srv.api("PUT", "/api/rig/config", json=RIG)
        assert r.status_code == 200, r.text
        yield srv
    finally:
        srv.stop()


def wait_state(server, path: str, predicate, what: str) -> dict:
    """The server's state, polled until `predicate` holds."""
    return wait_for(what, lambda: server.api("GET", path).json(), predicate, TIMEOUT_S,
                    interval_s=0.1)


def banner_hidden(page) -> bool:
    return page.evaluate("() => document.querySelector('#estop-banner').hidden")


def test_latch_banner_until_an_explicit_reset(page, server):
    open_dashboard(page, server)
    assert banner_hidden(page) and page.get_attribute("body", "data-latched") in (None, "false")
    active = server.api("POST", "/api/runs", json={"recipe": LONG}).json()["id"]
    queued = server.api("POST", "/api/runs", json={"recipe": LONG}).json()["id"]
    page.wait_for_function(f"() => window.tribo.state.run?.id === {active} && "
                           "window.tribo.state.currentStep >= 1", timeout=TIMEOUT_S * 1000)

    page.click("#estop")
    # latched at once; not resettable while the safe stop lifts the specimen (seconds)
    page.wait_for_function("() => { const e = window.tribo.state.estop; return e.latched && "
                           "e.since && !e.resettable && "
                           "!document.querySelector('#estop-banner').hidden; }")
    assert page.is_disabled("#estop-reset")
    # the server refuses a reset before the rig is safe, and the page says why (the
    # button's handler called directly: a click that raced the state)
    page.evaluate("() => window.tribo.control.resetEstop()")
    refused = page.locator('#estop-result[data-state="reset-refused"]')
    refused.wait_for()
    assert "refused: not reset: " in refused.inner_text()
    latch = server.api("GET", "/api/estop").json()
    assert latch["latched"] and latch["run_id"] == active and latch["reason"] == "emergency stop"
    assert not banner_hidden(page)
    # the local date and time (a time always carries its date)
    since = page.evaluate("""s => { const d = new Date(s); const p = (n) => String(n)
        .padStart(2, '0'); return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} `
        + `${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`; }""", latch["since"])
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d", since)
    text = page.inner_text("#estop-banner-text")
    assert text.startswith(f"EMERGENCY STOP LATCHED since {since} — emergency stop"), text
    assert f"run {active} stopped" in text
    assert server.api("GET", f"/api/runs/{queued}").json()["status"] == "aborted"

    # queueing disabled while latched, and said why; the server refuses too
    assert page.is_disabled("#rc-queue-paste") and page.is_disabled("#rc-queue-saved")
    assert page.locator("#rc-latched").is_visible()
    assert "latched" in page.get_attribute("#rc-queue-paste", "title")
    refused_run = server.api("POST", "/api/runs", json={"recipe": LONG})
    assert refused_run.status_code == 409 and "latched" in refused_run.json()["detail"]
    # the banner is on every tab
    for tab in ("recipes", "runs", "rig"):
        page.click(f'#tabs a[data-tab="{tab}"]')
        assert page.locator("#estop-banner").is_visible(), tab
    assert page.is_disabled("#ed-queue")
    page.wait_for_function("() => document.querySelector('[data-rig=\"estop\"]')"
                           "?.textContent.startsWith('emergency stop since')")  # next rig poll
    page.click('#tabs a[data-tab="live"]')

    # the safe stop over: Reset enabled, the latch still holding (never released by itself)
    page.wait_for_function("() => !document.querySelector('#estop-reset').disabled",
                           timeout=TIMEOUT_S * 1000)
    assert server.api("GET", f"/api/runs/{active}").json()["status"] == "aborted"
    polls = page.evaluate("() => window.tribo.state.polls")
    page.wait_for_function(f"() => window.tribo.state.polls >= {polls + 3}")
    assert not banner_hidden(page) and server.api("GET", "/api/estop").json()["latched"]
    assert "safe state" in page.inner_text("#estop-banner-state")

    page.click("#estop-reset")
    page.wait_for_function("() => document.querySelector('#estop-banner').hidden")
    assert page.get_attribute("#estop-result", "data-state") == "reset"
    released = server.api("GET", "/api/estop").json()
    receipts = released.pop("receipts")
    assert released == {
        "latched": False, "reason": None, "since": None, "run_id": None, "resettable": False,
        "reset_refusal": None}
    # the reset keeps the stop's receipt: sent, then taken by the control loop
    assert receipts and receipts[-1]["sent_s"] <= receipts[-1]["received_s"]
    assert page.is_enabled("#rc-queue-paste") and page.locator("#rc-latched").is_hidden()
    # stays released over the next reports
    polls = page.evaluate("() => window.tribo.state.polls")
    page.wait_for_function(f"() => window.tribo.state.polls >= {polls + 2}")
    assert banner_hidden(page)
    # a second reset: nothing is latched, the server's 409 shown
    page.evaluate("() => window.tribo.control.resetEstop()")
    refused.wait_for()
    assert "the emergency stop is not latched" in refused.inner_text()

    # the Rig tab lists the console's events, newest first
    page.click('#tabs a[data-tab="rig"]')
    page.wait_for_selector('#console-events tr[data-kind="estop_reset"]')
    events = server.api("GET", "/api/events?limit=6").json()
    kinds = page.eval_on_selector_all("#console-events tr[data-kind]",
                                      "rows => rows.map(r => r.dataset.kind)")
    assert kinds == [e["kind"] for e in events["items"]] and kinds[:2] == ["estop_reset", "estop"]
    assert page.inner_text("#events-count") == f"{events['total']} in all"


def make_runs(server, n: int) -> list[int]:
    """n runs, cheaply: queued, then cleared by an E-STOP (the first, started, aborted by
    it); the latch reset once the rig is safe."""
    ids = [server.api("POST", "/api/runs", json={"recipe": HOLD}).json()["id"]
           for _ in range(n)]
    server.api("POST", "/api/estop")
    for run_id in ids:
        assert wait_run(server, run_id, {"aborted"})["status"] == "aborted"
    wait_state(server, "/api/estop", lambda e: e["resettable"], "the rig's safe state")
    assert server.api("POST", "/api/estop/reset").status_code == 200
    return ids


def shown_ids(page) -> list[int]:
    return page.eval_on_selector_all("#runs-table tr[data-run-id]",
                                     "rows => rows.map(r => Number(r.dataset.runId))")


def test_history_pages(page, server):
    make_runs(server, 23)
    total = server.api("GET", "/api/runs?limit=1").json()["total"]
    assert total >= 23
    open_dashboard(page, server, "#/runs")
    page.wait_for_function(f"() => window.tribo.runs.total === {total}")
    assert page.inner_text("#runs-count") == f"{total} runs"
    assert page.is_disabled("#runs-prev")

    page.select_option("#runs-limit", "10")
    pages = -(-total // 10)
    for n in range(pages):
        expected = server.api("GET", f"/api/runs?limit=10&offset={10 * n}").json()
        page.wait_for_function(f"() => window.tribo.runs.limit === 10 && "
                               f"window.tribo.runs.offset === {10 * n}")
        assert shown_ids(page) == [r["id"] for r in expected["items"]]  # newest first
        shown = len(expected["items"])
        assert page.inner_text("#runs-range") == f"{10 * n + 1}–{10 * n + shown} of {total}"
        assert page.is_disabled("#runs-prev") == (n == 0)
        assert page.is_disabled("#runs-next") == (n == pages - 1)
        if n < pages - 1:
            page.click("#runs-next")
    assert len(shown_ids(page)) == total - 10 * (pages - 1)
    page.click("#runs-prev")
    page.wait_for_function(f"() => window.tribo.runs.offset === {10 * (pages - 2)}")
    assert len(shown_ids(page)) == 10

    # the status filter: counted over all pages, back to the first
    completed = server.api("GET", "/api/runs?status=completed").json()["total"]
    page.select_option("#runs-filter", "aborted")
    aborted = server.api("GET", "/api/runs?status=aborted&limit=10").json()
    assert aborted["total"] == total - completed
    page.wait_for_function("() => window.tribo.runs.status === 'aborted' && "
                           "window.tribo.runs.offset === 0")
    assert page.inner_text("#runs-count") == f"{aborted['total']} runs"
    assert shown_ids(page) == [r["id"] for r in aborted["items"]]
    statuses = page.eval_on_selector_all("#runs-table tr[data-run-id]",
                                         "rows => rows.map(r => r.dataset.status)")
    assert statuses == ["aborted"] * len(aborted["items"])


def test_invalid_saved_recipe_is_marked_and_not_queued(page, server):
    heavy = dict(LONG, name="heavy-1500N", steps=[{"type": "touchdown", "force_n": 1500}])
    heavy_id = server.api("POST", "/api/recipes", json=heavy).json()["id"]
    light_id = server.api("POST", "/api/recipes", json=dict(heavy, name="light-100N", steps=[
        {"type": "touchdown", "force_n": 100}])).json()["id"]
    # a smaller load cell: the saved 1500 N recipe is no longer valid on this rig
    smaller = {**RIG, "load_cell": {"normal_range_n": 1000}}
    assert server.api("PUT", "/api/rig/config", json=smaller).status_code == 200
    try:
        listed = {r["id"]: r for r in server.api("GET", "/api/recipes").json()}
        assert listed[heavy_id]["valid"] is False and listed[light_id]["valid"] is True
        assert listed[heavy_id]["estimated_duration_s"] is None
        error = listed[heavy_id]["errors"][0]
        assert error["loc"] == ["steps", 0, "force_n"] and "1000 N" in error["msg"]
        first = f"steps.0.force_n: {error['msg']}"

        open_dashboard(page, server, "#/recipes")
        item = page.locator(f'#ed-list li[data-recipe-id="{heavy_id}"]')
        item.wait_for()
        assert item.get_attribute("data-valid") == "false"
        assert first in item.get_attribute("title") and error["msg"] in item.inner_text()
        assert "invalid" in item.inner_text()
        assert page.get_attribute(f'#ed-list li[data-recipe-id="{light_id}"]',
                                  "data-valid") == "true"

        # the queue picker: shown with its error, not selectable, not queued
        page.click('#tabs a[data-tab="live"]')
        option = page.locator(f'#rc-recipe option[value="{heavy_id}"]')
        option.wait_for(state="attached")
        assert option.is_disabled() and error["msg"] in option.inner_text()
        assert first in option.get_attribute("title")
        assert page.input_value("#rc-recipe") == str(light_id)
        assert page.is_enabled("#rc-queue-saved")
        runs = server.api("GET", "/api/runs?limit=1").json()["total"]
        page.evaluate(f"""() => {{ const s = document.querySelector('#rc-recipe');
            s.value = '{heavy_id}'; s.dispatchEvent(new Event('change')); }}""")
        assert page.is_disabled("#rc-queue-saved")
        assert page.evaluate("() => window.tribo.control.queueSaved()") is None
        assert error["msg"] in page.inner_text("#rc-result")
        assert server.api("GET", "/api/runs?limit=1").json()["total"] == runs
    finally:
        assert server.api("PUT", "/api/rig/config", json=RIG).status_code == 200


def test_lost_samples_are_a_visible_warning(page, server):
    run_id = server.api("POST", "/api/runs", json={"recipe": HOLD}).json()["id"]
    wait_state(server, f"/api/runs/{run_id}", lambda r: r["status"] == "running",
               "the run started")
    server.api("POST", f"/api/runs/{run_id}/abort")
    run = wait_run(server, run_id, {"aborted"})
    assert run["samples_lost"] == 0
    open_dashboard(page, server, f"#/runs/{run_id}")
    page.wait_for_function("() => document.querySelector('#view-run').dataset.loaded === 'true'")
    assert page.inner_text('#run-info dd[data-key="samples lost"]') == "0"
    assert page.locator("#run-warning").is_hidden()

    # a store that fell behind: the run as the server would then describe it (the count
    # replaced in its real answer; a recorder cannot be made to lose samples on demand)
    def lossy(route):
        body = route.fetch().json()
        route.fulfill(json={**body, "samples_lost": 37})

    page.route(lambda url: url.endswith(f"/api/runs/{run_id}"), lossy)
    page.reload(wait_until="commit")
    page.wait_for_function("() => window.tribo?.ready && "
                           "document.querySelector('#view-run').dataset.loaded === 'true'")
    warning = page.locator("#run-warning")
    assert warning.is_visible() and "37 samples were not stored" in warning.inner_text()
    assert page.inner_text('#run-info dd[data-key="samples lost"]') == "37"
