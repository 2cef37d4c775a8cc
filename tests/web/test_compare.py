"""The run history's search, selection and comparison, and the run page's test metadata,
in the dashboard (headless Chromium) against a console of their own in fast pace: two
Stribeck runs of different friction pairs overlaid (points and fits, one colour and one
label each), their materials side by side; a run that never started said so; a long
reason shortened with the whole on demand."""

from __future__ import annotations

import pytest

from tests.liveserver import LiveServer, db_url
from tests.web.test_dashboard import open_dashboard, wait_run
from tribo.server.storage import Store

STRIBECK = {"name": "short-stribeck", "steps": [
    {"type": "touchdown", "force_n": 200},
    {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 0.5,
     "periods": 2, "stribeck": True},
    {"type": "lift_off"}]}
HOLD = {"name": "hold", "steps": [{"type": "hold", "duration_s": 600}]}
PAIRS = [
    {"specimen": {"material": "AISI 52100", "id": "P-1"},
     "counterface": {"material": "grey cast iron", "id": "D-1"}, "lubricant": "dry",
     "ambient": {"temperature_c": 22.5, "humidity_pct": 40}, "tags": ["batch-7"]},
    {"specimen": {"material": "PTFE", "id": "P-2"},
     "counterface": {"material": "AISI 304", "id": "D-2"}, "lubricant": "PAO 8",
     "tags": ["batch-7", "polymer"]},
]
TIMEOUT_S = 90.0
LONG_REASON = ("refused by the control process: " + "the rig model and the recipe disagree "
               "about the load cell's range; " * 8).strip()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("compare")
    srv = LiveServer(tmp, pace="fast")
    srv.tmp = tmp
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def pair_runs(server) -> list[int]:
    ids = []
    for seed, test in enumerate(PAIRS):
        r = server.api("POST", "/api/runs", json={"recipe": STRIBECK, "seed": seed, "test": test})
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    for run_id in ids:
        run = wait_run(server, run_id, {"completed", "failed", "aborted"}, TIMEOUT_S)
        assert run["status"] == "completed", run["reason"]
    return ids


def label(server, run_id: int) -> str:
    run = server.api("GET", f"/api/runs/{run_id}").json()
    return f"run {run_id} · {run['recipe_name']} · {run['test']['specimen']['material']}"


def test_the_comparison_overlays_two_runs_stribeck_curves(page, server, pair_runs,
                                                          no_page_errors):
    a, b = pair_runs
    open_dashboard(page, server, "#/runs")
    for run_id in (b, a):  # the order picked is the order compared
        page.locator(f'#runs-table input.run-select[data-run-id="{run_id}"]').check()
    page.wait_for_function(f"() => window.tribo.runs.selected.join() === '{b},{a}'")
    assert page.inner_text("#runs-compare") == "Compare 2 runs"
    page.click("#runs-compare")
    page.wait_for_function("() => document.querySelector('#view-compare').dataset.loaded "
                           "=== 'true'", timeout=TIMEOUT_S * 1000)
    assert page.evaluate("location.hash") == f"#/runs/compare/{b},{a}"
    assert page.locator("#view-run").is_hidden() and page.locator("#view-compare").is_visible()
    assert page.get_attribute('#tabs a[data-tab="runs"]', "class") == "active"

    host = page.locator("#cmp-stribeck")
    measured = host.locator('g.xy-series[data-kind="measured"]')
    fits = host.locator('g.xy-series[data-kind="fit"]')
    assert measured.count() == 2 and fits.count() == 2
    for i, run_id in enumerate((b, a)):
        results = server.api("GET", f"/api/runs/{run_id}/results").json()
        pts = results["stribeck_points"]
        n = sum(1 for v, mu in zip(pts["sliding_speed_m_s"], pts["friction_coefficient"],
                                   strict=True) if v is not None and mu is not None)
        assert n > 20
        series = measured.nth(i)
        assert series.get_attribute("data-run-id") == str(run_id)
        assert series.get_attribute("data-label") == label(server, run_id)
        assert series.locator("circle").count() == n  # every measured point drawn
        fit = fits.nth(i)
        assert fit.get_attribute("data-run-id") == str(run_id)
        assert fit.locator("path").count() == 1
        # the fit line is drawn in the run's colour, the same as its points
        colour = series.locator("circle").first.get_attribute("fill")
        assert fit.locator("path").get_attribute("stroke") == colour
    colours = [measured.nth(i).locator("circle").first.get_attribute("fill") for i in (0, 1)]
    assert colours[0] != colours[1]
    legend = host.locator(".xy-legend").inner_text()
    assert label(server, a) in legend and label(server, b) in legend

    # the other charts: one μ-distance line and one specimen-temperature line per run
    assert page.locator('#cmp-mu g.xy-series[data-kind="mu"]').count() == 2
    assert int(page.get_attribute("#cmp-mu", "data-points")) > 100
    temps = page.locator('#cmp-temp-specimen g.xy-series[data-kind="specimen_temp_c"]')
    assert temps.count() == 2

    # the table: both runs' materials and figures side by side
    for run_id, test in ((b, PAIRS[1]), (a, PAIRS[0])):
        cell = page.locator(f'#cmp-table td[data-field="specimen"][data-run-id="{run_id}"]')
        assert cell.inner_text() == f"{test['specimen']['material']}, id {test['specimen']['id']}"
        disk = page.locator(f'#cmp-table td[data-field="counterface"][data-run-id="{run_id}"]')
        assert test["counterface"]["material"] in disk.inner_text()
        lube = page.locator(f'#cmp-table td[data-field="lubricant"][data-run-id="{run_id}"]')
        assert lube.inner_text() == test["lubricant"]
        fit = server.api("GET", f"/api/runs/{run_id}/results").json()["stribeck_fit"]
        stribeck = page.locator(f'#cmp-table td[data-field="stribeck"][data-run-id="{run_id}"]')
        first = stribeck.inner_text().splitlines()[0]
        assert first.startswith("μ_s ") and float(first.split()[1]) == pytest.approx(
            fit["mu_static"], abs=1e-4)
        load = page.locator(f'#cmp-table td[data-field="load"][data-run-id="{run_id}"]')
        assert load.inner_text() == "200 N"
    headers = page.eval_on_selector_all("#cmp-table th[data-run-id]",
                                        "hs => hs.map(h => h.dataset.runId)")
    assert headers == [str(b), str(a)]
    timing = page.evaluate("() => window.tribo.compare")
    assert timing["fetchMs"] is not None and timing["drawMs"] is not None

    # a run of the comparison opens its page: the test metadata and 1-based step numbers
    page.click(f'#cmp-table th[data-run-id="{a}"] a')
    page.wait_for_function(f"() => location.hash === '#/runs/{a}' && "
                           "document.querySelector('#view-run').dataset.loaded === 'true'")
    assert page.locator("#view-compare").is_hidden()
    assert page.inner_text('#run-test dd[data-key="specimen"]') == "AISI 52100, id P-1"
    assert page.inner_text('#run-test dd[data-key="counterface"]') == "grey cast iron, id D-1"
    assert page.inner_text('#run-test dd[data-key="lubricant"]') == "dry"
    assert page.inner_text('#run-test dd[data-key="ambient"]') == "22.5 °C, 40 % RH"
    steps = page.eval_on_selector_all("#run-figures tr.step-row th",
                                      "cells => cells.map(c => c.firstChild.textContent + "
                                      "c.childNodes[1].textContent)")
    # the recipe's steps, then the safe stop that ends every run (unnumbered, as elsewhere)
    assert steps == ["step 1 touchdown", "step 2 harmonic_speed", "step 3 lift_off",
                     "safe stop (after step 3)"]
    started = page.inner_text('#run-info dd[data-key="started"]')
    assert len(started) == 19 and started[4] == "-" and started[13] == ":"  # a date and a time


def test_the_history_is_searched_and_filtered_by_the_test_section(page, server, pair_runs):
    a, b = pair_runs
    open_dashboard(page, server, "#/runs")
    row = page.locator(f'#runs-table tr[data-run-id="{b}"]')
    row.wait_for()
    assert row.locator('td[data-col="materials"]').inner_text() == "PTFE on AISI 304 · PAO 8"
    assert row.locator('td[data-col="tags"] .tag').all_inner_texts() == ["batch-7", "polymer"]

    page.fill("#runs-material", "ptfe")  # the whole name, case ignored
    page.wait_for_function("() => window.tribo.runs.search.material === 'ptfe' && "
                           "window.tribo.runs.total === 1")
    assert page.eval_on_selector_all("#runs-table tr[data-run-id]",
                                     "rows => rows.map(r => Number(r.dataset.runId))") == [b]
    page.fill("#runs-material", "")
    page.fill("#runs-tag", "batch-7")
    page.wait_for_function("() => window.tribo.runs.search.tag === 'batch-7' && "
                           "window.tribo.runs.search.material === undefined && "
                           "window.tribo.runs.total === 2")
    page.fill("#runs-tag", "")
    page.fill("#runs-q", "cast iron")  # each word anywhere in the test section
    page.wait_for_function("() => window.tribo.runs.search.q === 'cast iron' && "
                           "window.tribo.runs.total === 1")
    assert page.eval_on_selector_all("#runs-table tr[data-run-id]",
                                     "rows => rows.map(r => Number(r.dataset.runId))") == [a]
    # a search the server refuses is said next to the fields (a control character)
    page.fill("#runs-q", "")
    page.evaluate("() => { const q = document.querySelector('#runs-q'); q.value = 'a\\u0007b'; "
                  "q.dispatchEvent(new Event('input')); }")
    error = page.locator("#runs-search-error")
    error.wait_for(state="visible")
    assert error.inner_text().startswith("q: ")


def test_a_run_that_never_started_says_so(page, server, pair_runs):
    """A run cancelled in the queue has no trace: its page says so (no empty charts, no
    "0 points (1 in 8 of N samples)", no CSV of a header alone); a long reason is
    shortened, the whole on demand, in the list and on the page."""
    hold = server.api("POST", "/api/runs", json={"recipe": HOLD}).json()["id"]
    assert wait_run(server, hold, {"running"})["status"] == "running"
    queued = server.api("POST", "/api/runs", json={"recipe": HOLD}).json()["id"]
    cancelled = server.api("DELETE", f"/api/runs/{queued}")
    assert cancelled.status_code == 200 and cancelled.json()["started_at"] is None
    # a run refused before it started with a long reason, as the store keeps it (queued
    # while another is active: the console offers nothing meanwhile)
    with Store(db_url(server.tmp)) as store:
        refused = store.create_run({"name": "refused", "steps": []}, {}, seed=0)["id"]
        store.set_status(refused, "failed", reason=LONG_REASON)
    assert server.api("POST", f"/api/runs/{hold}/abort").status_code == 200
    wait_run(server, hold, {"aborted"})

    open_dashboard(page, server, f"#/runs/{queued}")
    page.wait_for_function("() => document.querySelector('#view-run').dataset.loaded === 'true'")
    assert page.inner_text("#run-panels").startswith("this run did not start (aborted")
    assert page.inner_text("#run-trace-note") == ""
    assert page.locator("#dl-trace").is_hidden()
    assert page.evaluate("() => window.tribo.run.ran") is False
    assert page.locator("#run-panels canvas").count() == 0
    assert page.inner_text("#run-figures") == "no figures: the run did not start"

    page.evaluate(f"location.hash = '#/runs/{refused}'")
    page.wait_for_function(f"() => window.tribo.run.id === {refused} && "
                           "document.querySelector('#view-run').dataset.loaded === 'true'")
    reason = page.locator('#run-info dd[data-key="reason"] details')
    summary = reason.locator("summary").inner_text()
    assert summary.endswith("…") and len(summary) <= 161 and LONG_REASON.startswith(summary[:-1])
    assert not reason.locator(".reason-full").is_visible()
    reason.locator("summary").click()
    assert reason.locator(".reason-full").inner_text() == LONG_REASON

    # in the list: shortened too, opened without leaving the list
    page.evaluate("location.hash = '#/runs'")
    page.fill("#runs-q", "refused")
    page.wait_for_function("() => window.tribo.runs.search.q === 'refused' && "
                           "window.tribo.runs.total >= 1")
    cell = page.locator(f'#runs-table tr[data-run-id="{refused}"] td.reason details')
    short = cell.locator("summary").inner_text()
    assert short.endswith("…") and len(short) <= 81
    cell.locator("summary").click()
    assert cell.locator(".reason-full").inner_text() == LONG_REASON
    assert page.evaluate("location.hash") == "#/runs"
