"""Faults you can see, in the dashboard (headless Chromium) against a real `tribo serve
--pace 5` of its own: a simulated io_timeout without a duration trips rig_io and outlives
its run; the Simulated faults panel lists it on the idle rig, the latest values are dimmed
as stale while the rig does not answer, the disabled Reset's tooltip is the server's own
reason; Clear ends the fault (the values are live again; the specimen may be left pressed:
the rig_io trip switched the drives off where they were), and Recover (admin) gets the
simulated rig out of the latch. Then the run page shows the run's loop timing as its
summary kept it. Every wait is for a state of the page or the server."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from tests.web.test_dashboard import SCREENSHOTS, open_dashboard, wait_run

pytestmark = pytest.mark.usefixtures("no_page_errors")  # a script error fails

TIMEOUT_MS = 60_000
SPIN = {"name": "spin", "steps": [{"type": "touchdown", "force_n": 150},
                                  {"type": "disk_speed", "rpm": 100, "duration_s": 600}]}
SILENT = {"type": "io_timeout", "at_s": 0}  # no duration: to the run's end, and after it


def test_a_fault_outliving_its_run_is_shown_cleared_and_recovered(page, live_server):
    open_dashboard(page, live_server)
    panel = page.locator("#sim-faults")
    expect(panel).to_be_visible(timeout=TIMEOUT_MS)  # a simulated console
    run_id = live_server.api("POST", "/api/runs", json={"recipe": SPIN}).json()["id"]
    page.wait_for_function(f"() => window.tribo.state.run?.id === {run_id} && "
                           "window.tribo.state.currentStep >= 1", timeout=TIMEOUT_MS)
    r = live_server.api("POST", "/api/sim/faults", json={"faults": [SILENT]})
    assert r.status_code == 200, r.text
    assert wait_run(live_server, run_id, {"failed"})["status"] == "failed"

    # the fault outlived its run: listed on the idle rig, still active
    row = page.locator('#sim-faults-table tr[data-type="io_timeout"]')
    expect(row).to_have_attribute("data-scope", "idle_rig", timeout=TIMEOUT_MS)
    expect(row).to_have_attribute("data-state", "active")
    expect(row).to_contain_text("idle rig (outlived its run)")
    # the rig does not answer: its last readings are dimmed, saying why
    expect(page.locator("body")).to_have_attribute("data-link", "down", timeout=TIMEOUT_MS)
    expect(page.locator("#latest-stale")).to_contain_text("stale: the rig is not answering")
    expect(page.locator("#latest-stale")).to_contain_text("rig I/O: no reply for 25 periods")
    assert float(page.evaluate("getComputedStyle(document.querySelector('#latest')).opacity")
                 ) == pytest.approx(0.4)
    # Reset is disabled, its tooltip the server's own reason
    e = live_server.api("GET", "/api/estop").json()
    assert e["latched"] and not e["resettable"]
    assert e["reset_refusal"] == ("not reset: the rig I/O reports: rig I/O: no reply for 25 "
                                  "periods")
    expect(page.locator("#estop-reset")).to_be_disabled()
    page.wait_for_function("r => document.querySelector('#estop-reset').title === "
                           "`not yet: ${r}`", arg=e["reset_refusal"], timeout=TIMEOUT_MS)
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "sim_fault_outlived_its_run.png"))

    # Clear: the fault ends, the rig answers again, the values are live
    page.click("#sim-faults-clear")
    expect(row).to_have_attribute("data-state", "ended", timeout=TIMEOUT_MS)
    expect(page.locator("#sim-faults-result")).to_contain_text("every fault ended")
    expect(page.locator("body")).to_have_attribute("data-link", "up", timeout=TIMEOUT_MS)
    expect(page.locator("#latest-stale")).to_be_hidden()
    # the rig_io trip switched the drives off where they were: the specimen may be left
    # pressed (the cell reads the force it holds); the tooltip follows the server either way
    page.wait_for_function(
        "() => { const t = document.querySelector('#estop-reset').title; "
        "return t === 'release the latch (starts nothing)' || "
        "/^not yet: not reset: the specimen is not lifted: the load cell reads /.test(t); }",
        timeout=TIMEOUT_MS)
    e = live_server.api("GET", "/api/estop").json()
    if e["resettable"]:
        expect(page.locator("#estop-reset")).to_be_enabled()
    else:
        assert e["reset_refusal"].startswith("not reset: the specimen is not lifted")
        expect(page.locator("#estop-reset")).to_be_disabled()

    # Recover (admin: the local mode's) restarts the idle simulated rig and resets the
    # latch (the fault already ended: none left to clear)
    page.once("dialog", lambda d: d.accept())
    page.click("#sim-recover")
    expect(page.locator("#sim-faults-result")).to_contain_text(
        "recovered, 0 faults cleared, the interlock trip (rig_io) reset", timeout=TIMEOUT_MS)
    expect(page.locator("#estop-banner")).to_be_hidden(timeout=TIMEOUT_MS)
    assert live_server.api("GET", "/api/estop").json()["latched"] is False
    events = live_server.api("GET", "/api/events").json()["items"]
    assert [e["kind"] for e in events[:2]] == ["sim_recover", "estop_reset"]

    # the run page keeps the run's loop timing, as its summary has it
    run = live_server.api("GET", f"/api/runs/{run_id}").json()
    timing = run["summary"]["loop_timing"]
    assert timing["paced"] is True and timing["period_ms"] == pytest.approx(0.4)  # pace 5
    page.evaluate(f"location.hash = '#/runs/{run_id}'")
    info = page.locator("#run-info")
    expect(info.locator('dd[data-key="missed deadlines"]')).to_have_text(
        str(timing["missed_deadlines"]), timeout=TIMEOUT_MS)
    expect(info.locator('dd[data-key="skipped periods"]')).to_have_text(
        str(timing["skipped_periods"]))
    expect(info.locator('dd[data-key="loop"]')).to_have_text("paced, 0.4 ms periods")
    worst = info.locator('dd[data-key="worst period"]').inner_text()
    assert worst.endswith(" ms") and float(worst[:-3]) == pytest.approx(
        timing["worst_period_ms"], rel=1e-3)
    warning = page.locator("#run-timing-warning")
    if timing["missed_deadlines"] or timing["skipped_periods"]:  # this machine's load says
        expect(warning).to_contain_text(f"missed {timing['missed_deadlines']} deadlines")
    else:
        expect(warning).to_be_hidden()
