"""The Commissioning tab in headless Chromium against a `tribo serve --pace fast` of its own:
the nominal model said so, the commissioning run started from the page (after a
confirmation), its plots drawn with data (Figs. 9, 10, 4 and the root loci of Figs. 6-7),
the version it produced compared with the active model, and activated after a
confirmation. Every wait is for a state of the page or the server, never for a time."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from tests.liveserver import LiveServer
from tests.web.test_dashboard import open_dashboard
from tribo.controller.sim.rig_file import exact_parameters

RUN_MS = 120_000  # the commissioning is about 15 s of rig time, unpaced here


@pytest.fixture(scope="module")
def fast_server(tmp_path_factory):
    server = LiveServer(tmp_path_factory.mktemp("console"), pace="fast")
    yield server
    server.stop()


def points(page, selector: str) -> list[int]:
    return page.eval_on_selector_all(selector, "ns => ns.map(n => Number(n.dataset.points))")


def test_commission_from_the_page_see_the_plots_and_activate(page, fast_server):
    open_dashboard(page, fast_server, "#/commissioning")
    state = page.locator("#model-state")
    expect(state).to_have_attribute("data-source", "nominal")
    assert "Not commissioned" in state.inner_text()
    pill = page.locator("#hdr-model")  # every tab's header says it too
    expect(pill).to_have_text("model: nominal (not commissioned)")
    # the root loci of the nominal model are drawn before anything is measured
    page.wait_for_function("() => Number(document.querySelector('#fig6').dataset.points) > 0")
    assert all(n > 100 for n in points(page, "#fig6, #fig7"))

    page.once("dialog", lambda d: d.accept())
    page.click("#commission-run")
    version_row = page.locator("#model-versions tr[data-version-id]")
    version_row.first.wait_for(timeout=RUN_MS)
    runs = fast_server.api("GET", "/api/runs").json()["items"]
    assert runs[0]["status"] == "completed" and runs[0]["recipe_name"] == "commissioning"
    expect(page.locator("#commission-status")).to_contain_text("completed")

    # Fig. 9 (curves with fits, friction torque) and Fig. 10 (delay) for both drives, Fig. 4
    plots = page.locator("#identification-plots .xy-host")
    expect(plots).to_have_count(7)
    drawn = points(page, "#identification-plots .xy-host")
    assert min(drawn) >= 4, drawn
    titles = page.eval_on_selector_all("#identification-plots .xy-host",
                                       "ns => ns.map(n => n.dataset.plot)")
    assert sum("starting and stopping" in t for t in titles) == 2
    assert sum("initial delay" in t for t in titles) == 2
    assert any(t.startswith("loading curve: c = ") for t in titles)

    # identified against the active (nominal) model, side by side
    version = fast_server.api("GET", "/api/rig/models").json()["items"][0]
    cell = page.locator('#model-compare [data-selected="disk.inertia_kgm2"]')
    j_d = version["parameters"]["disk"]["inertia_kgm2"]
    assert float(cell.inner_text()) == pytest.approx(j_d, rel=1e-3)

    page.once("dialog", lambda d: d.accept())
    page.click("#model-activate")
    expect(state).to_have_attribute("data-source", "identified")
    expect(state).to_contain_text(f"rig-model version {version['id']}")
    active = fast_server.api("GET", "/api/rig/model").json()
    assert (active["version_id"], active["source"]) == (version["id"], "identified")
    expect(page.locator("#model-activate")).to_be_disabled()  # the active one is selected
    expect(pill).to_have_text(f"model: version {version['id']}")


def _store_versions(server, *disk_inertias_kgm2: float) -> list[int]:
    """Versions of the server's current rig written into its database (as a commissioning
    run stores them), not active; their disk inertias as given."""
    from tribo.controller.sim.rig_file import load_rig
    from tribo.server.console.rig_model import rig_key
    from tribo.server.storage import Store

    store = Store(f"sqlite:///{server.log_path.parent / 'tribo.db'}")
    rig = load_rig(server.api("GET", "/api/rig").json()["rig"])
    ids = []
    for j in disk_inertias_kgm2:
        body = exact_parameters(rig).model_dump(mode="json")
        body["disk"]["inertia_kgm2"] = j
        ids.append(store.create_model_version(rig_key(rig), None, body, {"note": "test"})["id"])
    return ids


def test_a_rig_change_shows_the_new_rigs_versions_though_both_are_nominal(page, live_server):
    """Versions of rig A, none active (nominal); the rig changed to B (nominal too): the
    tab lists B's versions (none), not A's, though the active version id stayed null."""
    _store_versions(live_server, 9e-3)
    open_dashboard(page, live_server, "#/commissioning")
    count = page.locator("#versions-count")
    expect(count).to_have_text("1 on this rig")
    expect(page.locator("#model-state")).to_have_attribute("data-source", "nominal")
    try:
        r = live_server.api("PUT", "/api/rig/config", json={"disk": {"track_radius_m": 0.05}})
        assert r.status_code == 200, r.text
        expect(count).to_have_text("0 on this rig", timeout=30_000)
        expect(page.locator("#model-versions")).to_contain_text("no versions yet")
    finally:
        assert live_server.api("PUT", "/api/rig/config", json={}).status_code == 200
    expect(count).to_have_text("1 on this rig", timeout=30_000)


def test_a_late_answer_for_an_earlier_selection_never_overwrites_the_current(page,
                                                                            live_server):
    """Version 1's detail held back until version 2 is selected and drawn: when it comes,
    the comparison still shows version 2 (its disk inertia), titled version 2."""
    first, second = _store_versions(live_server, 7e-3, 1.1e-2)
    open_dashboard(page, live_server, "#/commissioning")
    page.locator(f'#model-versions tr[data-version-id="{second}"]').wait_for()
    page.evaluate("""(held) => {
      const fetch0 = window.fetch;
      window.fetch = (url, init) => {
        if (String(url).endsWith(`/api/rig/models/${held}`) && !window.__release) {
          return new Promise((resolve) => { window.__release = () => resolve(fetch0(url, init)); });
        }
        return fetch0(url, init);
      };
    }""", first)
    view = "window.tribo.commissioning"
    page.click(f'#model-versions tr[data-version-id="{first}"]')
    page.wait_for_function("() => typeof window.__release === 'function'")
    page.evaluate(f"() => {{ window.__first = {view}.selecting; }}")
    page.click(f'#model-versions tr[data-version-id="{second}"]')
    page.evaluate(f"() => {view}.selecting")  # version 2 drawn
    cell = page.locator('#model-compare [data-selected="disk.inertia_kgm2"]')
    assert float(cell.inner_text()) == pytest.approx(1.1e-2)
    page.evaluate("async () => { window.__release(); await window.__first; }")  # 1 answers
    assert float(cell.inner_text()) == pytest.approx(1.1e-2)
    assert page.inner_text("#selected-title") == f"version {second}"
