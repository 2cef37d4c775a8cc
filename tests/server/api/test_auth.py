"""Accounts and the HTTP rules on a networked console: every route declares its role, a
viewer changes nothing, no credentials get nothing but the login and the health check,
cross-origin and foreign-Host requests are refused, WebSockets and the 3D view's relay
need a session or a token, a revoked token stops at once."""

from __future__ import annotations

import re

import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute, iter_route_contexts
from starlette.websockets import WebSocketDisconnect

from tests.localclient import ORIGIN
from tests.server.api.lab import LONG, PASSWORDS, close_code
from tests.waiting import wait_until
from tribo.server.api.openapi import ROLE_KEY, route_role

PUBLIC = {("/api/health", "get"), ("/api/auth/login", "post")}
ANY_ACCOUNT = {("/api/auth/logout", "post")}
"""Changes only the asker's own session: a viewer may."""
ANYONE_STOPS = {("/api/estop", "post")}
"""Stopping is always safe: anyone signed in may (only an operator resets and starts)."""
SAFE = {"get", "head", "options"}


def operations(client) -> list[tuple[str, str, dict]]:
    spec = client.get("/openapi.json").json()
    return [(path, method, op) for path, methods in spec["paths"].items()
            for method, op in methods.items()]


def concrete(path: str) -> str:
    """A path template with its parameters filled (ids 1, names `nobody`)."""
    return re.sub(r"\{(\w+)\}", lambda m: "nobody" if m.group(1) == "name" else "1", path)


def call(client, method: str, path: str, headers: dict) -> int:
    body = {} if method not in SAFE else None
    return client.request(method.upper(), concrete(path), headers=headers,
                          json=body).status_code


def test_every_operation_declares_its_role_and_only_login_and_health_are_public(lab):
    ops = operations(lab.client)
    assert len(ops) >= 45
    undeclared = [(p, m) for p, m, op in ops if op.get(ROLE_KEY) is None]
    assert undeclared == []
    assert {(p, m) for p, m, op in ops if op[ROLE_KEY] == "public"} == PUBLIC
    for path, method, op in ops:  # a change needs an operator at least
        if method not in SAFE and (path, method) not in PUBLIC | ANY_ACCOUNT | ANYONE_STOPS:
            assert op[ROLE_KEY] in ("operator", "admin"), (path, method)
        if (path, method) in ANYONE_STOPS:
            assert op[ROLE_KEY] == "viewer", (path, method)
        if op[ROLE_KEY] != "public":
            assert {"401", "403"} <= set(op["responses"]), (path, method)
    admin_only = {(p, m) for p, m, op in ops if op[ROLE_KEY] == "admin"}
    assert {("/api/rig/config", "put"), ("/api/rig/models/{version_id}/activate", "post"),
            ("/api/users", "post"), ("/api/tokens", "post"), ("/api/audit", "get")
            } <= admin_only


def test_every_route_of_the_app_declares_a_role_websockets_and_the_relay_included(lab):
    """Beyond the OpenAPI document: the live stream, the relay's routes, the docs."""
    app = lab.client.app
    seen = set()
    for ctx in iter_route_contexts(app.routes):
        route = ctx.original_route
        if isinstance(route, (APIRoute, APIWebSocketRoute)):
            seen.add(ctx.path_format)
            assert route_role(ctx) is not None, ctx.path_format
    assert {"/ws/live", "/viser", "/viser/{path}", "/api/rig-view", "/docs"} <= seen
    for path in ("/ws/live", "/viser", "/viser/{path}", "/api/rig-view"):
        ctx = next(c for c in iter_route_contexts(app.routes) if c.path_format == path)
        assert route_role(ctx) == "viewer", path


def test_no_credentials_get_401_on_every_route_but_login_and_health(lab):
    refused = {}
    for path, method, _ in operations(lab.client):
        if (path, method) in PUBLIC:
            continue
        refused[(path, method)] = call(lab.client, method, path, ORIGIN)
    assert refused and set(refused.values()) == {401}, {k: v for k, v in refused.items()
                                                         if v != 401}
    assert lab.client.get("/api/health").status_code == 200
    r = lab.client.get("/api/rig")
    assert r.headers["www-authenticate"].startswith("Bearer")
    assert "log in" in r.json()["detail"]


def test_a_viewer_gets_403_on_every_state_changing_route_by_session_and_by_token(lab):
    for headers in (lab.session("vera"), lab.token("vera")):
        answers = {(path, method): call(lab.client, method, path, headers)
                   for path, method, _ in operations(lab.client)
                   if method not in SAFE
                   and (path, method) not in PUBLIC | ANY_ACCOUNT | ANYONE_STOPS}
        assert len(answers) >= 17  # every change but the E-STOP's
        assert set(answers.values()) == {403}, {k: v for k, v in answers.items() if v != 403}
    r = lab.client.post("/api/estop/reset", headers=lab.token("vera"))
    assert "needs the operator role; vera is viewer" in r.json()["detail"]
    assert lab.client.get("/api/estop", headers=lab.token("vera")).json()["latched"] is False
    # while it reads everything
    for path in ("/api/rig", "/api/runs", "/api/recipes", "/api/interlocks", "/api/auth/me"):
        assert lab.client.get(path, headers=lab.session("vera")).status_code == 200, path


def test_a_viewer_can_stop_by_session_and_by_token_but_only_an_operator_resets(lab):
    for headers in (lab.session("vera"), lab.token("vera")):
        r = lab.client.post("/api/estop", headers=headers)
        assert r.status_code == 200 and r.json()["latched"] is True, r.text
        assert lab.client.get("/api/estop", headers=headers).json()["latched"] is True
        wait_until(lambda: lab.client.get("/api/estop", headers=lab.token("otto")).json()
                 ["resettable"], 60, "the safe state")
        r = lab.client.post("/api/estop/reset", headers=headers)
        assert r.status_code == 403 and "vera is viewer" in r.json()["detail"]
        assert lab.client.get("/api/estop", headers=headers).json()["latched"] is True
        run = lab.client.post("/api/runs", json={"recipe": LONG}, headers=headers)
        assert run.status_code == 403  # nor start anything
        r = lab.client.post("/api/estop/reset", headers=lab.token("otto"))
        assert r.status_code == 200 and r.json()["latched"] is False
    events = lab.client.get("/api/events", headers=lab.token("otto")).json()["items"]
    stops = [e["message"] for e in events if e["kind"] == "estop"][:2]
    assert len(stops) == 2 and all(m.startswith("emergency stop by vera") for m in stops)


def test_an_operator_is_refused_the_admin_routes(lab):
    headers = lab.session("otto")
    assert lab.client.put("/api/rig/config", json={}, headers=headers).status_code == 403
    assert lab.client.get("/api/users", headers=headers).status_code == 403
    assert lab.client.get("/api/audit", headers=headers).status_code == 403
    assert lab.client.get("/api/users", headers=lab.session("ada")).status_code == 200


@pytest.mark.parametrize("path", ["/api/estop", "/api/runs/1/abort"])
def test_a_cross_origin_form_post_to_abort_or_estop_is_refused(lab, path):
    """What a page of another site can make the operator's browser send: a form post with
    the session cookie (SameSite=Strict keeps it home; the console refuses it anyway)."""
    cookie = {"cookie": lab.session("otto")["cookie"],
              "content-type": "application/x-www-form-urlencoded"}
    r = lab.client.post(path, content=b"", headers={**cookie, "origin": "http://evil.example"})
    assert r.status_code == 403 and "cross-origin" in r.json()["detail"]
    # the same without any Origin (an old browser): a session must carry one
    r = lab.client.post(path, content=b"", headers=cookie)
    assert r.status_code in (403, 415)
    r = lab.client.post(path, headers={"cookie": cookie["cookie"]})
    assert r.status_code == 403 and "Origin" in r.json()["detail"]
    # from the console's own page but as a form: not JSON
    r = lab.client.post(path, content=b"a=1", headers={**cookie, **ORIGIN})
    assert r.status_code == 415
    assert lab.client.get("/api/estop", headers=lab.token("vera")).json()["latched"] is False


def test_a_session_state_change_from_the_consoles_own_origin_is_accepted(lab):
    r = lab.client.post("/api/recipes/validate", json=LONG, headers=lab.session("otto"))
    assert r.status_code == 200, r.text


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "rebound.test."])
def test_a_foreign_host_header_is_refused(lab, host):
    r = lab.client.get("/api/rig", headers={**lab.token("ada"), "host": host})
    assert r.status_code == 400 and "Host" in r.json()["detail"]
    assert r.headers["x-content-type-options"] == "nosniff"


@pytest.mark.parametrize("host", ["127.0.0.1:8000", "localhost", "[::1]:8000", "10.1.2.3"])
def test_this_machines_names_and_ip_addresses_are_accepted(lab, host):
    r = lab.client.get("/api/health", headers={"host": host})
    assert r.status_code == 200


def test_responses_forbid_framing_by_others_and_sniffing(lab):
    for path in ("/api/health", "/", "/docs"):
        r = lab.client.get(path)
        assert r.status_code == 200, path
        assert r.headers["x-frame-options"] == "SAMEORIGIN"
        assert r.headers["x-content-type-options"] == "nosniff"
        csp = r.headers["content-security-policy"]
        assert "frame-ancestors 'self'" in csp and "script-src 'self'" in csp
        assert "unsafe-inline" not in csp.split("script-src")[1].split(";")[0]


def test_the_live_stream_refuses_a_foreign_origin_and_no_credentials(lab):
    with pytest.raises(WebSocketDisconnect) as foreign:
        with lab.client.websocket_connect(
                "/ws/live", headers={**lab.session("vera", origin=False),
                                     "origin": "http://evil.example"}):
            pass
    assert foreign.value.code == 1008
    with pytest.raises(WebSocketDisconnect) as anonymous:
        with lab.client.websocket_connect("/ws/live", headers=ORIGIN):
            pass
    assert anonymous.value.code == 1008
    with lab.client.websocket_connect("/ws/live", headers=lab.session("vera")) as ws:
        assert ws.receive() is not None  # the stream answers an account
    with lab.client.websocket_connect("/ws/live", headers=lab.token("vera")) as ws:
        assert ws.receive() is not None


def test_the_3d_views_relay_requires_a_session(lab):
    assert lab.client.get("/viser/").status_code == 401
    assert lab.client.get("/api/rig-view").status_code == 401
    page = lab.client.get("/viser/", headers=lab.session("vera"))
    assert page.status_code == 200 and "html" in page.headers["content-type"]
    with pytest.raises(WebSocketDisconnect) as anonymous:
        with lab.client.websocket_connect("/viser", headers=ORIGIN):
            pass
    assert anonymous.value.code == 1008


def test_the_csv_routes_need_credentials(lab):
    for path in ("/api/runs/1/trace.csv", "/api/runs/1/stribeck.csv"):
        assert lab.client.get(path).status_code == 401
        assert lab.client.get(path, headers=lab.token("vera")).status_code in (404, 409)


def test_a_revoked_token_stops_working_at_once(lab):
    made = lab.client.post("/api/tokens", json={"user": "otto", "label": "robot"},
                           headers=lab.session("ada"))
    assert made.status_code == 201, made.text
    token = made.json()["token"]
    assert token.startswith("tribo_") and len(token) > 40
    bearer = {"authorization": f"Bearer {token}"}
    assert lab.client.get("/api/auth/me", headers=bearer).json()["name"] == "otto"
    listed = lab.client.get("/api/tokens", headers=lab.session("ada")).json()
    assert all("token" not in t for t in listed)  # the secret is shown once only
    revoked = lab.client.delete(f"/api/tokens/{made.json()['id']}", headers=lab.session("ada"))
    assert revoked.status_code == 200 and revoked.json()["revoked_at"] is not None
    r = lab.client.get("/api/auth/me", headers=bearer)
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    assert lab.client.get("/api/rig", headers={"authorization": "Bearer nonsense"}
                          ).status_code == 401
    assert lab.client.get("/api/rig", headers={"authorization": "Basic eDp5"}
                          ).status_code == 401


def test_login_sets_a_strict_httponly_cookie_and_logout_ends_the_session(lab):
    bad = lab.client.post("/api/auth/login", json={"name": "otto", "password": "wrong one"},
                          headers=ORIGIN)
    assert bad.status_code == 401 and "set-cookie" not in bad.headers
    unknown = lab.client.post("/api/auth/login", json={"name": "nobody", "password": "x"},
                              headers=ORIGIN)
    assert unknown.status_code == 401 and unknown.json() == bad.json()  # says not which
    r = lab.client.post("/api/auth/login", json={"name": "otto",
                                                 "password": PASSWORDS["otto"]}, headers=ORIGIN)
    assert r.status_code == 200 and r.json()["role"] == "operator"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/" in cookie
    secret = r.cookies["tribo_session"]
    lab.client.cookies.clear()
    headers = {"cookie": f"tribo_session={secret}", **ORIGIN}
    assert lab.client.get("/api/auth/me", headers=headers).json()["via"] == "session"
    assert lab.client.post("/api/auth/logout", headers=headers).status_code == 204
    lab.client.cookies.clear()
    assert lab.client.get("/api/auth/me", headers=headers).status_code == 401


@pytest.mark.parametrize("body", [{"name": "otto"}, {"name": "otto", "password": 5},
                                  {"name": "otto", "password": "x", "extra": 1},
                                  {"name": "", "password": "x"}])
def test_a_malformed_login_is_422_naming_the_field(lab, body):
    r = lab.client.post("/api/auth/login", json=body, headers=ORIGIN)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"]


def test_an_open_live_stream_ends_when_its_token_is_revoked_or_its_session_closed(lab):
    made = lab.client.post("/api/tokens", json={"user": "vera", "label": "screen"},
                           headers=lab.session("ada")).json()
    with lab.client.websocket_connect("/ws/live", headers={
            "authorization": f"Bearer {made['token']}"}) as ws:
        ws.receive_text()
        lab.client.delete(f"/api/tokens/{made['id']}", headers=lab.session("ada"))
        assert close_code(ws) == 1008
    accounts = lab.client.app.state.auth.accounts
    user = accounts.get_user("vera")
    secret = accounts.open_session(user["id"], 3600)
    headers = {"cookie": f"tribo_session={secret}", **ORIGIN}
    with lab.client.websocket_connect("/ws/live", headers=headers) as ws:
        ws.receive_text()
        accounts.close_session(secret)  # a log-out elsewhere
        assert close_code(ws) == 1008


def test_an_open_3d_view_ends_when_its_token_is_revoked(lab):
    from tests.server.view.test_viser_relay import PROTOCOL

    made = lab.client.post("/api/tokens", json={"user": "vera", "label": "3d"},
                           headers=lab.session("ada")).json()
    with lab.client.websocket_connect("/viser", subprotocols=[PROTOCOL], headers={
            "authorization": f"Bearer {made['token']}"}) as ws:
        ws.receive_bytes()  # viser's first messages: the relay is open
        lab.client.delete(f"/api/tokens/{made['id']}", headers=lab.session("ada"))

        def closed_yet() -> bool:  # a frame came; the close raises WebSocketDisconnect
            ws.receive_bytes()
            return False

        with pytest.raises(WebSocketDisconnect) as closed:
            wait_until(closed_yet, 60, "the 3D view closed by the console", interval_s=0)
        assert closed.value.code == 1008


def test_failed_logins_are_throttled_before_any_password_is_checked(lab):
    from tests.server.auth.test_throttle import Clock
    from tribo.server.auth.throttle import LoginThrottle

    auth = lab.client.app.state.auth
    clock, kept = Clock(), auth.throttle
    auth.throttle = LoginThrottle(clock=clock)
    try:
        wrong = {"name": "ada", "password": "not her password"}
        for _ in range(5):
            assert lab.client.post("/api/auth/login", json=wrong, headers=ORIGIN
                                   ).status_code == 401
        right = {"name": "ada", "password": PASSWORDS["ada"]}
        r = lab.client.post("/api/auth/login", json=right, headers=ORIGIN)
        assert r.status_code == 429 and r.headers["retry-after"] == "60"
        assert "too many failed logins" in r.json()["detail"]
        clock.t += 60
        assert lab.client.post("/api/auth/login", json=right, headers=ORIGIN
                               ).status_code == 200
    finally:
        auth.throttle = kept
        lab.client.cookies.clear()


def test_an_emergency_stop_works_while_the_database_does_not_answer(lab, monkeypatch):
    """Credentials seen valid lately still stop the rig; unknown ones get 503, not 500."""
    from sqlalchemy.exc import OperationalError

    accounts = lab.client.app.state.auth.accounts
    assert lab.client.get("/api/auth/me", headers=lab.token("otto")).status_code == 200

    def down(*_):
        raise OperationalError("SELECT", {}, Exception("the database is gone"))

    monkeypatch.setattr(accounts, "token_owner", down)
    monkeypatch.setattr(accounts, "session_owner", down)
    r = lab.client.post("/api/estop", headers=lab.token("otto"))
    assert r.status_code == 200 and r.json()["latched"] is True
    unseen = lab.client.post("/api/estop", headers={"authorization": "Bearer tribo_unseen"})
    assert unseen.status_code == 503 and "does not answer" in unseen.json()["detail"]
    monkeypatch.undo()
    wait_until(lambda: lab.client.get("/api/estop", headers=lab.token("otto")).json()
             ["resettable"], 60, "the safe state")
    assert lab.client.post("/api/estop/reset", headers=lab.token("otto")).status_code == 200


def test_the_local_mode_needs_a_loopback_host_too(tmp_path):
    """Behind a reverse proxy on this machine a request comes from 127.0.0.1 but names the
    proxy's host: it must not act as the local admin."""
    from tribo.server.auth.authenticator import Authenticator
    from tribo.server.auth.config import AuthConfig
    from tribo.server.storage import Store
    from tribo.server.storage.accounts import Accounts

    store = Store(f"sqlite:///{tmp_path / 'x.db'}")
    store.upgrade()
    auth = Authenticator(Accounts(store.engine), AuthConfig(local_mode=True))
    assert auth.identify_sync(None, None, "127.0.0.1", "127.0.0.1:8000").name == "local"
    assert auth.identify_sync(None, None, "127.0.0.1", "localhost").name == "local"
    assert auth.identify_sync(None, None, "127.0.0.1", "[::1]:8000").name == "local"
    assert auth.identify_sync(None, None, "127.0.0.1", "rig1.lab.example") is None
    assert auth.identify_sync(None, None, "10.0.0.5", "127.0.0.1:8000") is None
    store.close()


@pytest.mark.parametrize("name", ["local", "Local", "cli", "anonymous"])
def test_reserved_names_are_refused_with_422(lab, name):
    r = lab.client.post("/api/users", json={"name": name, "role": "viewer", "password":
                                            "long enough 1"}, headers=lab.session("ada"))
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["name"]
    assert "reserved" in r.json()["detail"][0]["msg"]


def test_in_the_local_mode_the_first_account_must_be_an_admin(tmp_path):
    from tests.localclient import local_client
    from tribo.controller.sim.rig_file import load_rig
    from tribo.server.api.app import create_app
    from tribo.server.storage import Store

    app = create_app(Store(f"sqlite:///{tmp_path / 'x.db'}"), load_rig(None), "fast")
    with local_client(app) as c:
        r = c.post("/api/users", json={"name": "otto", "role": "operator", "password": None})
        assert r.status_code == 409 and "first account must be an admin" in r.json()["detail"]
        assert c.get("/api/auth/me").json()["via"] == "local"  # still the local mode
        assert c.post("/api/users", json={"name": "ada", "role": "admin"}).status_code == 201
        assert c.get("/api/auth/me").status_code == 401


def test_every_state_changing_route_has_an_audit_action(lab):
    from tribo.server.api.audit_trail import ACTIONS

    names = {ctx.name for ctx in iter_route_contexts(lab.client.app.routes)
             if isinstance(ctx.original_route, APIRoute)
             and set(ctx.methods or ()) - {"GET", "HEAD", "OPTIONS"}}
    assert len(names) >= 20
    assert names - set(ACTIONS) == set()
    assert len(set(ACTIONS.values())) == len(ACTIONS)  # one route per action name


def test_the_document_declares_the_http_rules_refusals(lab):
    for path, method, op in operations(lab.client):
        assert "400" in op["responses"], (path, method)
        if method not in SAFE:
            assert "415" in op["responses"], (path, method)


def test_a_query_parameter_given_twice_is_refused_naming_it(lab):
    r = lab.client.get("/api/audit?action=login&action=%1A", headers=lab.token("ada"))
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["query", "action"]
    assert lab.client.get("/api/runs?limit=2&offset=0", headers=lab.token("vera")
                          ).status_code == 200
