"""The 3D rig view in headless Chromium: viser's client, served and connected through the
console's own port (`/viser/`), both opened directly and embedded the way the dashboard
embeds it (`<iframe id="rig-view" src="/viser/">`). The connection is checked on the
server side: `GET /api/rig-view` counts the relayed WebSockets and the viser clients (a
viser client counts once its canvas is up and has sent its camera)."""

from __future__ import annotations

from tests import waiting

TIMEOUT_S = 60.0


def rig_view(live_server) -> dict:
    r = live_server.api("GET", "/api/rig-view")
    assert r.status_code == 200, r.text
    return r.json()


def wait_for(live_server, predicate, what: str) -> dict:
    return waiting.wait_for(f"{what} (/api/rig-view)", lambda: rig_view(live_server), predicate,
                            TIMEOUT_S, interval_s=0.2)


def test_viser_page_connects_through_the_relay(live_server, page):
    before = rig_view(live_server)
    assert before["port"] != live_server.port  # viser's own port stays internal
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))

    response = page.goto(f"{live_server.url}/viser/")
    assert response is not None and response.ok
    assert page.url == f"{live_server.url}/viser/"
    page.wait_for_selector("canvas", state="attached", timeout=TIMEOUT_S * 1000)
    info = wait_for(live_server, lambda i: i["clients"] >= 1 and i["relay_connections"] >= 1
                    and i["relay_connections_total"] > before["relay_connections_total"],
                    "the viser client connected through the relay")
    # the view is being fed from the ring (its rate is a benchmark figure, not a test's)
    assert info["running"] and info["updates"] > 0
    assert not errors, errors

    page.goto("about:blank")  # leaving the page closes both sides of the relay
    wait_for(live_server, lambda i: i["relay_connections"] == 0 and i["clients"] == 0,
             "the relayed connection closed with the page")


def test_embedded_view_connects_through_the_relay(live_server, page):
    before = rig_view(live_server)["relay_connections_total"]
    page.goto(f"{live_server.url}/api/health")  # a page on the console's origin
    page.set_content('<iframe id="rig-view" src="/viser/" width="800" height="500"></iframe>')
    frame = page.frame_locator("#rig-view")
    frame.locator("canvas").first.wait_for(state="attached", timeout=TIMEOUT_S * 1000)
    wait_for(live_server, lambda i: i["clients"] >= 1 and i["relay_connections"] >= 1
             and i["relay_connections_total"] > before,
             "the embedded viser client connected through the relay")


def test_escape_inside_the_embedded_view_triggers_the_emergency_stop(live_server, page):
    """After a click in the 3D view the keyboard focus is in its iframe: Escape must still
    stop the rig."""
    page.goto(f"{live_server.url}/?view3d=1", wait_until="commit")
    page.wait_for_function("() => window.tribo && window.tribo.ready === true",
                           timeout=TIMEOUT_S * 1000)
    page.frame_locator("#rig-view").locator("canvas").first.wait_for(
        state="attached", timeout=TIMEOUT_S * 1000)
    page.wait_for_function("() => document.querySelector('#rig-view').contentDocument"
                           "?.readyState === 'complete'", timeout=TIMEOUT_S * 1000)
    box = page.locator("#rig-view").bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] - 20)
    assert page.evaluate("() => document.activeElement.id") == "rig-view"
    assert page.evaluate("() => window.tribo.estop.count") == 0
    page.keyboard.press("Escape")
    page.wait_for_function("() => window.tribo.estop.last !== null", timeout=30_000)
    last = page.evaluate("() => window.tribo.estop")
    assert last["count"] == 1 and last["last"]["source"] == "Esc key", last
    assert page.get_attribute("#estop-result", "data-state") == "accepted"
