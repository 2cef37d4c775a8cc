"""The Rig tab's configuration form in headless Chromium against a real `tribo serve --pace
5` of its own: a fact refused at its field with the server's message and limit, a valid
value marked as differing from the default and applied after a confirmation, the
simulation-only truth in its own marked group, Apply refused during a run and back to the
defaults. Every wait is for a state of the page or the server, never for a time."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from tests.web.test_dashboard import open_dashboard, wait_run

pytestmark = pytest.mark.usefixtures("no_page_errors")  # a script error fails

RIG_CHANGE_MS = 60_000  # a PUT is answered once the control process runs the new rig
LONG = {"name": "long-hold", "steps": [{"type": "hold", "duration_s": 600}]}


def field_row(page, path: str):
    return page.locator(f'#rig-params tr[data-field="{path}"]')


def rig_value(server, path: str):
    value = server.api("GET", "/api/rig").json()["rig"]
    for key in path.split("."):
        value = value[key]
    return value


def test_a_fact_is_refused_at_its_field_then_marked_and_applied(page, live_server):
    open_dashboard(page, live_server, "#/rig")
    path = "disk.track_radius_m"
    radius = page.locator(f'[data-input="{path}"]')
    radius.wait_for()
    row, apply = field_row(page, path), page.locator("#rig-apply")
    assert row.get_attribute("data-differs") == "false" and radius.input_value() == "0.1"
    assert "≥ 0.001 m and ≤ 1 m" in radius.get_attribute("title")  # the range, in the tooltip
    assert page.inner_text(f'[data-default="{path}"]') == "0.1"
    assert apply.is_disabled()  # nothing changed yet

    # the facts first, with the track radius; then the marked simulation-only group
    kinds = page.eval_on_selector_all("#rig-params fieldset.rig-group",
                                      "gs => gs.map(g => g.dataset.kind)")
    assert kinds == ["fact", "simulation"]
    assert page.locator(f'fieldset[data-kind=fact] [data-field="{path}"]').count() == 1
    legend = page.text_content("fieldset[data-kind=simulation] > legend")
    assert "Simulation only" in legend and "unknown to the controllers" in legend
    for truth in ("friction_pair.mu_static", "vertical.inertia_kgm2", "load_cell.noise_n"):
        assert page.locator(f'fieldset[data-kind=simulation] [data-field="{truth}"]').count() == 1
        assert page.locator(f'fieldset[data-kind=fact] [data-field="{truth}"]').count() == 0
    profile = 'fieldset[data-kind=simulation] table[data-field="disk.profile_um"]'
    assert page.locator(profile).count() == 1

    # out of range: the server's message with the limit at the field, Apply disabled
    radius.fill("5")
    error = page.locator(f'[data-error-for="{path}"]')
    expect(error).to_have_text("must be at most 1 m, got 5")
    server_says = live_server.api("POST", "/api/rig/config/validate",
                                  json={"disk": {"track_radius_m": 5}}).json()
    assert server_says["errors"] == [{"field": path, "message": "must be at most 1 m, got 5"}]
    expect(radius).to_have_class("invalid")
    expect(apply).to_be_disabled()
    assert "refused" in apply.get_attribute("data-reason")
    assert rig_value(live_server, path) == 0.1  # the dry run stored nothing

    # a valid value: no error, marked as differing from the default, Apply enabled
    radius.fill("0.05")
    expect(error).to_be_hidden()
    expect(row).to_have_attribute("data-differs", "true")
    expect(apply).to_be_enabled()
    assert page.is_visible(f'tr[data-field="{path}"] .differs-mark')

    # Apply asks first; Cancel keeps the rig as it is
    apply.click()
    confirm = page.locator("#rig-confirm")
    expect(confirm).to_be_visible()
    assert page.inner_text(f'#rig-confirm [data-change="{path}"]') == f"{path} 0.1 → 0.05 m"
    page.click("#rig-confirm-cancel")
    expect(confirm).to_be_hidden()
    assert rig_value(live_server, path) == 0.1
    apply.click()
    page.click("#rig-confirm-apply")
    expect(page.locator(f'[data-param="{path}"]')).to_have_text("0.05", timeout=RIG_CHANGE_MS)
    assert rig_value(live_server, path) == 0.05
    expect(row).to_have_attribute("data-differs", "true")  # still an override
    expect(apply).to_be_disabled()  # and nothing left to apply
    fields = {f["path"]: f for f in live_server.api("GET", "/api/rig/fields").json()}
    assert fields[path]["differs_from_default"] is True and fields[path]["value"] == 0.05


def test_apply_is_refused_during_a_run_then_a_truth_applied_and_defaults_restored(
        page, live_server):
    open_dashboard(page, live_server, "#/rig")
    path = "friction_pair.mu_static"
    field = page.locator(f'[data-input="{path}"]')
    field.wait_for()
    field.fill("0.5")
    expect(field_row(page, path)).to_have_attribute("data-differs", "true")
    apply = page.locator("#rig-apply")
    expect(apply).to_be_enabled()

    run = live_server.api("POST", "/api/runs", json={"recipe": LONG}).json()
    try:
        wait_run(live_server, run["id"], {"running"})
        expect(apply).to_be_disabled()
        expect(page.locator("#rig-apply-note")).to_have_text(
            f"run {run['id']} is active: the rig can only be changed while idle")
    finally:
        assert live_server.api("POST", f"/api/runs/{run['id']}/abort").status_code == 200
    assert wait_run(live_server, run["id"], {"aborted", "completed", "failed"})[
        "status"] == "aborted"
    expect(page.locator("#rig-apply-note")).to_have_text("")
    expect(apply).to_be_enabled()

    # a simulation-only value is applied like a fact, and said so in the confirmation
    apply.click()
    assert "simulation only" in page.inner_text(f'#rig-confirm [data-change="{path}"]')
    page.click("#rig-confirm-apply")
    expect(page.locator(f'[data-param="{path}"]')).to_have_text("0.5", timeout=RIG_CHANGE_MS)
    assert rig_value(live_server, path) == 0.5

    # back to the reference rig: every mark gone once applied
    page.click("#rig-defaults")
    expect(field_row(page, path)).to_have_attribute("data-differs", "false")
    expect(field).to_have_value("0.45")
    expect(apply).to_be_enabled()
    apply.click()
    page.click("#rig-confirm-apply")
    expect(page.locator(f'[data-param="{path}"]')).to_have_text("0.45", timeout=RIG_CHANGE_MS)
    assert rig_value(live_server, path) == 0.45
    assert not any(f["differs_from_default"]
                   for f in live_server.api("GET", "/api/rig/fields").json())
    assert page.locator("#rig-params .differs").count() == 0


def test_a_dynamic_friction_pair_is_chosen_in_its_group_and_applied(page, live_server):
    """friction_pair.dynamics: the model a choice of the server's values, its parameters
    refused at their fields with the limit, applied as one nested group."""
    open_dashboard(page, live_server, "#/rig")
    model, sigma0 = "friction_pair.dynamics.model", "friction_pair.dynamics.sigma0_per_m"
    select = page.locator(f'fieldset[data-kind=simulation] select[data-input="{model}"]')
    select.wait_for()
    assert page.eval_on_selector(f'select[data-input="{model}"]',
                                 "s => [...s.options].map(o => o.value)") == ["static", "lugre"]
    assert select.input_value() == "static"
    assert "dynamics sigma0" in page.inner_text(f'tr[data-field="{sigma0}"] th')
    field = page.locator(f'[data-input="{sigma0}"]')
    field.fill("10")
    expect(page.locator(f'[data-error-for="{sigma0}"]')).to_have_text(
        "must be at least 1000 1/m, got 10")
    field.fill("100000")
    select.select_option("lugre")
    expect(field_row(page, model)).to_have_attribute("data-differs", "true")
    apply = page.locator("#rig-apply")
    expect(apply).to_be_enabled()
    apply.click()
    page.click("#rig-confirm-apply")
    expect(page.locator(f'[data-param="{model}"]')).to_have_text("lugre",
                                                                 timeout=RIG_CHANGE_MS)
    assert rig_value(live_server, "friction_pair.dynamics") == {
        "model": "lugre", "sigma0_per_m": 1e5, "sigma1_s_per_m": 100.0,
        "normal_force_exponent": 1.0, "normal_force_lag_s": 0.0}
    page.click("#rig-defaults")
    expect(select).to_have_value("static")
    apply.click()
    page.click("#rig-confirm-apply")
    expect(page.locator(f'[data-param="{model}"]')).to_have_text("static",
                                                                 timeout=RIG_CHANGE_MS)
    assert rig_value(live_server, model) == "static"
