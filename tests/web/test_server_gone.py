"""When the console is gone the page says so plainly, on every tab, instead of showing stale
values as if they were live: the rig's state is unknown, the control process stops the rig
by itself, the hardware emergency stop is what is left. Against a `tribo serve` of its own,
stopped by the test; every wait is for a state of the page."""

from __future__ import annotations

from playwright.sync_api import expect

from tests.liveserver import LiveServer
from tests.web.test_dashboard import open_dashboard


def test_a_stopped_server_is_said_plainly_and_the_values_marked_stale(page, tmp_path):
    server = LiveServer(tmp_path)
    try:
        open_dashboard(page, server, "#/live")
        expect(page.locator("#conn")).to_have_attribute("data-state", "open")
        banner = page.locator("#server-gone")
        expect(banner).to_be_hidden()
        assert page.evaluate("document.body.dataset.server") == "up"
    finally:
        server.stop()
    expect(banner).to_be_visible(timeout=30_000)
    text = banner.inner_text()
    assert "CONSOLE UNREACHABLE" in text and "state is unknown" in text
    assert "stops the rig by itself within a second" in text
    assert "hardware emergency stop" in text
    assert page.evaluate("document.body.dataset.server") == "gone"
    expect(page.locator("#conn")).to_have_attribute("data-state", "closed")
    page.evaluate("location.hash = '#/rig'")  # on every tab
    expect(banner).to_be_visible()
