"""The run page's step plots in headless Chromium against a `tribo serve --pace fast` of its
own on a LuGre pair: a harmonic_force step's friction against the normal force and its
learning feedforward's progress, an
oscillation step's friction loop and a presliding step's loop, drawn with every
phase-averaged point the run recorded, and no card for a run without such a step. Every wait
is for a state of the page or the server, never for a time."""

from __future__ import annotations

import json

import pytest

from tests.liveserver import LiveServer
from tests.web.test_dashboard import open_dashboard, wait_run

pytestmark = pytest.mark.usefixtures("no_page_errors")  # a script error fails

SWEEP = {"name": "harmonic-force", "controller": {"learning": True}, "steps": [
    {"type": "touchdown", "force_n": 200},
    {"type": "harmonic_force", "force_n": 200, "amplitude_n": 50, "frequency_hz": 2,
     "periods": 12, "rpm": 30},
    {"type": "oscillation", "amplitude_mm": 5, "frequency_hz": 1, "cycles": 3},
    {"type": "presliding", "amplitude_um": 1, "frequency_hz": 2, "cycles": 4},
    {"type": "lift_off"}]}


@pytest.fixture(scope="module")
def fast_server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("console")
    rig = tmp / "lugre.json"  # a pair with presliding (the static one has none)
    rig.write_text(json.dumps({"friction_pair": {"dynamics": {"model": "lugre"}}}))
    server = LiveServer(tmp, pace="fast", args=("--rig", str(rig)))
    yield server
    server.stop()


def open_run(page, server, run_id: int) -> None:
    open_dashboard(page, server, f"#/runs/{run_id}")
    page.wait_for_function(f"() => location.hash === '#/runs/{run_id}' && "
                           "document.querySelector('#view-run').dataset.loaded === 'true'")


def test_dynamic_friction_steps_draw_their_loops(page, fast_server):
    run = fast_server.api("POST", "/api/runs", json={"recipe": SWEEP}).json()
    assert wait_run(fast_server, run["id"], {"completed", "failed", "aborted"},
                    timeout_s=120)["status"] == "completed"
    results = fast_server.api("GET", f"/api/runs/{run['id']}/results").json()
    step = next(s for s in results["figures"] if s["type"] == "harmonic_force")
    recorded = len(step["plot"]["normal_force_n"])
    assert recorded == 100

    open_run(page, fast_server, run["id"])
    host = page.locator("#run-step-plots")
    assert host.get_attribute("data-plots") == "5"
    assert page.locator("#run-step-plots").is_visible()
    titles = page.eval_on_selector_all("#run-step-plots .xy-host",
                                       "ns => ns.map(n => n.dataset.plot)")
    assert titles[0].startswith("harmonic force (step 2): μ against F_N")
    assert titles[1].startswith("harmonic force (step 2): F_T against F_N, friction lag")
    # the learning's progress: a point per window of a disk revolution (2 s, 4 periods)
    learning = step["plot"]["learning"]
    assert learning["end_period"] == [4, 8, 12]  # the last ends with the step
    assert learning["error_pct"][1] < 0.6 * learning["error_pct"][0]
    assert titles[2].startswith("harmonic force (step 2): learning, not converged (")
    titles = titles[:2] + titles[3:]
    assert titles[2].startswith("oscillation (step 3): friction loop, ")
    assert "did not follow" not in titles[2]
    presliding = next(s for s in results["figures"] if s["type"] == "presliding")
    stiffness = presliding["figures"]["stiffness_n_per_m"]
    assert 0.9 * 5e4 * 200 < stiffness < 1.1 * 5e4 * 200  # sigma0 F_n of the rig's pair
    assert titles[3].startswith("presliding (step 4): F_T against displacement, stiffness ")
    assert "did not follow" not in titles[3]
    drawn = page.eval_on_selector_all("#run-step-plots .xy-host",
                                      "ns => ns.map(n => Number(n.dataset.points))")
    assert drawn == [recorded, recorded, 2 * 3, 100,
                     len(presliding["plot"]["displacement_um"])]
    assert drawn[4] >= 95

    # a run without such a step: no card
    plain = fast_server.api("POST", "/api/runs", json={"recipe": {
        "name": "plain", "steps": [{"type": "hold", "duration_s": 0.2}]}}).json()
    assert wait_run(fast_server, plain["id"], {"completed", "failed", "aborted"},
                    timeout_s=60)["status"] == "completed"
    open_run(page, fast_server, plain["id"])
    assert host.get_attribute("data-plots") == "0"
    assert not page.locator("#run-step-plots").is_visible()
