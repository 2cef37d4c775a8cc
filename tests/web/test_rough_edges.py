"""The operator's rough edges a new user tripped over, in headless Chromium against a real
console: tick labels at round values printed as themselves, the live charts keeping a run's
data after it ends or is E-STOPped (and the idle clock not running on from the run's time),
the recipe editor's labels, help, unsaved-edit warning and steady columns, the queue form's
test metadata, the layout at 1280x800 and 1024x768, the 3D view's panel folded."""

from __future__ import annotations

import json

import pytest

from tests.web.test_dashboard import (
    HEADER,
    LONG,
    PANELS,
    SIDE,
    boxes,
    in_viewport,
    no_overlap,
    open_dashboard,
    reset_latch,
    wait_run,
)

SHORT = {"name": "short-spin", "steps": [{"type": "touchdown", "force_n": 100},
                                         {"type": "disk_speed", "rpm": 30, "duration_s": 1.0}]}


@pytest.mark.parametrize("step, decimals", [(2.5, 1), (0.25, 2), (20, 0), (1e-3, 3),
                                            (0.1 + 0.2, 1), (5, 0), (0.5, 1)])
def test_tick_decimals_follow_the_step(page, live_server, step, decimals):
    open_dashboard(page, live_server, "#/rig")
    got = page.evaluate("async (s) => (await import('/app/util.js')).tickDecimals(s)", step)
    assert got == decimals


def test_tick_labels_at_round_values_print_as_themselves(page, live_server):
    open_dashboard(page, live_server)
    # a disk-speed axis with ticks 0, 2.5, 5, 7.5 (it printed 0, 3, 5, 8)
    labels = page.evaluate("() => window.tribo.live.group.panels.map(p => "
                           "p.u.axes[1].values(p.u, [0, 2.5, 5, 7.5], 1, 30, 2.5))")
    assert labels == [["0.0", "2.5", "5.0", "7.5"]] * 5
    x_labels = page.evaluate("() => window.tribo.live.group.panels[3].u.axes[0]"
                             ".values(window.tribo.live.group.panels[3].u, [0, 0.25, 0.5], 0, 70,"
                             " 0.25)")
    assert x_labels == ["0.00 s", "0.25 s", "0.50 s"]
    # the x-y plots (commissioning, comparisons) label their ticks the same way
    texts = page.evaluate("""async () => {
      const {xyPlot} = await import('/app/xyplot.js');
      const host = document.createElement('div');
      xyPlot(host, {title: 't', series: [{label: 'a', x: [0, 1], y: [-3.2, 7.9], color: '#fff'}]});
      return [...host.querySelectorAll('.xy-axes text')].map(t => t.textContent);
    }""")
    for label in ("-2.5", "0.0", "2.5", "5.0", "7.5"):
        assert label in texts, texts
    assert "3" not in texts and "8" not in texts


def _segment(page) -> dict:
    return page.evaluate("() => ({...window.tribo.live.segment, "
                         "points: window.tribo.live.group.panels[0].u.data[0].length, "
                         "lastX: window.tribo.live.group.panels[0].u.data[0].at(-1), "
                         "samples: window.tribo.stats.samples, "
                         "label: document.querySelector('#live-segment').textContent, "
                         "t: document.querySelector('#live-t').textContent})")


def _drawn(page) -> None:
    """Wait until the charts and the clock show the newest kept row: both are redrawn at a
    throttled rate, behind the rows' arrival."""
    page.wait_for_function("() => { const l = window.tribo.live; const t = l.ring.last('t_s'); "
                           "return l.tCell.dataset.latestT === String(t) && "
                           "l.group.panels[0].u.data[0].at(-1) === t; }")


def test_live_charts_keep_a_run_after_it_ends_and_after_an_estop(page, live_server):
    open_dashboard(page, live_server)
    page.wait_for_function("() => window.tribo.stats.samples > 0")
    # a run that completes: its data stays in the charts while the idle rig streams on
    run_id = live_server.api("POST", "/api/runs", json={"recipe": SHORT}).json()["id"]
    run = wait_run(live_server, run_id, {"completed", "failed", "aborted"})
    assert run["status"] == "completed", run["reason"]
    page.wait_for_function(f"() => window.tribo.live.segment.run === {run_id} && "
                           "window.tribo.live.segment.ended", timeout=20_000)
    _drawn(page)
    ended = _segment(page)
    # at pace 5, 500 samples are 0.2 s of wall time: idle rows arrived meanwhile
    page.wait_for_function(f"() => window.tribo.stats.samples > {ended['samples'] + 500} && "
                           "document.querySelector('#live-t').dataset.latestT !== ''")
    later = _segment(page)
    assert later["run"] == run_id and later["ended"] is True
    assert later["points"] == ended["points"] > 500  # nothing idle appended, nothing cleared
    assert later["lastX"] == ended["lastX"] and later["lastX"] >= 1.0  # the run's own time
    assert later["label"] == f"run {run_id} ended (kept)"
    # the clock shown is the run's last sample's, not the idle rows' running on from it
    assert float(later["t"]) == pytest.approx(later["lastX"], abs=1e-4)
    assert float(later["t"]) <= run["summary"]["duration_s"] + 0.01
    # the numbers are the rig's now (idle): the disk stopped
    assert float(page.inner_text('#latest [data-latest="disk_speed_rpm"]')) == \
        pytest.approx(0, abs=0.5)

    # the next run clears them; an E-STOP keeps that run's data in turn
    active = live_server.api("POST", "/api/runs", json={"recipe": LONG}).json()["id"]
    page.wait_for_function(f"() => window.tribo.live.segment.run === {active} && "
                           "window.tribo.live.group.panels[0].u.data[0].length > 500 && "
                           f"window.tribo.live.group.panels[0].u.data[0].at(-1) < "
                           f"{ended['lastX']} + 60", timeout=30_000)
    page.click("#estop")
    assert wait_run(live_server, active, {"aborted", "failed"})["status"] == "aborted"
    # ended, and the stream on idle rows: the run's last (safe-stop) rows have all arrived
    page.wait_for_function(f"() => window.tribo.live.segment.run === {active} && "
                           "window.tribo.live.segment.ended && "
                           "window.tribo.stats.lastRunId === -1", timeout=20_000)
    _drawn(page)
    stopped = _segment(page)
    page.wait_for_function(f"() => window.tribo.stats.samples > {stopped['samples'] + 500}")
    after = _segment(page)
    assert after["run"] == active and after["points"] == stopped["points"] > 500
    assert after["t"] == stopped["t"]
    reset_latch(page, live_server)


def test_editor_labels_help_steady_columns_and_unsaved_warning(page, live_server):
    saved = live_server.api("POST", "/api/recipes", json={**SHORT, "name": "saved-one"}).json()
    open_dashboard(page, live_server, "#/recipes")
    page.click("#ed-new")
    page.wait_for_selector('#ed-form[data-schema="loaded"] [data-field="steps.1.rpm"]')
    # each unit said once; a field named by its unit says what it is
    name = lambda path: page.inner_text(f'.fld[data-for="{path}"] .fld-name').strip()  # noqa: E731
    assert name("steps.1.duration_s") == "duration s"
    assert name("steps.1.rpm") == "disk speed rpm"
    assert name("steps.0.force_n") == "force N"
    assert name("steps.0.lowering_speed_rpm") == "lowering speed rpm"
    # help in sight: the limits and default under each input, the description of the field
    # in focus above the form, the step's description in its row
    hint = page.locator('.fld[data-for="steps.0.lowering_speed_rpm"] .fld-hint')
    assert hint.is_visible() and "default 330 rpm" in hint.inner_text()
    schema = live_server.api("GET", "/api/schema/recipe").json()["$defs"]
    page.click('[data-field="steps.1.duration_s"]')
    described = schema["DiskSpeedStep"]["properties"]["duration_s"]["description"]
    assert described in page.inner_text("#ed-help")
    assert schema["DiskSpeedStep"]["description"].split("\n")[0] in page.inner_text(
        '.ed-step[data-index="1"] .step-desc')

    # an error does not move the columns
    cells = '.ed-step[data-index="1"] .fld'
    before = page.eval_on_selector_all(cells, "cs => cs.map(c => { const r = "
                                       "c.getBoundingClientRect(); return [r.x, r.width]; })")
    page.fill('[data-field="steps.1.rpm"]', "99999")
    page.locator('.field-error[data-error-for="steps.1.rpm"]').wait_for()
    after = page.eval_on_selector_all(cells, "cs => cs.map(c => { const r = "
                                      "c.getBoundingClientRect(); return [r.x, r.width]; })")
    assert after == before
    page.fill('[data-field="steps.1.rpm"]', "31")

    # an unsaved edit is not dropped without asking: opening another recipe waits
    assert page.get_attribute('#tabs a[data-tab="recipes"]', "data-unsaved") == "true"
    item = page.locator(f'#ed-list li[data-recipe-id="{saved["id"]}"]')
    item.click()
    assert page.locator("#ed-unsaved").is_visible()
    assert "Unsaved changes to the new recipe" in page.inner_text("#ed-unsaved-text")
    assert page.input_value('[data-field="steps.1.rpm"]') == "31"
    page.click("#ed-keep")
    assert page.locator("#ed-unsaved").is_hidden()
    assert page.input_value('[data-field="steps.1.rpm"]') == "31"
    # leaving the page asks too (the browser's own dialog: the event is cancelled)
    prevented = "() => { const e = new Event('beforeunload', {cancelable: true}); " \
        "window.dispatchEvent(e); return e.defaultPrevented; }"
    assert page.evaluate(prevented) is True
    item.click()
    page.click("#ed-discard")
    page.wait_for_function(f"() => document.querySelector('#ed-title').textContent === "
                           f"'recipe #{saved['id']}'")
    assert page.input_value('[data-field="name"]') == "saved-one"
    assert page.get_attribute('#tabs a[data-tab="recipes"]', "data-unsaved") == "false"
    assert page.evaluate(prevented) is False
    page.locator("#ed-new").click()  # nothing unsaved: no question
    assert page.locator("#ed-unsaved").is_hidden()
    assert page.inner_text("#ed-title") == "new recipe (not saved)"


def test_queue_form_sends_the_filled_test_metadata(page, live_server):
    open_dashboard(page, live_server)
    page.click("#rc-test summary")
    page.fill('[data-test="specimen.material"]', "100Cr6")
    page.fill('[data-test="counterface.material"]', "X5CrNi18-10")
    page.fill('[data-test="lubricant"]', "dry")
    page.fill('[data-test="ambient.temperature_c"]', "22.5")
    page.fill('[data-test="ambient.humidity_pct"]', "45")
    page.fill('[data-test="tags"]', "wear, baseline ,")
    page.fill('[data-test="operator"]', "Ana")  # local mode: no account to take it from
    page.fill("#rc-paste", json.dumps(SHORT))
    with page.expect_request(lambda r: r.url.endswith("/api/runs") and r.method == "POST") as req:
        page.click("#rc-queue-paste")
    sent = req.value.post_data_json["test"]
    expected = {"specimen": {"material": "100Cr6"}, "counterface": {"material": "X5CrNi18-10"},
                "lubricant": "dry", "ambient": {"temperature_c": 22.5, "humidity_pct": 45},
                "operator": "Ana", "tags": ["wear", "baseline"]}
    assert sent == expected  # only what was filled in
    page.wait_for_function("() => document.querySelector('#rc-result').dataset.kind === 'ok'")
    run_id = int(page.get_attribute("#rc-result", "data-run-id"))
    stored = live_server.api("GET", f"/api/runs/{run_id}").json()["test"]
    assert stored["specimen"]["material"] == "100Cr6" and stored["tags"] == ["wear", "baseline"]
    assert stored["ambient"] == {"temperature_c": 22.5, "humidity_pct": 45}
    assert stored["operator"] == "Ana"
    wait_run(live_server, run_id, {"completed", "failed", "aborted"})

    # a value the server refuses: its 422 at the field it names, nothing queued
    total = live_server.api("GET", "/api/runs?limit=1").json()["total"]
    page.fill('[data-test="ambient.humidity_pct"]', "150")
    page.click("#rc-queue-paste")
    error = page.locator('#rc-test .field-error[data-error-for="test.ambient.humidity_pct"]')
    error.wait_for()
    assert "humidity_pct" in error.inner_text() or "100" in error.inner_text()
    field = page.locator('[data-test="ambient.humidity_pct"]')
    assert "invalid" in field.get_attribute("class")
    fb, eb = field.bounding_box(), error.bounding_box()
    assert abs(eb["x"] - fb["x"]) < 2 and 0 <= eb["y"] - (fb["y"] + fb["height"]) < 6
    assert live_server.api("GET", "/api/runs?limit=1").json()["total"] == total


def test_layout_at_1280x800_and_1024x768(page, browser, live_server):
    open_dashboard(page, live_server)
    page.wait_for_function("() => window.tribo.stats.redraws > 0")
    latest = ["#latest-card"] + [f'#latest [data-latest="{c}"]' for c in (
        "normal_force_n", "friction_coefficient", "disk_speed_rpm", "sliding_speed_m_s",
        "sliding_distance_m", "specimen_temp_c", "disk_temp_c", "load_cell_temp_c")]
    found = boxes(page, [*HEADER, *SIDE, *latest])
    in_viewport(found, [*HEADER, *SIDE, *latest])  # the latest values in sight at 1280x800
    no_overlap(found, [*SIDE, "#latest-card"])
    page.wait_for_function("() => document.querySelector('#latest [data-latest="
                           "\"specimen_temp_c\"]').textContent !== '–'")
    assert 0 < float(page.inner_text('#latest [data-latest="specimen_temp_c"]')) < 200

    context = browser.new_context(viewport={"width": 1024, "height": 768})
    try:
        small = context.new_page()
        open_dashboard(small, live_server)
        run_id = live_server.api("POST", "/api/runs", json={"recipe": {
            **LONG, "name": "a-recipe-with-a-rather-long-name-for-the-header"}}).json()["id"]
        small.wait_for_function(f"() => window.tribo.state.run?.id === {run_id} && "
                                "window.tribo.stats.redraws > 0", timeout=30_000)
        found = boxes(small, [*HEADER, *SIDE, "#latest-card", ".live-charts", *PANELS])
        assert found["viewport"]["scroll_width"] <= found["viewport"]["width"]
        in_viewport(found, [*HEADER, *SIDE, "#latest-card", ".live-charts", *PANELS])
        no_overlap(found, HEADER)
        no_overlap(found, [".live-charts", *SIDE])
        # nothing cut off inside the header's run indicator or the cards: no element wider
        # than the box that shows it
        clipped = """sels => sels.filter(s => { const e = document.querySelector(s);
            return e.scrollWidth > e.clientWidth + 1; })"""
        assert small.evaluate(clipped, ["#active-run", "#run-control", "#latest-card"]) == []
        for route, cards in (("#/rig", [".rig-state", ".rig-timing", ".rig-tuning"]),
                             ("#/recipes", [".editor", ".recipe-list"])):
            small.evaluate(f"location.hash = '{route}'")
            small.wait_for_selector(f"{cards[0]}:visible")
            small.wait_for_function("() => document.querySelector('#rig-state tr') || "
                                    "location.hash !== '#/rig'")
            found = boxes(small, cards)
            assert found["viewport"]["scroll_width"] <= found["viewport"]["width"]
            in_viewport(found, cards)
            assert small.evaluate(clipped, cards) == [], route
        live_server.api("POST", f"/api/runs/{run_id}/abort")
        wait_run(live_server, run_id, {"aborted", "failed", "completed"})
    finally:
        context.close()


def test_the_3d_view_starts_with_its_panel_folded(browser, live_server):
    """In the dashboard's small frame viser shows its narrow layout: the control panel's
    folder starts folded, so the scene is not covered."""
    context = browser.new_context(viewport={"width": 360, "height": 210})
    try:
        view = context.new_page()
        view.goto(f"{live_server.url}/viser/")
        view.wait_for_selector("canvas", state="attached", timeout=60_000)
        folder = view.get_by_text("Rig view", exact=True)
        folder.wait_for(timeout=60_000)
        assert view.get_by_text("Vertical scale").is_hidden()
        folder.click()  # it opens on demand
        view.get_by_text("Vertical scale").wait_for(timeout=10_000)
    finally:
        context.close()
