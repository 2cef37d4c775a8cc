"""The report page as a browser shows it: the test section, its figures and its plots
drawn (inline SVG with real marks, each a plot's size), reached from the run page, with
nothing refused by the console's content security policy."""

from __future__ import annotations

from tests.web.test_dashboard import open_dashboard, wait_run

RECIPE = {"name": "report-page", "steps": [
    {"type": "touchdown", "force_n": 150},
    {"type": "wear_test", "force_n": 150, "rpm": 120, "distance_m": 4.0},
    {"type": "lift_off"}]}
TEST = {"specimen": {"material": "sintered bronze", "id": "P-7"},
        "counterface": {"material": "grey cast iron", "id": "D-2"}, "lubricant": "dry",
        "ambient": {"temperature_c": 22.5, "humidity_pct": 41}, "tags": ["page"]}


def test_the_report_page_shows_its_plots(page, live_server):
    run_id = live_server.api("POST", "/api/runs", json={"recipe": RECIPE, "test": TEST}
                             ).json()["id"]
    assert wait_run(live_server, run_id, {"completed", "failed", "aborted"},
                    timeout_s=120)["status"] == "completed"
    refused: list[str] = []
    page.on("console", lambda m: refused.append(m.text)
            if "Content Security Policy" in m.text else None)
    missing: list[str] = []
    page.on("response", lambda r: missing.append(r.url) if r.status >= 400 else None)
    open_dashboard(page, live_server, f"#/runs/{run_id}")
    link = page.locator("#dl-report")
    link.wait_for()
    assert link.get_attribute("href") == f"/api/runs/{run_id}/report.html"
    page.goto(f"{live_server.url}/api/runs/{run_id}/report.html")
    text = page.inner_text("body")
    for words in ("sintered bronze", "P-7", "grey cast iron", "dry", "150"):
        assert words in text, words
    plots = page.eval_on_selector_all(
        "svg", "ss => ss.map(s => {const b = s.getBoundingClientRect(); return "
        "[b.width, b.height, s.querySelectorAll('path, line, polyline').length]})")
    assert len(plots) >= 3, plots  # mu against distance, the force, the temperatures
    for width, height, marks in plots:
        assert width > 200 and height > 100 and marks > 5, plots
    assert refused == [] and missing == [], (refused, missing)
