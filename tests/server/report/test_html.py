"""GET /api/runs/{id}/report.html: one page that stands alone, with the run's values as
the report prints them and one inline SVG per plot."""

from __future__ import annotations

import re

from tests.server.report.conftest import TEST
from tribo.server.report import present
from tribo.server.report.content import build_content, from_store
from tribo.server.report.plots import plots


def test_the_page_states_the_test_and_its_figures(lab):
    r = lab.client.get(f"/api/runs/{lab.run['id']}/report.html")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/html")
    assert r.headers["content-disposition"] == (
        f'inline; filename="run-{lab.run["id"]}-report.html"')
    page = r.text
    assert "script-src 'self'" in r.headers["content-security-policy"]
    assert "<script" not in page  # nothing the console's CSP would block
    assert TEST["specimen"]["material"] in page
    assert "grey cast iron &lt;GG25&gt; &amp; co" in page  # text, never markup
    assert "Ana Kovač" in page and "wear, g99" in page
    assert "<td>120.0</td>" not in page  # the load is in a list of loads...
    assert "<td>100.0, 120.0</td>" in page  # ...as the report prints it
    wear = next(s for s in lab.run["summary"]["steps"] if s["type"] == "wear_test")
    f = wear["figures"]
    assert f">{present.mu(f['mu_mean'])}<" in page and f">{present.mu(f['mu_std'])}<" in page
    assert f">{present.fixed(f['wear_depth_um'], 2)}<" in page
    assert "2026" in page or re.search(r"\d{4}-\d{2}-\d{2} \d{2}:\d{2}:\d{2} UTC", page)


def test_one_svg_per_plot(lab):
    page = lab.client.get(f"/api/runs/{lab.run['id']}/report.html").text
    drawn = plots(build_content(from_store(lab.store, lab.run["id"])))
    assert [p.id for p in drawn] == ["mu_vs_distance", "normal_force", "temperatures",
                                     "stribeck"]
    figures = re.findall(r'<figure id="plot-([a-z_]+)">\s*<svg', page)
    assert figures == [p.id for p in drawn]
    assert page.count("<svg") == len(drawn)
    assert "friction coefficient μ" in page  # the SVG keeps its text as text


def test_a_run_that_failed_before_it_started_says_so(lab):
    r = lab.client.get(f"/api/runs/{lab.failed['id']}/report.html")
    assert r.status_code == 200, r.text
    page = r.text
    assert "The run failed before it started: the control process refused" in page
    assert "<details" in page and lab.failed["reason"] in page  # the whole reason on demand
    assert "<svg" not in page and "Friction coefficient per step" not in page


def test_unknown_and_unfinished_runs_are_refused(lab):
    r = lab.client.get("/api/runs/99999/report.html")
    assert r.status_code == 404 and r.json() == {"detail": "no run 99999"}
    r = lab.client.get(f"/api/runs/{lab.queued['id']}/report.html")
    assert r.status_code == 409 and "is queued" in r.json()["detail"]
    assert lab.client.get("/api/runs/0/report.html").status_code == 422


def test_the_page_states_the_runs_loop_timing(lab):
    """The run's loop timing as its summary kept it (fast pace here: unpaced, so no
    deadline can be missed), printed as the report prints every value."""
    timing = lab.run["summary"]["loop_timing"]
    assert timing["paced"] is False and timing["periods_timed"] == lab.run["summary"][
        "samples"]
    page = lab.client.get(f"/api/runs/{lab.run['id']}/report.html").text
    assert "Loop timing" in page and "fast (unpaced)" in page
    for label, value in (("Missed deadlines", present.text(timing["missed_deadlines"])),
                         ("Skipped periods", present.text(timing["skipped_periods"])),
                         ("Period p99 (ms)", present.fixed(timing["p99_period_ms"], 2)),
                         ("Worst period (ms)", present.fixed(timing["worst_period_ms"], 2))):
        assert re.search(rf"<th[^>]*>{re.escape(label)}</th>\s*<td[^>]*>{re.escape(value)}<",
                         page), (label, value)


def test_a_starved_runs_timing_is_in_its_report(lab):
    """A run whose summary says the loop missed deadlines (as a starved machine's does):
    the report's Loop timing section states them."""
    source = from_store(lab.store, lab.run["id"])
    source.run = {**source.run, "summary": {**source.run["summary"], "loop_timing": {
        "paced": True, "period_ms": 2.0, "periods_timed": 90000, "missed_deadlines": 2729,
        "skipped_periods": 13814, "p50_period_ms": 2.0, "p99_period_ms": 4.51,
        "worst_period_ms": 346.27}}}
    (section,) = [s for s in present.sections(build_content(source))
                  if s["id"] == "loop_timing"]
    assert dict(section["rows"]) == {
        "Pace": "real time or a factor of it", "Period (ms)": "2.000",
        "Missed deadlines": "2729", "Skipped periods": "13814", "Period p50 (ms)": "2.00",
        "Period p99 (ms)": "4.51", "Worst period (ms)": "346.27"}
    source.run["summary"].pop("loop_timing")  # a run from before: no section, no error
    assert not [s for s in present.sections(build_content(source)) if s["id"] == "loop_timing"]
