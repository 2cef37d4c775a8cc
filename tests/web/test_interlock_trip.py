"""An interlock trip in the dashboard (headless Chromium) against a real `tribo serve --pace
5` of its own: a fault injected into the simulated rig during a run (POST /api/sim/faults)
trips the load cell's saturation interlock; the latch banner names the interlock, what it
measured, what the safe stop did and what to do, the header's pill says which tripped, the
Rig tab's Interlocks panel marks it; Reset, enabled once the rig is safe, releases it and
the console takes a new run. Every wait is for a state of the page or the server."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from tests.web.test_dashboard import SCREENSHOTS, open_dashboard, wait_run

pytestmark = pytest.mark.usefixtures("no_page_errors")  # a script error fails

TIMEOUT_MS = 60_000
SPIN = {"name": "spin", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 100, "duration_s": 600}]}
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 0.5},
                                    {"type": "lift_off"}]}
SATURATED = {"type": "load_cell_saturated", "at_s": 0, "duration_s": 0.3}


def test_an_injected_fault_trips_shows_and_is_reset(page, live_server):
    open_dashboard(page, live_server)
    pill = page.locator("#hdr-interlock")
    expect(pill).to_have_text("interlock: clear")
    run_id = live_server.api("POST", "/api/runs", json={"recipe": SPIN}).json()["id"]
    page.wait_for_function(f"() => window.tribo.state.run?.id === {run_id} && "
                           "window.tribo.state.currentStep >= 1", timeout=TIMEOUT_MS)

    r = live_server.api("POST", "/api/sim/faults", json={"faults": [SATURATED]})
    assert r.status_code == 200, r.text

    banner = page.locator("#estop-banner")
    expect(banner).to_have_attribute("data-kind", "interlock", timeout=TIMEOUT_MS)
    expect(page.locator("#trip-detail")).to_be_visible()
    assert wait_run(live_server, run_id, {"failed"})["status"] == "failed"
    state = live_server.api("GET", "/api/interlocks").json()
    trip = state["trip"]
    assert trip["name"] == "load_cell_saturated" and trip["run_id"] == run_id
    raw = trip["values"]["raw_n"]
    text = banner.inner_text()
    assert text.startswith("INTERLOCK TRIP LATCHED since "), text
    assert f"— {trip['title']} · run {run_id} stopped" in text
    assert page.inner_text("#trip-title") == f"{trip['title']}:"
    # its message with the reading's value, and the values themselves
    assert page.inner_text("#trip-message") == trip["message"]
    assert f"read {raw:.1f} N raw" in text
    assert f"raw {raw:g} N" in page.inner_text("#trip-values")
    assert trip["safe_path"] in page.inner_text("#trip-safe")
    assert "load cell" in page.inner_text("#trip-safe")  # done without it
    assert page.inner_text("#trip-todo") == trip["what_to_do"]
    expect(pill).to_have_text("interlock: load_cell_saturated tripped")
    expect(pill).to_have_attribute("data-state", "tripped")
    # the views move down by the banner's height: nothing under it
    banner_box = banner.bounding_box()
    main_box = page.locator("main").bounding_box()
    assert main_box["y"] >= banner_box["y"] + banner_box["height"] - 0.5
    assert page.is_disabled("#rc-queue-paste")
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "interlock_trip_banner.png"))

    # the Rig tab: the banner too, and the Interlocks panel marks the trip
    page.click('#tabs a[data-tab="rig"]')
    expect(banner).to_be_visible()
    row = page.locator('#interlocks tr[data-interlock="load_cell_saturated"]')
    expect(row).to_have_attribute("data-state", "tripped", timeout=TIMEOUT_MS)
    limit = next(i for i in state["interlocks"] if i["name"] == "load_cell_saturated")["limit"]
    assert page.inner_text('[data-limit="load_cell_saturated"]').startswith(f"{limit:g}")
    normal = page.locator('#interlocks tr[data-interlock="normal_force"]')
    assert normal.get_attribute("data-state") == "clear"
    assert page.inner_text('[data-limit="normal_force"]') == "1800 N"
    assert page.inner_text('[data-value="normal_force"]').endswith(" N")
    page.screenshot(path=str(SCREENSHOTS / "interlock_trip_rig_tab.png"))
    page.click('#tabs a[data-tab="live"]')

    # Reset once the rig is safe (the fault is over, the specimen lifted, the disk stopped)
    reset = page.locator("#estop-reset")
    expect(reset).to_be_enabled(timeout=TIMEOUT_MS)
    reset.click()
    expect(banner).to_be_hidden()
    expect(pill).to_have_text("interlock: clear")
    assert live_server.api("GET", "/api/estop").json()["latched"] is False
    cleared = live_server.api("GET", "/api/interlocks").json()
    assert cleared["trip"] is None and all(i["state"] == "clear" for i in cleared["interlocks"])
    rig = live_server.api("GET", "/api/rig").json()
    assert (rig["control_state"], rig["active_run_id"]) == ("idle", None)
    expect(page.locator("#rc-queue-paste")).to_be_enabled()

    # and it takes a new run, which runs to its end
    again = live_server.api("POST", "/api/runs", json={"recipe": SHORT})
    assert again.status_code == 201, again.text
    done = wait_run(live_server, again.json()["id"], {"completed", "failed", "aborted"})
    assert done["status"] == "completed", done["reason"]
    expect(pill).to_have_text("interlock: clear")


def test_the_rig_forms_faults_are_shown_and_kept(page, live_server):
    """The rig file's faults (simulation only): read-only JSON on the Rig tab, kept as they
    are when another field is applied."""
    faults = [{"type": "disk_jam", "at_s": 1e5, "duration_s": 1.0, "torque_nm": 5.0}]
    assert live_server.api("PUT", "/api/rig/config", json={"faults": faults}).status_code == 200
    try:
        open_dashboard(page, live_server, "#/rig")
        shown = page.locator('[data-json="faults"]')
        expect(shown).to_contain_text('"disk_jam"')
        box = page.locator('fieldset[data-kind=simulation] [data-field="faults"]')
        expect(box).to_have_attribute("data-differs", "true")
        assert page.locator('[data-input^="faults"]').count() == 0  # read-only
        path = "disk.track_radius_m"
        page.fill(f'[data-input="{path}"]', "0.05")
        apply = page.locator("#rig-apply")
        expect(apply).to_be_enabled()
        apply.click()
        assert page.locator('#rig-confirm [data-change="faults"]').count() == 0
        page.click("#rig-confirm-apply")
        expect(page.locator(f'[data-param="{path}"]')).to_have_text("0.05", timeout=TIMEOUT_MS)
        rig = live_server.api("GET", "/api/rig").json()["rig"]
        assert rig["disk"]["track_radius_m"] == 0.05 and rig["faults"] == faults
        expect(shown).to_contain_text('"disk_jam"')
    finally:
        assert live_server.api("PUT", "/api/rig/config", json={}).status_code == 200


@pytest.fixture(autouse=True)
def _no_faults_left(live_server):
    yield
    live_server.api("DELETE", "/api/sim/faults")
