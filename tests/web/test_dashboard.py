"""The operator dashboard in real headless Chromium against a real `tribo serve --pace 5`
(module-scoped: one console for every test here). Each test leaves a screenshot under
test-output/screenshots (the `page` fixture), a few leave extra ones named below.

The layout test (last) opens the dashboard as an operator gets it, with the embedded 3D
view (viser, tested on its own in test_rig_view_browser.py). The others open it with the
3D view hidden (`?view3d=0`, the panel's Hide button): viser's client shares the page's
main thread (same origin), and its WebGL, rendered in software here, would compete for the
one CPU the control loop leaves on a two-CPU machine."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from tests.waiting import wait_for
from tribo.controller.engine import TRACE_COLUMNS

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = ROOT / "test-output" / "screenshots"  # as the conftest's page fixture
EXAMPLE = json.loads((ROOT / "examples" / "stribeck-200N.json").read_text())
LONG = {"name": "long-spin", "steps": [{"type": "touchdown", "force_n": 150},
                                       {"type": "disk_speed", "rpm": 100, "duration_s": 600}]}
PERIOD_S = 0.002
# with the 3D view shown, its WebGL rendered in software holds the page's main thread:
# frames (and so screenshots and redraws) come slowly
SLOW_MS = 90_000
LIVE_PANELS = ("normal", "tangential", "mu", "speed", "position")


def require_control(server) -> None:
    """A clear failure instead of timeouts when the simulated rig has stopped."""
    health = server.api("GET", "/api/health").json()
    assert health["control_process_alive"], (
        "the console's control process is not running (its watchdog stops it when the "
        "server's heartbeat is 3 s late, e.g. under CPU starvation; the console starts a new "
        f"one within seconds, clearing the queue): see the server log: {health}")


def open_dashboard(page, server, route: str = "#/live", view3d: bool = False) -> None:
    require_control(server)
    # not waiting for `load`: that would wait for the 3D view's whole client too
    page.goto(f"{server.url}/{'' if view3d else '?view3d=0'}{route}", wait_until="commit")
    page.wait_for_function("() => window.tribo && window.tribo.ready === true",
                           timeout=SLOW_MS if view3d else 30_000)
    assert page.get_attribute("#rig-view", "src") == ("/viser/" if view3d else "about:blank")


def stats(page) -> dict:
    return page.evaluate("() => { const s = window.tribo.stats; return {samples: s.samples, "
                         "frames: s.frames, redraws: s.redraws, skipped: s.skipped, "
                         "lastT: s.lastT, lastRunId: s.lastRunId, arrivals: s.arrivals.length, "
                         "segments: s.segments, every: s.every, decimated: s.decimated, "
                         "gaps: s.gaps, lastSeq: s.lastSeq}; }")


def wait_run(server, run_id: int, statuses: set[str], timeout_s: float = 60.0) -> dict:
    return wait_for(f"run {run_id} to be {sorted(statuses)}",
                    lambda: server.api("GET", f"/api/runs/{run_id}").json(),
                    lambda run: run["status"] in statuses, timeout_s, interval_s=0.1)


def boxes(page, selectors: list[str]) -> dict[str, dict]:
    """Bounding boxes in one round trip: with the 3D view shown, the page's main thread
    is busy rendering WebGL in software and every round trip takes long."""
    found = page.evaluate("""sels => sels.map(s => {
        const e = document.querySelector(s);
        if (!e || !e.getClientRects().length) return null;
        const r = e.getBoundingClientRect();
        return {x: r.x, y: r.y, width: r.width, height: r.height};
    }).concat([{x: 0, y: 0, width: innerWidth, height: innerHeight,
                scroll_width: document.documentElement.scrollWidth}])""", selectors)
    for sel, box in zip(selectors, found, strict=False):
        assert box is not None, f"{sel} not rendered"
    return dict(zip([*selectors, "viewport"], found, strict=True))


def in_viewport(found: dict[str, dict], selectors: list[str]) -> None:
    """Each element fully on screen (nothing cut off by the viewport)."""
    vw, vh = found["viewport"]["width"], found["viewport"]["height"]
    for sel in selectors:
        box = found[sel]
        assert box["x"] >= 0 and box["y"] >= 0, (sel, box)
        assert box["x"] + box["width"] <= vw + 0.5, (sel, box, vw)
        assert box["y"] + box["height"] <= vh + 0.5, (sel, box, vh)


def no_overlap(found: dict[str, dict], selectors: list[str]) -> None:
    for i, a in enumerate(selectors):
        for b in selectors[i + 1:]:
            ba, bb = found[a], found[b]
            overlap_x = min(ba["x"] + ba["width"], bb["x"] + bb["width"]) - max(ba["x"], bb["x"])
            overlap_y = min(ba["y"] + ba["height"], bb["y"] + bb["height"]) - max(ba["y"], bb["y"])
            assert overlap_x <= 0.5 or overlap_y <= 0.5, f"{a} overlaps {b}: {ba} {bb}"


def assert_in_viewport(page, selectors: list[str]) -> None:
    in_viewport(boxes(page, selectors), selectors)


HEADER = ["#estop", "#run-indicator", "#hdr-line2"]
SIDE = [".rig-3d", "#run-control", "#active-run"]
PANELS = [f'.panel[data-panel="{p}"]' for p in LIVE_PANELS]


def check_live_layout(page, extra: tuple[str, ...] = ()) -> dict[str, dict]:
    """Nothing cut off, nothing overlapping, no horizontal scroll; charts of a fair size."""
    found = boxes(page, [*HEADER, *SIDE, ".live-charts", ".side", *PANELS, "#rig-view", *extra])
    assert found["viewport"]["scroll_width"] <= found["viewport"]["width"]
    in_viewport(found, [*HEADER, *SIDE, ".live-charts", *PANELS, *extra])
    no_overlap(found, HEADER)
    no_overlap(found, [".live-charts", ".side"])
    no_overlap(found, [*SIDE, *extra])
    no_overlap(found, PANELS)
    sizes = page.evaluate("() => window.tribo.live.group.panels.map(p => [p.u.width, p.u.height])")
    assert len(sizes) == 5 and all(w > 500 and h > 60 for w, h in sizes), sizes
    return found


def test_rig_and_tuning_panel(page, live_server):
    open_dashboard(page, live_server, "#/rig")
    tuning = live_server.api("GET", "/api/tuning").json()
    cell = page.locator('[data-tuning="omega0_rad_s"]')
    cell.wait_for()
    assert float(cell.inner_text()) == pytest.approx(tuning["omega0_rad_s"], rel=1e-4)
    assert cell.locator("xpath=following-sibling::td").inner_text() == "rad/s"
    k_rf = page.locator('[data-tuning="k_rf"]')
    assert float(k_rf.inner_text()) == pytest.approx(tuning["k_rf"], rel=1e-4)
    assert k_rf.locator("xpath=following-sibling::td").inner_text() == "rad/(s·N)"

    page.select_option("#tuning-method", "symmetrical_optimum")
    symmetric = live_server.api("GET", "/api/tuning?method=symmetrical_optimum").json()
    page.wait_for_function("v => Math.abs(Number(document.querySelector("
                           "'[data-tuning=\"k_rv\"]').textContent) / v - 1) < 1e-4",
                           arg=symmetric["k_rv"])
    assert symmetric["k_rv"] != pytest.approx(tuning["k_rv"], rel=1e-3)

    rig = live_server.api("GET", "/api/rig").json()
    page.wait_for_selector('[data-timing="p99_ms"]')
    assert float(page.inner_text('[data-timing="p99_ms"]')) > 0
    assert page.inner_text('[data-timing="fifo"]') in ("yes", "no")
    assert page.inner_text('[data-rig="interlock"]') == (rig["interlock"] or "clear")
    assert page.inner_text('[data-rig="control_process_restarts"]') == str(
        rig["control_process_restarts"])
    assert page.inner_text("#hdr-interlock") == "interlock: clear"
    assert page.inner_text('[data-rig="estop"]') == "clear" and not rig["estop"]["latched"]
    assert page.locator("#estop-banner").is_hidden()
    normal_range = page.inner_text('[data-param="load_cell.normal_range_n"]')
    assert float(normal_range) == rig["rig"]["load_cell"]["normal_range_n"]


def test_editor_validates_at_the_field_and_saves(page, live_server):
    open_dashboard(page, live_server, "#/recipes")
    page.click("#ed-new")
    force = page.locator('[data-field="steps.0.force_n"]')
    force.fill("5000")
    error = page.locator('.field-error[data-error-for="steps.0.force_n"]')
    error.wait_for()
    assert "5000 N exceeds the normal force interlock's limit 1800 N" in error.inner_text()
    assert "invalid" in force.get_attribute("class")
    # shown at the field: right under its input, in the same form cell
    fb, eb = force.bounding_box(), error.bounding_box()
    assert abs(eb["x"] - fb["x"]) < 2 and 0 <= eb["y"] - (fb["y"] + fb["height"]) < 6, (fb, eb)
    assert page.locator("#view-recipes .field-error").count() == 1
    assert page.get_attribute("#ed-status", "data-kind") == "error"
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "editor_field_error.png"))

    force.fill("150")
    page.wait_for_function("() => document.querySelector('#ed-status').dataset.kind === 'ok'")
    assert page.locator("#view-recipes .field-error").count() == 0
    estimate = live_server.api("POST", "/api/recipes/validate", json={
        "name": "new recipe", "steps": [{"type": "touchdown", "force_n": 150},
                                        {"type": "disk_speed", "rpm": 30, "duration_s": 5},
                                        {"type": "lift_off"}]}).json()["estimated_duration_s"]
    assert f"({estimate:.1f} s)" in page.inner_text("#ed-status")

    # the JSON tab shows the form's edits; an edit there shows up at the form's field
    page.click('[data-edtab="json"]')
    recipe = json.loads(page.input_value("#ed-json"))
    assert recipe["steps"][0] == {"type": "touchdown", "force_n": 150}
    recipe["steps"][1]["rpm"] = 99999
    recipe["name"] = "web-test"
    page.fill("#ed-json", json.dumps(recipe))
    page.locator('#ed-json-errors [data-error-for="steps.1.rpm"]').wait_for()
    page.click('[data-edtab="form"]')
    rpm_error = page.locator('.field-error[data-error-for="steps.1.rpm"]')
    assert "exceeds the maximum disk speed" in rpm_error.inner_text()
    assert page.input_value('[data-field="steps.1.rpm"]') == "99999"
    assert page.input_value('[data-field="name"]') == "web-test"
    page.fill('[data-field="steps.1.rpm"]', "40")
    page.wait_for_function("() => document.querySelector('#ed-status').dataset.kind === 'ok'")

    # save, a duplicate name (409 at the name field), rename + update, delete
    page.click("#ed-save")
    page.wait_for_function("() => /saved as #\\d+/.test(document.querySelector('#ed-status')"
                           ".textContent)")
    saved = [r for r in live_server.api("GET", "/api/recipes").json() if r["name"] == "web-test"]
    assert len(saved) == 1 and saved[0]["recipe"]["steps"][1]["rpm"] == 40
    recipe_id = saved[0]["id"]
    assert page.locator(f'#ed-list li[data-recipe-id="{recipe_id}"]').count() == 1
    page.click("#ed-save")
    dup = page.locator('.field-error[data-error-for="name"]')
    dup.wait_for()
    assert "already exists" in dup.inner_text()

    page.fill('[data-field="name"]', "web-test-renamed")
    page.click("#ed-update")
    page.wait_for_function("() => /updated/.test(document.querySelector('#ed-status')"
                           ".textContent)")
    assert live_server.api("GET", f"/api/recipes/{recipe_id}").json()["name"] == \
        "web-test-renamed"
    page.click("#ed-delete")
    page.click("#ed-delete")  # the second click confirms
    page.wait_for_function(f"() => !document.querySelector('#ed-list li[data-recipe-id=\""
                           f"{recipe_id}\"]')")
    assert live_server.api("GET", f"/api/recipes/{recipe_id}").status_code == 404


def test_editor_form_built_from_the_schema(page, live_server):
    schema = live_server.api("GET", "/api/schema/recipe").json()
    defs = schema["$defs"]
    items = schema["properties"]["steps"]["items"]
    types = [next(t for t, ref in items["discriminator"]["mapping"].items() if ref == o["$ref"])
             for o in items["oneOf"]]
    open_dashboard(page, live_server, "#/recipes")
    page.click("#ed-new")
    page.wait_for_selector('#ed-form[data-schema="loaded"] [data-field="steps.0.force_n"]')
    # the step types, in the server's order
    options = page.eval_on_selector_all("#ed-add-type option", "os => os.map(o => o.value)")
    assert options == types and "touchdown" in types
    # a field: its unit, default, lower limit and description, all from the schema
    lowering = defs["TouchdownStep"]["properties"]["lowering_speed_rpm"]
    holder = page.locator('.fld[data-for="steps.0.lowering_speed_rpm"]')
    assert holder.locator(".unit").inner_text().strip() == lowering["unit"] == "rpm"
    field = page.locator('[data-field="steps.0.lowering_speed_rpm"]')
    assert float(field.get_attribute("placeholder")) == lowering["default"] == 330
    assert float(field.get_attribute("min")) == lowering["minimum"]
    assert lowering["description"] in holder.get_attribute("title")
    assert page.locator('.fld[data-for="steps.0.force_n"] .unit').inner_text().strip() == "N"
    # the controller's settings too (the numeric ones folded away)
    d2 = defs["ControllerConfig"]["properties"]["d2_omega"]
    d2_field = page.locator('[data-field="controller.d2_omega"]')
    assert float(d2_field.get_attribute("placeholder")) == d2["default"]
    assert d2_field.is_hidden()

    # a new step: the schema's defaults, a start value within the limits where none
    page.select_option("#ed-add-type", "harmonic_speed")
    page.click("#ed-add-step")
    page.click('[data-edtab="json"]')
    step = json.loads(page.input_value("#ed-json"))["steps"][3]
    harmonic = defs["HarmonicSpeedStep"]
    assert step["type"] == "harmonic_speed" and step["stribeck"] is harmonic["properties"][
        "stribeck"]["default"] is False
    for name in harmonic["required"]:
        if name == "type":
            continue
        prop = harmonic["properties"][name]
        assert prop.get("minimum", -1e9) <= step[name] <= prop.get("maximum", 1e9), name
        assert step[name] > prop.get("exclusiveMinimum", -1e9), name
    page.click('[data-edtab="form"]')
    page.wait_for_function("() => document.querySelector('#ed-status').dataset.kind === 'ok'")
    assert page.is_checked('[data-field="steps.3.stribeck"]') is False

    # the server's 422 at the field its loc names, also in the folded settings
    maximum = harmonic["properties"]["frequency_hz"]["maximum"]
    frequency = page.locator('[data-field="steps.3.frequency_hz"]')
    frequency.fill(str(maximum + 49))
    freq_error = page.locator('.field-error[data-error-for="steps.3.frequency_hz"]')
    freq_error.wait_for()
    assert f"must be at most {maximum:g} Hz" in freq_error.inner_text()
    fb, eb = frequency.bounding_box(), freq_error.bounding_box()
    assert abs(eb["x"] - fb["x"]) < 2 and 0 <= eb["y"] - (fb["y"] + fb["height"]) < 6, (fb, eb)
    page.click('[data-edtab="json"]')
    recipe = json.loads(page.input_value("#ed-json"))
    recipe["controller"]["d2_omega"] = 2
    page.fill("#ed-json", json.dumps(recipe))
    page.locator('#ed-json-errors [data-error-for="controller.d2_omega"]').wait_for()
    page.click('[data-edtab="form"]')
    error = page.locator('.field-error[data-error-for="controller.d2_omega"]')
    assert error.is_visible() and f"at most {d2['maximum']:g}" in error.inner_text()
    assert page.locator('[data-field="controller.d2_omega"]').input_value() == "2"
    assert page.locator("#view-recipes .field-error").count() == 2


def test_live_run_steps_and_results(page, live_server):
    open_dashboard(page, live_server)
    page.wait_for_function("() => window.tribo.stats.samples > 0")
    idle = stats(page)
    assert idle["lastRunId"] == -1  # the idle rig streams too
    # the server sends the last 10 s first (the console, at pace 5, has been up for longer):
    # the charts are full at once, 5000 points of the window
    page.wait_for_function("() => window.tribo.stats.backlogRows >= 5000", timeout=10_000)
    assert page.evaluate("() => window.tribo.stats.backlogRows") < 6000
    page.fill("#rc-paste", json.dumps(EXAMPLE))
    page.click("#rc-queue-paste")
    page.wait_for_function("() => document.querySelector('#rc-result').dataset.runId")
    run_id = int(page.get_attribute("#rc-result", "data-run-id"))
    assert page.inner_text("#rc-result") == f"queued run {run_id}"

    # the step indicator moves on: tare, touchdown, then record_profile
    page.wait_for_function("() => document.querySelector('#hdr-step').dataset.stepType === "
                           "'record_profile'", timeout=20000)
    page.wait_for_function("() => document.querySelector('#hdr-step').textContent === "
                           "'step 3/8 · record_profile'")  # 8 steps: once the run is read
    log = page.evaluate(f"() => window.tribo.state.stepLog.filter(s => s.run_id === {run_id})")
    kinds = [s["step_type"] for s in log]
    # the page saw the steps in order; a step shorter than one status frame (the tare, 40 ms
    # of wall time at pace 5) may be passed over on a loaded machine: the status is the
    # console's state when the frame is built. The run's own events have every step.
    order = ["tare", "touchdown", "record_profile"]
    assert kinds[-1] == "record_profile" and kinds == [k for k in order if k in kinds], log
    events = live_server.api("GET", f"/api/runs/{run_id}/events").json()
    started = [e["message"] for e in events if e["kind"] == "step_started"]
    assert [m.split("(")[1].split(")")[0] for m in started[:3]] == order, started
    assert page.inner_text("#hdr-run").startswith(f"run {run_id} · stribeck-200N")
    page.locator('#active-steps li.current[data-type="record_profile"]').wait_for()

    # the live data advance: every 2 ms sample arrives, the charts and numbers move on
    page.wait_for_function(f"() => window.tribo.stats.lastRunId === {run_id}")
    a = stats(page)
    t_a = float(page.inner_text("#live-t"))
    force_a = page.inner_text('#live-panels .val[data-col="normal_force_n"]')
    progress_a = float(page.get_attribute("#hdr-progress", "data-progress"))
    left_a = float(page.get_attribute("#hdr-eta", "data-left-s"))
    # 2000 samples, 20 frames and 5 redraws more, and the 10 s window filled (2 s at pace
    # 5 bring about 5000 samples): waited for, not slept for, so that a loaded machine only
    # takes longer
    page.wait_for_function(
        f"() => {{ const s = window.tribo.stats; return s.samples > {a['samples'] + 2000} && "
        f"s.frames >= {a['frames'] + 20} && s.redraws >= {a['redraws'] + 5} && "
        "window.tribo.live.group.panels[0].u.data[0].length >= 4000; }", timeout=60000)
    b = stats(page)
    assert b["lastRunId"] == run_id and b["segments"] == a["segments"]
    expected = round((b["lastT"] - a["lastT"]) / PERIOD_S)
    assert b["samples"] - a["samples"] + b["skipped"] - a["skipped"] == pytest.approx(
        expected, abs=1)
    # paced: the stream is not decimated, and every seq is accounted for
    assert b["every"] == 1 and b["decimated"] == 0 and b["gaps"] == 0
    assert (b["samples"] - a["samples"] + b["skipped"] - a["skipped"]
            == b["lastSeq"] - a["lastSeq"])
    assert b["frames"] - a["frames"] >= 20 and b["redraws"] - a["redraws"] >= 5
    # new data at every animation frame of a 60 Hz display, for one second (the page's
    # clock stepped by hand): the charts are redrawn every other frame, 30 times
    capped = page.evaluate("""() => {
      const live = window.tribo.live;
      const real = performance.now;
      let t = real.call(performance) + 1000;
      const r0 = window.tribo.stats.redraws;
      performance.now = () => t;
      try {
        for (let i = 0; i < 60; i++) { live.dirty = true; live.frame(); t += 1000 / 60; }
      } finally { performance.now = real; live.lastDraw = -Infinity; }
      return window.tribo.stats.redraws - r0;
    }""")
    assert capped == 30
    t_b = float(page.inner_text("#live-t"))
    assert t_b > t_a + 2.0  # sim seconds: about 10 at pace 5
    force = page.inner_text('#live-panels .val[data-col="normal_force_n"]')
    assert force != force_a  # measured with noise: the number moves
    assert float(force) == pytest.approx(200, abs=25)  # record_profile holds the touchdown force
    assert float(page.inner_text('#live-panels .val[data-col="normal_force_ref_n"]')) == 200.0
    # units and printed decimals as the server defines its columns (t_s: 4 decimals)
    columns = {c["name"]: c for c in live_server.api("GET", "/api/trace/columns").json()}
    assert columns["t_s"]["decimals"] == 4
    for col, text in [("t_s", page.inner_text("#live-t")), ("normal_force_n", force),
                      *[(c, page.inner_text(f'#live-panels .val[data-col="{c}"]'))
                        for c in ("disk_speed_rpm", "carrier_position_mm")]]:
        assert len(text.split(".")[1]) == columns[col]["decimals"], (col, text)
    for col in ("normal_force_n", "disk_speed_rpm", "carrier_position_mm"):
        assert page.inner_text(f'#live-panels .unit[data-col="{col}"]') == columns[col]["unit"]
    assert float(page.get_attribute("#hdr-progress", "data-progress")) > progress_a
    assert float(page.get_attribute("#hdr-eta", "data-left-s")) < left_a
    points = page.evaluate("() => window.tribo.live.group.panels[0].u.data[0].length")
    assert 4000 <= points <= 5001  # the 10 s window at 2 ms
    arrival = page.evaluate("() => window.tribo.stats.arrivals.at(-1)")
    assert arrival["run_id"] == run_id and arrival["rows"] > 0
    assert arrival["epoch_ms"] == pytest.approx(time.time() * 1000, abs=5000)
    # latency sample -> page, dated by the server's wall time of each frame's newest row
    assert arrival["newest_ms"] is not None and arrival["oldest_ms"] >= arrival["newest_ms"]
    # the stream worker takes a frame first, the main thread hands it to the charts after
    assert arrival["handed_ms"] >= arrival["newest_ms"] - 1  # Date.now(): whole ms
    lat = page.evaluate("() => window.tribo.latency()")
    assert lat["frames"] > 40 and 0 <= lat["newest"]["p50_ms"] < 1000, lat
    assert lat["oldest"]["p50_ms"] >= lat["newest"]["p50_ms"]
    drawn = page.evaluate("() => window.tribo.stats.drawn.at(-1)")
    assert 0 <= drawn["age_ms"] < 5000 and lat["drawn"]["p50_ms"] >= 0
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "live_during_run.png"))

    # drag-zoom: all panels zoom together and the view freezes; a double-click resets
    over = page.locator('#live-panels .chart-host[data-panel="normal"] .u-over')
    box = over.bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.3 * box["width"], y)
    page.mouse.down()
    page.mouse.move(box["x"] + 0.6 * box["width"], y, steps=6)
    page.mouse.up()
    paused, zoom = page.evaluate("() => [window.tribo.live.paused, window.tribo.live.group.zoomed]")
    assert paused is True and zoom[1] - zoom[0] == pytest.approx(3.0, abs=0.3)  # 30 % of 10 s
    scales = page.evaluate("() => window.tribo.live.group.panels.map(p => "
                           "[p.u.scales.x.min, p.u.scales.x.max])")
    assert all(sc == pytest.approx(zoom) for sc in scales)
    frozen = stats(page)
    page.wait_for_function(f"() => window.tribo.stats.samples > {frozen['samples'] + 300}")
    later = stats(page)  # samples kept arriving, paused charts were not redrawn
    assert later["redraws"] == frozen["redraws"] and later["samples"] > frozen["samples"]
    assert page.inner_text("#live-pause") == "Resume"
    over.dblclick()
    page.wait_for_function(f"() => !window.tribo.live.paused && window.tribo.stats.redraws > "
                           f"{later['redraws']}")
    assert page.evaluate("() => window.tribo.live.group.zoomed") is None
    # the rolling window: 2 s of 2 ms samples
    page.select_option("#live-window", "2")
    page.wait_for_function("() => { const x = window.tribo.live.group.panels[4].u.data[0]; "
                           "return x.length > 900 && x.length <= 1001; }")
    span = page.evaluate("() => { const s = window.tribo.live.group.panels[4].u.scales.x; "
                         "return s.max - s.min; }")
    assert span == pytest.approx(2.0)

    run = wait_run(live_server, run_id, {"completed", "failed", "aborted"})
    assert run["status"] == "completed", run["reason"]
    page.wait_for_function("() => document.querySelector('#hdr-step').textContent === "
                           "'no run active'")

    # history, then the run's page
    page.click('#tabs a[data-tab="runs"]')
    row = page.locator(f'#runs-table tr[data-run-id="{run_id}"]')
    row.wait_for()
    assert row.get_attribute("data-status") == "completed"
    page.select_option("#runs-filter", "aborted")
    page.wait_for_function(f"() => !document.querySelector('#runs-table tr[data-run-id="
                           f"\"{run_id}\"]')")
    page.select_option("#runs-filter", "completed")
    row.wait_for()
    row.click()
    page.wait_for_function(f"() => location.hash === '#/runs/{run_id}' && "
                           "document.querySelector('#view-run').dataset.loaded === 'true'")
    samples = run["summary"]["samples"]
    # every sample stored: said so, no warning
    assert run["samples_lost"] == 0
    assert page.inner_text('#run-info dd[data-key="samples lost"]') == "0"
    assert page.locator("#run-warning").is_hidden()
    info = page.evaluate("() => window.tribo.run")
    assert info["every"] == -(-samples // 5000)
    assert 4000 < info["tracePoints"] <= 5000

    with page.expect_download() as download:
        page.click("#dl-trace")
    lines = Path(download.value.path()).read_text().splitlines()
    assert lines[0].split(",") == list(TRACE_COLUMNS)
    assert lines[0].startswith("t_s,step,normal_force_n,")
    assert len(lines) - 1 == samples

    results = live_server.api("GET", f"/api/runs/{run_id}/results").json()
    n_points = len(results["stribeck_points"]["sliding_speed_m_s"])
    assert 40 < n_points <= 50  # a point per speed bin where both branches are
    assert page.get_attribute("#stribeck-plot", "data-points") == str(n_points)
    # both branches drawn beside their mean
    assert page.get_attribute("#stribeck-plot", "data-branches") == (
        "accelerating_mu decelerating_mu")
    assert len(results["stribeck_points"]["accelerating_mu"]) == n_points
    assert info["stribeckPoints"] == n_points and info["fitPoints"] == 200
    assert page.locator("#stribeck-plot canvas").count() == 1
    fit = results["stribeck_fit"]
    assert float(page.inner_text('[data-fit="mu_static"]')) == pytest.approx(
        fit["mu_static"], rel=1e-3)
    with page.expect_download() as download:
        page.click("#dl-stribeck")
    stribeck = Path(download.value.path()).read_text().splitlines()
    assert stribeck[0] == "sliding_speed_m_s,friction_coefficient,accelerating_mu,decelerating_mu"
    assert len(stribeck) - 1 == n_points
    touchdown = next(s for s in results["figures"] if s["type"] == "touchdown")
    peak = page.inner_text(f'[data-figure="{touchdown["index"]}.peak_force_n"] td.v')
    assert float(peak) == pytest.approx(touchdown["figures"]["peak_force_n"], rel=1e-3)


def test_decimated_rows_are_not_counted_missing(page, live_server):
    """In fast pace the server sends one row of `every`: the page counts the rows left out
    as decimated, not as missing. Frames shaped as the stream worker hands them on (the
    server's side of the decimation is tested in tests/server/live/test_stream.py), fed to
    a page whose own stream is stopped."""
    open_dashboard(page, live_server)
    page.wait_for_function("() => window.tribo.stats.frames > 0")
    columns = live_server.api("GET", "/api/trace/columns").json()
    counts = page.evaluate("""info => {
      const live = window.tribo.live;
      live.worker.terminate();
      const names = ["run_id", ...info.map(c => c.name)];
      live.onMessage({type: "hello", columns: names, column_info: info, period_s: 0.002,
                      wall_period_s: null, backlog_s: 10, decimated: true});
      const s = window.tribo.stats;
      const before = {samples: s.samples, skipped: s.skipped, decimated: s.decimated, gaps: s.gaps};
      const frame = (seqs, every, skipped = 0) => {
        const data = new Float64Array(seqs.length * names.length);
        seqs.forEach((q, r) => {  // run_id -1 (idle), t_s
          data[r * names.length] = -1;
          data[r * names.length + 1] = q * 0.002;
        });
        live.onMessage({type: "samples", rows: seqs.length, width: names.length, data, skipped,
          every, first_seq: seqs[0], newest_seq: seqs.at(-1), newest_wall_s: null,
          backlog: false, arrival_epoch_ms: Date.now()});
      };
      const range = (a, b, step) =>
        Array.from({length: Math.ceil((b - a) / step)}, (_, i) => a + i * step);
      frame(range(1000, 1100, 4), 4);       // 25 rows of 100 (1097-1099 left out too)
      frame(range(1100, 1200, 4), 4);       // 25 of 100
      frame(range(1200, 1210, 1), 1);       // paced again: 10 of 10
      frame(range(1215, 1220, 1), 1, 5);    // 1210-1214 skipped by the server (reported)
      frame(range(1223, 1225, 1), 1);       // 1220-1222 neither sent nor reported
      return {samples: s.samples - before.samples, skipped: s.skipped - before.skipped,
              decimated: s.decimated - before.decimated, gaps: s.gaps - before.gaps,
              every: s.every, lastSeq: s.lastSeq};
    }""", columns)
    assert counts["samples"] == 25 + 25 + 10 + 5 + 2
    assert counts["decimated"] == 75 + 75 and counts["skipped"] == 5 and counts["gaps"] == 3
    assert counts["samples"] + counts["skipped"] + counts["decimated"] + counts["gaps"] == \
        1224 - 1000 + 1
    assert counts["every"] == 1 and counts["lastSeq"] == 1224


def _start_long_run(page, server) -> tuple[int, int]:
    active = server.api("POST", "/api/runs", json={"recipe": LONG}).json()["id"]
    queued = server.api("POST", "/api/runs", json={"recipe": LONG}).json()["id"]
    page.wait_for_function(f"() => window.tribo.state.run && window.tribo.state.run.id === "
                           f"{active} && window.tribo.state.currentStep !== null",
                           timeout=20000)
    page.wait_for_function(f"() => window.tribo.state.queued.includes({queued})")
    return active, queued


def test_queue_cancel_abort_and_emergency_stop(page, live_server):
    recipe_id = live_server.api("POST", "/api/recipes", json=LONG).json()["id"]
    open_dashboard(page, live_server)
    assert_in_viewport(page, ["#estop"])

    # a saved recipe queued twice: cancel the queued run, abort the active one
    page.wait_for_selector(f'#rc-recipe option[value="{recipe_id}"]', state="attached")
    page.select_option("#rc-recipe", str(recipe_id))
    ids = []
    for _ in range(2):
        page.click("#rc-queue-saved")
        page.wait_for_function(f"() => document.querySelector('#rc-result').dataset.runId "
                               f"&& !{ids}.includes(Number(document.querySelector"
                               f"('#rc-result').dataset.runId))")
        ids.append(int(page.get_attribute("#rc-result", "data-run-id")))
    first, second = ids
    assert live_server.api("GET", f"/api/runs/{first}").json()["recipe_id"] == recipe_id
    page.wait_for_function(f"() => window.tribo.state.run && window.tribo.state.run.id === "
                           f"{first}", timeout=20000)
    cancel = page.locator(f'#queue button[data-cancel="{second}"]')
    cancel.wait_for()
    cancel.click()
    page.wait_for_function(f"() => !document.querySelector('#queue tr[data-run-id=\"{second}\"]')")
    cancelled = live_server.api("GET", f"/api/runs/{second}").json()
    assert cancelled["status"] == "aborted" and "cancelled" in cancelled["reason"]
    assert page.inner_text("#active-info").startswith(f"#{first} long-spin")
    # abort asks first: dismissed, nothing is sent and the run goes on
    asked: list[str] = []
    page.once("dialog", lambda d: (asked.append(d.message), d.dismiss()))
    page.click("#rc-abort")
    for _ in range(1000):  # until the dialog was handled (an event, not a time)
        if asked:
            break
        page.wait_for_timeout(10)
    assert asked and asked[0].startswith(f"Abort run {first}?")
    assert live_server.api("GET", f"/api/runs/{first}").json()["status"] == "running"
    page.once("dialog", lambda d: d.accept())
    page.click("#rc-abort")
    assert wait_run(live_server, first, {"aborted", "failed", "completed"})["status"] == "aborted"
    page.wait_for_function(f"() => document.querySelector('#message').textContent.includes("
                           f"'run {first} aborted')")
    page.wait_for_function("() => document.querySelector('#hdr-step').textContent === "
                           "'no run active'")

    # the emergency stop button: the active run aborted, the queue cleared
    active, queued = _start_long_run(page, live_server)
    page.locator(f'#queue tr[data-run-id="{queued}"]').wait_for()  # the queue, polled
    page.click("#estop")
    result = page.locator(f'#estop-result[data-state="aborted"][data-run-id="{active}"]')
    result.wait_for(timeout=15000)
    text = result.inner_text()
    assert f"run {active} aborted" in text and "(button)" in text
    assert f"queue cleared (runs {queued})" in text
    assert live_server.api("GET", f"/api/runs/{active}").json()["status"] == "aborted"
    assert live_server.api("GET", f"/api/runs/{queued}").json()["status"] == "aborted"
    page.wait_for_function("() => document.querySelector('#hdr-step').textContent === "
                           "'no run active'")
    # latched: queueing is off until the operator resets (the safe stop is over by now)
    reset_latch(page, live_server)

    # Escape stops too, even while the operator is typing in a field
    active, queued = _start_long_run(page, live_server)
    page.click("#rc-paste")
    page.keyboard.press("Escape")
    result = page.locator(f'#estop-result[data-state="aborted"][data-run-id="{active}"]')
    result.wait_for(timeout=15000)
    assert "(Esc key)" in result.inner_text()
    assert live_server.api("GET", f"/api/runs/{active}").json()["status"] == "aborted"
    assert page.evaluate("() => window.tribo.estop.count") == 2
    page.click('#tabs a[data-tab="runs"]')
    page.select_option("#runs-filter", "aborted")
    page.locator(f'#runs-table tr[data-run-id="{active}"][data-status="aborted"]').wait_for()
    # the banner is on this tab too
    assert page.locator("#estop-banner").is_visible()
    refreshes = page.evaluate("() => window.tribo.runs.refreshes")
    page.wait_for_function(f"() => window.tribo.runs.refreshes >= {refreshes + 1}",
                           timeout=10_000)  # a periodic refresh too: the filter holds
    statuses = page.eval_on_selector_all("#runs-table tr[data-run-id]",
                                         "rows => rows.map(r => r.dataset.status)")
    aborted = live_server.api("GET", "/api/runs?status=aborted").json()["total"]
    assert statuses == ["aborted"] * aborted and aborted >= 6
    assert page.inner_text("#runs-count") == f"{aborted} runs"
    assert page.locator(f'#runs-table tr[data-run-id="{queued}"]').count() == 1
    reset_latch(page, live_server)


def test_an_estop_answered_before_its_bookkeeping_names_the_runs_it_cleared(page, live_server):
    """An answer sent before the console's bookkeeping (`complete: false`, as under load)
    cannot list the cleared runs: the page finds them among those queued at the press."""
    open_dashboard(page, live_server)
    active, queued = _start_long_run(page, live_server)

    def early(route):  # the real stop, answered as if its bookkeeping had not come in time
        body = route.fetch().json()
        route.fulfill(json={**body, "cleared_runs": [], "complete": False})

    page.route("**/api/estop", lambda route: early(route) if route.request.method == "POST"
               else route.continue_())
    page.click("#estop")
    result = page.locator(f'#estop-result[data-state="aborted"][data-run-id="{active}"]')
    result.wait_for(timeout=30_000)
    assert result.inner_text().endswith(f"run {active} aborted; queue cleared (runs {queued})")
    assert page.evaluate("() => window.tribo.estop.last.cleared_runs") == [queued]
    page.unroute("**/api/estop")
    reset_latch(page, live_server)


def reset_latch(page, server) -> None:
    """The latch holds (banner, queueing disabled) until the operator's Reset releases it."""
    banner = page.locator("#estop-banner")
    banner.wait_for()
    assert "EMERGENCY STOP LATCHED since" in page.inner_text("#estop-banner-text")
    assert server.api("GET", "/api/estop").json()["latched"] is True
    assert page.is_disabled("#rc-queue-paste") and not page.evaluate(
        "() => document.querySelector('#rc-latched').hidden")
    page.wait_for_function("() => !document.querySelector('#estop-reset').disabled",
                           timeout=20_000)  # once the rig reports its safe state
    page.click("#estop-reset")
    banner.wait_for(state="hidden")
    assert page.get_attribute("#estop-result", "data-state") == "reset"
    assert server.api("GET", "/api/estop").json()["latched"] is False
    assert page.is_enabled("#rc-queue-paste") and page.evaluate(
        "() => document.querySelector('#rc-latched').hidden")


def test_layout_at_1920_and_1280(page, browser, live_server):
    # one dashboard (and so one 3D view) at a time: see the module's docstring
    context = browser.new_context(viewport={"width": 1920, "height": 1080})
    try:
        big = context.new_page()
        open_dashboard(big, live_server, view3d=True)
        big.wait_for_function("() => window.tribo.stats.redraws > 0", timeout=SLOW_MS)
        box = check_live_layout(big, extra=("#latest-card",))["#rig-view"]
        assert box["width"] > 400 and box["height"] > 280, box
        widths = big.evaluate("() => window.tribo.live.group.panels.map(p => p.u.width)")
        assert min(widths) > 1300, widths  # the charts take the extra width
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        big.screenshot(path=str(SCREENSHOTS / "dashboard_1920x1080.png"), timeout=SLOW_MS)
        # hidden, the 3D view is unloaded (and the choice remembered)
        big.click("#rig-view-toggle")
        assert big.get_attribute("#rig-view", "src") == "about:blank"
        assert big.locator(".rig-view-host").is_hidden()
        assert big.evaluate("() => localStorage.getItem('tribo.view3d')") == "off"
        big.evaluate("location.hash = '#/rig'")
        big.wait_for_selector('[data-tuning="omega0_rad_s"]')
        assert_in_viewport(big, [".rig-state", ".rig-timing", ".rig-tuning", ".rig-params"])
        big.screenshot(path=str(SCREENSHOTS / "rig_1920x1080.png"))
    finally:
        context.close()

    # 1280x800: the same page with the 3D panel in place, viser's client stubbed (it was
    # just shown above; a second load would only cost another WebGL start in software)
    page.route("**/viser/", lambda route: route.fulfill(
        status=200, content_type="text/html",
        body="<body style='background:#0b0e11;color:#8595a4;font:12px sans-serif'>"
             "3D view: viser's client stubbed by this test</body>"))
    open_dashboard(page, live_server, view3d=True)
    page.wait_for_function("() => window.tribo.stats.redraws > 0", timeout=SLOW_MS)
    box = check_live_layout(page)["#rig-view"]
    assert box["width"] > 300 and box["height"] > 180, box
    # every axis labelled with its unit
    labels = page.evaluate("() => window.tribo.live.group.panels.map(p => p.u.axes[1].label)")
    assert labels == ["F_N (N)", "F_T (N)", "μ (–)", "n (rpm)", "z (mm)"]
    ticks = page.evaluate("() => window.tribo.live.group.panels.map(p => "
                          "p.u.axes[0].values(p.u, [10, 12.5], 0, 50, 0.5))")
    assert ticks == [["10.0 s", "12.5 s"]] * 5
    # the latest values: in each panel's head, and all of them in the side card, in sight
    assert page.locator("#live-panels .val").count() == 7
    assert_in_viewport(page, ["#latest-card"])
    page.wait_for_function("() => document.querySelector('#live-t').textContent !== '–'",
                           timeout=SLOW_MS)
    page.screenshot(path=str(SCREENSHOTS / "dashboard_1280x800.png"), timeout=SLOW_MS)


def test_a_tab_whose_rig_listener_throws_never_stops_the_others(page, live_server):
    """A listener of the rig state that throws (one tab's bug) is counted and the others
    still get the update: the Rig tab's rendering goes on."""
    open_dashboard(page, live_server, "#/rig")
    # only the test's own event counts (the page's polls emit 'rig' too, at any moment)
    page.evaluate("""async () => {
      const util = await import('/app/util.js');
      const mine = await (await fetch('/api/rig')).json();
      window.__after = 0;
      window.__errorsBefore = window.tribo.listenerErrors || 0;
      util.on('rig', (s) => { if (s === mine) throw new Error('a broken tab'); });
      util.on('rig', (s) => { if (s === mine) window.__after += 1; });
      util.emit('rig', mine);
    }""")
    assert page.evaluate("() => [window.__after, window.tribo.listenerErrors - "
                         "window.__errorsBefore]") == [1, 1]
