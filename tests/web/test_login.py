"""Accounts in the dashboard (headless Chromium against a real `tribo serve`): the login page
of a console with accounts, the server's message for a wrong password, what each role may
press (the rest disabled, saying which role it needs), a 403's message shown, the Audit tab
of an admin, log out; and the local-mode notice of a console without accounts.

The accounts are made with the command line (`tribo user add`) on the console's database
before it starts. Every wait is for a state of the page or of the server."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import expect

from tests.liveserver import LiveServer, db_url
from tests.waiting import wait_for, wait_until

pytestmark = pytest.mark.usefixtures("no_page_errors")  # a script error or CSP refusal fails

PASSWORDS = {"ada": "ada-secret-1", "otto": "otto-secret-1", "vera": "vera-secret-1"}
ROLES = {"ada": "admin", "otto": "operator", "vera": "viewer"}
SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 1.0},
                                    {"type": "lift_off"}]}
LONG = {"name": "long-spin", "steps": [{"type": "touchdown", "force_n": 150},
                                       {"type": "disk_speed", "rpm": 100, "duration_s": 600}]}
WRONG = "wrong account name or password"
TIMEOUT_S = 60.0
# controls a viewer may not use, and the role each needs
OPERATOR_CONTROLS = ["#rc-queue-saved", "#rc-queue-paste", "#rc-abort", "#ed-save",
                     "#ed-validate", "#ed-queue", "#commission-run"]
ADMIN_CONTROLS = ["#model-activate", "#rig-apply"]


def add_user(tmp: Path, name: str, role: str, password: str) -> None:
    exe = Path(sys.executable).with_name("tribo")
    done = subprocess.run([str(exe), "user", "add", name, "--role", role, "--password-stdin",
                           "--db", db_url(tmp)], input=f"{password}\n", text=True,
                          capture_output=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A console with an admin, an operator and a viewer."""
    tmp = tmp_path_factory.mktemp("accounts")
    for name, role in ROLES.items():
        add_user(tmp, name, role, PASSWORDS[name])
    srv = LiveServer(tmp)
    yield srv
    srv.stop()


def client(server, name: str) -> httpx.Client:
    """An API client logged in as `name` (a session cookie; Origin as a browser sends it)."""
    c = httpx.Client(base_url=server.url, headers={"origin": server.url}, timeout=30)
    r = c.post("/api/auth/login", json={"name": name, "password": PASSWORDS[name]})
    assert r.status_code == 200, r.text
    return c


def wait_run(api: httpx.Client, run_id: int, statuses: set[str]) -> dict:
    return wait_for(f"run {run_id} to be {sorted(statuses)}",
                    lambda: api.get(f"/api/runs/{run_id}").json(),
                    lambda run: run["status"] in statuses, TIMEOUT_S, interval_s=0.1)


def open_login(page, server, route: str = "#/live") -> None:
    page.goto(f"{server.url}/?view3d=0{route}", wait_until="commit")
    expect(page.locator("#login")).to_be_visible()


def log_in(page, name: str, password: str | None = None) -> None:
    page.fill("#login-name", name)
    page.fill("#login-password", PASSWORDS[name] if password is None else password)
    page.click("#login-submit")


def logged_in(page, server, name: str, route: str = "#/live") -> None:
    open_login(page, server, route)
    log_in(page, name)
    page.wait_for_function("() => window.tribo.ready === true")
    expect(page.locator("#user-name")).to_have_text(f"{name} · {ROLES[name]}")


def test_the_login_page_then_a_wrong_password_gets_the_servers_message(page, server):
    open_login(page, server)
    # nothing of the dashboard before a login: no tabs, no stream, no view started
    assert page.locator("#top").is_hidden() and page.locator("main").is_hidden()
    assert page.evaluate("() => window.tribo.ready") is False
    assert page.evaluate("() => window.tribo.auth.state") == "login"
    assert page.get_attribute("#login-password", "type") == "password"

    log_in(page, "otto", "not-the-password")
    expect(page.locator("#login-error")).to_have_text(WRONG)
    assert page.input_value("#login-password") == ""  # not kept in the page
    assert page.locator("#login").is_visible() and page.locator("#top").is_hidden()
    assert page.evaluate("() => localStorage.length + sessionStorage.length") == 0


def test_an_operator_logs_in_queues_a_run_that_completes_and_aborts_another(page, server):
    logged_in(page, server, "otto")
    expect(page.locator("#login")).to_be_hidden()
    expect(page.locator("#user-rig")).to_have_text("rig: default")
    expect(page.locator("#logout")).to_be_visible()
    expect(page.locator("#local-mode")).to_be_hidden()
    expect(page.locator('#tabs a[data-tab="audit"]')).to_be_hidden()  # admins only
    # operator controls usable, admin-only ones disabled saying so
    expect(page.locator("#estop")).to_be_enabled()
    expect(page.locator("#rc-queue-paste")).to_be_enabled()
    for sel in ADMIN_CONTROLS:
        expect(page.locator(sel)).to_be_disabled()
        expect(page.locator(sel)).to_have_attribute("title",
                                                    "needs the admin role (otto is operator)")
    # the password: neither kept in the form nor stored by the page
    assert page.input_value("#login-password") == ""
    assert PASSWORDS["otto"] not in page.evaluate(
        "() => JSON.stringify(localStorage) + JSON.stringify(sessionStorage) + document.cookie")

    # queued through the page; its run page says who queued it once it has completed
    page.fill("#rc-paste", json.dumps(SHORT))
    page.click("#rc-queue-paste")
    page.wait_for_function("() => document.querySelector('#rc-result').dataset.runId")
    run_id = int(page.get_attribute("#rc-result", "data-run-id"))
    page.evaluate(f"location.hash = '#/runs/{run_id}'")
    expect(page.locator("#run-status")).to_have_attribute("data-status", "completed",
                                                          timeout=TIMEOUT_S * 1000)
    expect(page.locator('#run-info dd[data-key="queued by"]')).to_have_text("otto")
    assert page.locator('#run-info dd[data-key="stopped by"]').count() == 0

    # a long run aborted from the page: the history says who stopped it
    page.evaluate("location.hash = '#/live'")
    page.fill("#rc-paste", json.dumps(LONG))
    page.click("#rc-queue-paste")
    page.wait_for_function(f"() => Number(document.querySelector('#rc-result').dataset.runId)"
                           f" > {run_id}")
    long_id = int(page.get_attribute("#rc-result", "data-run-id"))
    page.wait_for_function(f"() => window.tribo.state.run && window.tribo.state.run.id === "
                           f"{long_id}", timeout=TIMEOUT_S * 1000)
    page.once("dialog", lambda d: d.accept())
    page.click("#rc-abort")
    page.evaluate("location.hash = '#/runs'")
    row = page.locator(f'#runs-table tr[data-run-id="{long_id}"][data-status="aborted"]')
    expect(row).to_be_visible(timeout=TIMEOUT_S * 1000)
    expect(row.locator("td[data-col=queued_by]")).to_have_text("otto")
    expect(row.locator("td[data-col=stopped_by]")).to_have_text("otto")
    page.evaluate(f"location.hash = '#/runs/{long_id}'")
    expect(page.locator('#run-info dd[data-key="stopped by"]')).to_have_text("otto")


def test_a_viewer_sees_the_controls_disabled_and_a_refusal_said(page, server):
    logged_in(page, server, "vera")
    for sel in OPERATOR_CONTROLS:
        control = page.locator(sel)
        expect(control).to_be_disabled()
        expect(control).to_have_attribute("title", "needs the operator role (vera is viewer)")
    for sel in ADMIN_CONTROLS:
        expect(page.locator(sel)).to_have_attribute("title",
                                                    "needs the admin role (vera is viewer)")
    expect(page.locator('#tabs a[data-tab="audit"]')).to_be_hidden()
    # the recipe editor does not ask for a validation the viewer would be refused
    page.evaluate("location.hash = '#/recipes'")
    expect(page.locator("#ed-status")).to_contain_text("needs the operator role")
    for sel in ("#ed-update", "#ed-delete"):
        expect(page.locator(sel)).to_be_disabled()

    # stopping is always safe: a viewer's E-STOP is enabled and sent (button and Escape);
    # the reset stays an operator's
    page.evaluate("location.hash = '#/live'")
    estop = page.locator("#estop")
    expect(estop).to_be_enabled()
    assert "needs the operator role" not in (estop.get_attribute("title") or "")
    expect(page.locator("#estop-reset")).to_have_attribute(
        "title", "needs the operator role (vera is viewer)")
    for press in (lambda: estop.click(), lambda: page.keyboard.press("Escape")):
        with page.expect_request(lambda r: r.url.endswith("/api/estop")
                                 and r.method == "POST"):
            press()
        expect(page.locator("#estop-result")).not_to_contain_text("not sent")
    otto = client(server, "otto")  # an accepted stop latched: released for the next tests

    def released() -> bool:  # reset as soon as the rig is safe
        state = otto.get("/api/estop").json()
        if state["latched"] and state["resettable"]:
            assert otto.post("/api/estop/reset").status_code == 200
        return not state["latched"]

    wait_until(released, TIMEOUT_S, lambda: f"the latch released: {otto.get('/api/estop').json()}")

    # a refused action (sent anyway, as a stale page might): the server's message is shown
    page.fill("#rc-paste", json.dumps(SHORT))
    page.evaluate("() => window.tribo.control.queuePasted()")
    refusal = "this needs the operator role; vera is viewer"
    expect(page.locator("#rc-result")).to_have_text(refusal)
    expect(page.locator("#message")).to_contain_text(refusal)


def test_a_session_that_ends_brings_the_login_back_without_a_reload(page, server):
    logged_in(page, server, "otto")
    page.evaluate("() => { window.__samePage = true; }")
    page.context.clear_cookies()  # as an expired session: the next API call answers 401
    expect(page.locator("#login")).to_be_visible(timeout=TIMEOUT_S * 1000)
    expect(page.locator("#login-status")).to_have_text("your session has ended: log in again")
    assert page.input_value("#login-name") == "otto"
    assert page.locator("#top").is_hidden()
    log_in(page, "otto")
    expect(page.locator("#top")).to_be_visible()
    assert page.evaluate("() => window.__samePage") is True
    expect(page.locator("#conn")).to_have_attribute("data-state", "open",
                                                    timeout=TIMEOUT_S * 1000)


# records what the page showed between two checks: whether the unreachable banner was ever
# unhidden, and the live pill's states (consecutive repeats dropped)
WATCH_JS = """() => {
  const banner = document.querySelector('#server-gone');
  const conn = document.querySelector('#conn');
  const seen = window.__seen = {banner: false, conn: [conn.dataset.state]};
  new MutationObserver(() => { if (!banner.hidden) seen.banner = true; })
    .observe(banner, {attributes: true, attributeFilter: ['hidden']});
  new MutationObserver(() => {
    const s = conn.dataset.state;
    if (seen.conn[seen.conn.length - 1] !== s) seen.conn.push(s);
  }).observe(conn, {attributes: true, attributeFilter: ['data-state']});
}"""


def test_a_session_ended_server_side_closes_the_stream_into_the_login_page(page, server):
    """The console closes the live stream (1008) once its session has ended: the page brings
    the login page, not the unreachable banner, holds the stream meanwhile and reconnects it
    once after the next login. The API answers 503 in between, so that the stream's close,
    not a poll's 401, is what brings the login page."""
    logged_in(page, server, "vera")
    conn = page.locator("#conn")
    expect(conn).to_have_attribute("data-state", "open", timeout=TIMEOUT_S * 1000)
    page.wait_for_function("() => window.tribo.stats.frames > 0", timeout=TIMEOUT_S * 1000)
    assert page.evaluate("() => document.querySelector('#server-gone').hidden") is True
    page.evaluate(WATCH_JS)
    page.route("**/api/**", lambda route: route.fulfill(
        status=503, content_type="application/json", body='{"detail": "held by the test"}'))

    # the page's session logged out from another client (its cookie, another connection)
    cookie = {c["name"]: c["value"] for c in page.context.cookies()}["tribo_session"]
    out = httpx.post(f"{server.url}/api/auth/logout", cookies={"tribo_session": cookie},
                     headers={"origin": server.url}, timeout=30)
    assert out.status_code < 300, out.text
    expect(page.locator("#login-form")).to_be_visible(timeout=TIMEOUT_S * 1000)
    expect(page.locator("#login-status")).to_have_text("your session has ended: log in again")
    shown = page.evaluate("""() => ({hidden: document.querySelector('#server-gone').hidden,
      server: document.body.dataset.server, seen: window.__seen, held: window.tribo.live.held,
      close: window.tribo.stats.lastClose, connected: window.tribo.stats.connected,
      connects: window.tribo.stats.connects, frames: window.tribo.stats.frames})""")
    assert shown["seen"]["banner"] is False and shown["hidden"] is True, shown
    assert shown["server"] == "up", shown
    assert shown["close"]["code"] == 1008 and "log in again" in shown["close"]["reason"], shown
    assert shown["held"] is True and shown["connected"] is False, shown
    assert shown["seen"]["conn"] == ["open", "ended"], shown  # no reconnecting meanwhile
    assert page.input_value("#login-name") == "vera"

    page.unroute("**/api/**")
    log_in(page, "vera")
    expect(page.locator("#top")).to_be_visible()
    expect(conn).to_have_attribute("data-state", "open", timeout=TIMEOUT_S * 1000)
    page.wait_for_function(f"() => window.tribo.stats.frames > {shown['frames']}",
                           timeout=TIMEOUT_S * 1000)
    after = page.evaluate("() => ({seen: window.__seen, connects: window.tribo.stats.connects,"
                          " hidden: document.querySelector('#server-gone').hidden})")
    assert after["connects"] == shown["connects"] + 1, after  # reconnected once
    assert after["seen"]["conn"] == ["open", "ended", "connecting", "open"], after
    assert after["seen"]["banner"] is False and after["hidden"] is True, after


def test_a_401_of_the_trace_download_brings_the_login_page(page, server):
    otto = client(server, "otto")
    run = otto.post("/api/runs", json={"recipe": SHORT})
    assert run.status_code == 201, run.text
    run_id = run.json()["id"]
    wait_run(otto, run_id, {"completed", "failed", "aborted"})
    logged_in(page, server, "vera")
    # the trace alone answers 401 (as a session that ended just then)
    page.route("**/trace.csv*", lambda route: route.fulfill(
        status=401, content_type="application/json", body='{"detail": "log in"}'))
    page.evaluate(f"location.hash = '#/runs/{run_id}'")
    expect(page.locator("#login-form")).to_be_visible(timeout=TIMEOUT_S * 1000)
    expect(page.locator("#login-status")).to_have_text("your session has ended: log in again")
    assert "HTTP 401" not in page.locator("#run-trace-note").text_content()
    page.unroute("**/trace.csv*")
    log_in(page, "vera")
    expect(page.locator("#top")).to_be_visible()
    page.wait_for_function("() => window.tribo.run && window.tribo.run.tracePoints > 0",
                           timeout=TIMEOUT_S * 1000)


def test_the_audit_view_keeps_nothing_of_the_last_account(page, server):
    logged_in(page, server, "ada", "#/audit")
    page.wait_for_function("() => window.tribo.audit.loads > 0")
    expect(page.locator("#audit-count")).not_to_have_text("")
    expect(page.locator("#audit-table tr[data-audit-id]").first).to_be_attached()
    page.fill("#audit-actor", "ada")
    page.press("#audit-actor", "Enter")
    page.wait_for_function("() => window.tribo.audit.query === 'actor=ada'")
    page.context.clear_cookies()  # the session ends: the next API call answers 401
    expect(page.locator("#login")).to_be_visible(timeout=TIMEOUT_S * 1000)
    # cleared as the login page comes, whoever logs in next
    for sel in ("#audit-count", "#audit-range", "#audit-error"):
        assert page.locator(sel).text_content() == "", sel
    assert page.locator("#audit-table tr").count() == 0
    assert page.input_value("#audit-actor") == ""
    log_in(page, "vera")
    expect(page.locator("#user-name")).to_have_text("vera · viewer")
    expect(page.locator("#audit-table")).to_contain_text("the audit trail needs the admin role")
    for sel in ("#audit-count", "#audit-range"):
        assert page.locator(sel).text_content() == "", sel
    assert page.locator("#audit-table tr[data-audit-id]").count() == 0


def test_an_admin_sees_the_audit_trail_filters_and_pages_it(page, server):
    otto = client(server, "otto")
    run = otto.post("/api/runs", json={"recipe": SHORT})
    assert run.status_code == 201, run.text
    run_id = run.json()["id"]
    wait_run(otto, run_id, {"completed", "failed", "aborted"})
    assert otto.post("/api/auth/login", json={"name": "vera", "password": "nope"}
                     ).status_code == 401

    logged_in(page, server, "ada")
    tab = page.locator('#tabs a[data-tab="audit"]')
    expect(tab).to_be_visible()
    expect(page.locator("#model-activate")).to_have_attribute(
        "title", "tune the runs queued from now on with the selected version")
    tab.click()
    page.wait_for_function("() => window.tribo.audit.loads > 0")
    table = page.locator("#audit-table")
    queued = table.locator('tr[data-action="run.queue"][data-actor="otto"]').filter(
        has_text=f"run {run_id}")
    expect(queued).to_have_count(1)
    cells = queued.locator("td")
    assert cells.nth(2).inner_text() == "session"
    assert cells.nth(3).inner_text() == "127.0.0.1"
    assert cells.nth(6).inner_text() == "201"
    # the time with its date
    assert len(cells.nth(0).inner_text()) >= len("2025-01-01 00:00:00")
    assert cells.nth(0).inner_text()[:4].isdigit() and cells.nth(0).inner_text()[4] == "-"
    for name in ("otto", "ada"):
        expect(table.locator(f'tr[data-action="login"][data-actor="{name}"]'
                             '[data-refused="false"]').first).to_be_visible()
    # the detail: summarised, the JSON on demand
    detail = queued.locator("details")
    expect(detail.locator("pre")).to_be_hidden()
    detail.locator("summary").click()
    expect(detail.locator("pre")).to_be_visible()
    shown = json.loads(detail.locator("pre").inner_text())
    assert isinstance(shown, dict) and shown

    # filters: refused only (the failed login), an actor, an action, a start date
    page.check("#audit-refused")
    page.wait_for_function("() => window.tribo.audit.query === 'refused=true'")
    assert page.eval_on_selector_all("#audit-table tr[data-audit-id]",
                                     "rows => rows.every(r => r.dataset.refused === 'true')")
    expect(table.locator('tr[data-action="login"][data-actor="vera"]').first).to_contain_text(
        "401")
    page.uncheck("#audit-refused")
    page.fill("#audit-actor", "otto")
    page.press("#audit-actor", "Enter")
    page.wait_for_function("() => window.tribo.audit.query === 'actor=otto'")
    actors = page.eval_on_selector_all("#audit-table tr[data-audit-id]",
                                       "rows => rows.map(r => r.dataset.actor)")
    assert actors and set(actors) == {"otto"}
    page.fill("#audit-actor", "")
    page.fill("#audit-action", "run.queue")
    page.press("#audit-action", "Enter")
    page.wait_for_function("() => window.tribo.audit.query === 'action=run.queue'")
    assert set(page.eval_on_selector_all("#audit-table tr[data-audit-id]",
                                         "rows => rows.map(r => r.dataset.action)")) == {
        "run.queue"}
    page.fill("#audit-action", "")
    page.press("#audit-action", "Enter")
    page.fill("#audit-since", "2999-01-01")
    page.wait_for_function("() => window.tribo.audit.query.startsWith('since=2999')")
    expect(table).to_contain_text("no records")
    page.fill("#audit-since", "")
    page.wait_for_function("() => window.tribo.audit.query === ''")

    # paging: more than a page of records (recipe validations, sent by the page as ada)
    page.evaluate("""async recipe => {
      for (let i = 0; i < 101; i++) {
        const r = await fetch('/api/recipes/validate', {method: 'POST',
          headers: {'content-type': 'application/json'}, body: JSON.stringify(recipe)});
        if (!r.ok) throw new Error(`validate: ${r.status}`);
      }
    }""", SHORT)
    page.click("#audit-filters button[type=submit]")
    page.wait_for_function("() => window.tribo.audit.total > 100 && "
                           "window.tribo.audit.ids.length === 100")
    total = page.evaluate("() => window.tribo.audit.total")
    expect(page.locator("#audit-range")).to_have_text(f"1–100 of {total}")
    expect(page.locator("#audit-prev")).to_be_disabled()
    page.click("#audit-next")
    page.wait_for_function("() => window.tribo.audit.offset === 100")
    expect(page.locator("#audit-range")).to_have_text(f"101–{min(total, 200)} of {total}")
    expect(page.locator("#audit-prev")).to_be_enabled()
    page.click("#audit-prev")
    page.wait_for_function("() => window.tribo.audit.offset === 0")


def test_log_out_returns_to_the_login_page_and_the_session_is_gone(page, server):
    logged_in(page, server, "otto")
    cookies = {c["name"]: c["value"] for c in page.context.cookies()}
    assert "tribo_session" in cookies
    page.click("#logout")
    expect(page.locator("#login")).to_be_visible()
    expect(page.locator("#top")).to_be_hidden()
    assert page.request.get(f"{server.url}/api/auth/me").status == 401
    assert "tribo_session" not in {c["name"] for c in page.context.cookies()}
    # the old cookie no longer opens anything: the session ended on the server
    old = httpx.get(f"{server.url}/api/auth/me", cookies=cookies, timeout=30)
    assert old.status_code == 401


def test_the_local_mode_is_said_on_every_tab_and_has_no_log_out(page, live_server):
    page.goto(f"{live_server.url}/?view3d=0#/live", wait_until="commit")
    page.wait_for_function("() => window.tribo && window.tribo.ready === true")
    expect(page.locator("#login")).to_be_hidden()
    notice = page.locator("#local-mode")
    expect(notice).to_be_visible()
    assert notice.inner_text() == ("Local mode: no accounts — anyone on this machine acts as an "
                                   "admin. Add accounts with tribo user add NAME --role admin.")
    expect(page.locator("#user-name")).to_have_text("local · admin")
    expect(page.locator("#logout")).to_be_hidden()
    expect(page.locator('#tabs a[data-tab="audit"]')).to_be_visible()
    for tab in ("recipes", "runs", "commissioning", "rig", "audit", "live"):
        page.evaluate(f"location.hash = '#/{tab}'")
        expect(page.locator(f"#view-{tab}")).to_be_visible()
        expect(notice).to_be_in_viewport(ratio=1)
