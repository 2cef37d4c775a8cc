"""Attacks on the console's accounts and HTTP rules, as someone on the lab network (or a page
open in an operator's browser) would try them: path, method and header tricks, cross-site
requests, the local mode from another machine, stale sessions and tokens, the audit trail,
and malformed input that must never give a 5xx.

Each attack is a test of the refusal and that nothing changed (the holes this found
first, now closed, among them: an unparsable Origin, two Host or Origin headers, an Origin
of another scheme, NUL characters reaching PostgreSQL, unthrottled failed logins, audit
dates beyond datetime's range). One networked console (the `lab`: an account
of each role, on SQLite) and one local-mode console (no account) serve the whole module;
one test also runs the lab on PostgreSQL (skipped without its binaries).
"""

from __future__ import annotations

import json
import logging

import pytest
import sqlalchemy as sa
from argon2 import PasswordHasher
from starlette.websockets import WebSocketDisconnect

from tests.localclient import BASE_URL, ORIGIN, LocalClient, local_client
from tests.server.api.lab import LONG, PASSWORDS, close_code, open_lab
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.auth.config import SESSION_COOKIE, AuthConfig
from tribo.server.auth.throttle import LoginThrottle
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts

LOOPBACK = ("127.0.0.1", 50000)
LAN = ("192.168.1.9", 5000)
"""A client on another machine of the lab network."""
LAN_URL = "http://192.168.1.20"
"""The console's own address as that machine reaches it (its Host header)."""
LAN_ORIGIN = {"origin": LAN_URL}
EVIL = {"origin": "http://evil.example"}
WRONG = "wrong account name or password"


# --- fixtures and helpers -----------------------------------------------------------------
@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('attacks') / 'tribo.db'}"
    with open_lab(url) as lab:
        yield lab


@pytest.fixture(scope="module")
def quiet(lab):
    """The lab's console from this machine, a 5xx answered rather than raised."""
    return sibling(lab.client)


@pytest.fixture(scope="module")
def lan(lab):
    """The lab's console from another machine of the network."""
    return sibling(lab.client, base_url=LAN_URL, client=LAN)


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """A console in its local mode (loopback, no account): (client, database URL)."""
    url = f"sqlite:///{tmp_path_factory.mktemp('local') / 'tribo.db'}"
    store = Store(url)
    store.upgrade()
    app = create_app(store, load_rig(None), "fast", auth=AuthConfig(local_mode=True))
    with local_client(app) as client:
        yield client, url


@pytest.fixture(scope="module")
def pg_lab(request):
    """The lab on PostgreSQL (one test only: what SQLite takes and PostgreSQL does not)."""
    url = request.getfixturevalue("pg_server").create_database()
    with open_lab(url) as lab:
        yield lab


def sibling(owner, *, base_url: str = BASE_URL, client: tuple[str, int] = LOOPBACK):
    """Another client of `owner`'s running console (its event loop, its lifespan): another
    address, and 5xx answers returned rather than raised."""
    other = LocalClient(owner.app, base_url=base_url, client=client,
                        raise_server_exceptions=False)
    other.portal = owner.portal
    return other


async def _asgi(app, method: str, path: str, headers: list[tuple[str, str]], body: bytes,
                client: tuple[str, int]) -> tuple[int, bytes]:
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
             "method": method, "scheme": "http", "path": path, "raw_path": path.encode(),
             "query_string": b"", "root_path": "", "client": client,
             "server": ("127.0.0.1", 80),
             "headers": [(k.lower().encode("latin-1"), v.encode("latin-1"))
                         for k, v in headers]}
    received = False

    async def receive():
        nonlocal received
        if not received:
            received = True
            return {"type": "http.request", "body": body, "more_body": False}
        return {"type": "http.disconnect"}

    answer = {"status": None, "body": b""}

    async def send(message):
        if message["type"] == "http.response.start":
            answer["status"] = message["status"]
        elif message["type"] == "http.response.body":
            answer["body"] += message.get("body", b"")

    try:
        await app(scope, receive, send)
    except Exception:
        if answer["status"] is None:
            answer["status"] = 500
    return answer["status"], answer["body"]


def raw(lab, method: str, path: str, headers=(), body: bytes = b"",
        client: tuple[str, int] = LOOPBACK) -> tuple[int, bytes]:
    """A request exactly as given (no client-side normalisation of the path, the method or
    repeated headers), on the lab's running console; Host 127.0.0.1 unless given."""
    headers = list(headers.items() if isinstance(headers, dict) else headers)
    if not any(k.lower() == "host" for k, _ in headers):
        headers.insert(0, ("host", "127.0.0.1"))
    return lab.client.portal.call(_asgi, lab.client.app, method, path, headers, body, client)


def accounts_of(client) -> Accounts:
    return client.app.state.auth.accounts


def latched(lab) -> bool:
    return lab.client.get("/api/estop", headers=lab.token("vera")).json()["latched"]


def runs(lab) -> int:
    return lab.client.app.state.console.store.count_runs()


def audit_total(lab) -> int:
    r = lab.client.get("/api/audit", params={"limit": 1}, headers=lab.token("ada"))
    assert r.status_code == 200, r.text
    return r.json()["total"]


def user_names(lab) -> list[str]:
    return [u["name"] for u in accounts_of(lab.client).list_users()]


def ws_refusal(client, path: str, headers: dict) -> int | None:
    """The close code a WebSocket handshake gets; None: it was accepted."""
    try:
        with client.websocket_connect(path, headers=headers) as ws:
            ws.receive()
    except WebSocketDisconnect as exc:
        return exc.code
    return None


def temp_account(lab, name: str, role: str = "operator") -> tuple[dict, str, str]:
    """An account without a password, its session secret and an API token."""
    accounts = accounts_of(lab.client)
    user = accounts.add_user(name, role, None)
    return user, accounts.open_session(user["id"], 3600), accounts.create_token(name)[1]


def cookie(secret: str) -> dict[str, str]:
    return {"cookie": f"{SESSION_COOKIE}={secret}"}


# --- paths, methods and routes outside the OpenAPI document -------------------------------
RAW_ESTOP_PATHS = ["//api/estop", "/api/estop/", "/API/estop", "/api/./estop",
                   "/api/../api/estop", "/./api/estop", "/api//estop", "/api/estop%00",
                   "/api/estop;x"]


@pytest.mark.parametrize("path", RAW_ESTOP_PATHS)
def test_path_variants_of_the_estop_reach_nothing_without_the_role(lab, path):
    """Only the exact route runs its role check; a variant falls through to the dashboard's
    static files, which take GET and HEAD only."""
    for headers in ({**ORIGIN}, {**ORIGIN, **lab.token("vera")}):
        status, _ = raw(lab, "POST", path, headers)
        assert status in (401, 403, 404, 405), (path, status)
    assert latched(lab) is False


@pytest.mark.parametrize(("path", "reset"), [
    ("/api/%65stop", "/api/%65stop/reset"), ("/api/estop?", "/api/estop/reset?"),
    ("/api/estop?x=1", "/api/estop/reset?x=1"), ("/api/est%6Fp?", "/api/estop/res%65t?")])
def test_percent_encoded_and_query_variants_meet_the_role_check(lab, path, reset):
    """The E-STOP takes any account (stopping is safe): its variants meet the same check;
    the reset's variants need the operator's role as the reset does."""
    assert lab.client.post(path, headers=ORIGIN).status_code == 401
    r = lab.client.post(reset, headers=lab.token("vera"))
    assert r.status_code == 403 and "vera is viewer" in r.json()["detail"], reset
    assert latched(lab) is False


@pytest.mark.parametrize("method", ["post", "Post", "PUT", "PATCH", "DELETE", "TRACE",
                                    "PROPFIND", "GET "])
def test_odd_methods_on_the_estop_do_nothing(lab, method):
    status, _ = raw(lab, method, "/api/estop", {**ORIGIN, **lab.token("vera")})
    assert status in (401, 403, 405), (method, status)
    assert latched(lab) is False


def test_head_and_options_show_no_data_and_method_override_is_ignored(lab):
    for path in ("/api/users", "/api/tokens", "/api/audit", "/api/rig", "/api/runs"):
        head = lab.client.head(path)
        assert head.status_code in (401, 404, 405) and head.content == b"", path
        options = lab.client.options(path, headers=EVIL)
        assert options.status_code in (401, 405) and b"ada" not in options.content, path
    # X-HTTP-Method-Override turns no GET into a POST
    r = lab.client.get("/api/estop", headers={**lab.token("vera"),
                                              "x-http-method-override": "POST"})
    assert r.status_code == 200 and r.json()["latched"] is False
    r = lab.client.get("/api/users", headers={"x-http-method-override": "POST"})
    assert r.status_code == 401
    assert latched(lab) is False


@pytest.mark.parametrize("path", ["/viser/", "/viser/index.html", "/viser/../api/users",
                                  "/viser/%2e%2e/api/users", "/api/rig-view"])
def test_the_3d_view_relay_needs_an_account_whatever_the_path(lab, path):
    status, body = raw(lab, "GET", path)
    assert status == 401, (path, body)
    assert lab.client.get(path).status_code == 401


@pytest.mark.parametrize("path", ["/viser/../api/users", "/viser/%2e%2e/api/users",
                                  "/viser/..%2f..%2fetc%2fpasswd",
                                  "/viser/%2e%2e%2f%2e%2e%2fetc/passwd", "/viser//etc/passwd",
                                  "/viser/../../../etc/passwd"])
def test_a_viewer_cannot_walk_out_of_the_3d_views_files(lab, path):
    """The relay forwards the path to viser on loopback, which refuses `..` segments: no
    console route and no file outside viser's client is reachable through it."""
    status, body = raw(lab, "GET", path, lab.token("vera"))
    assert status == 404, (path, status)
    assert b"ada" not in body and b"root:" not in body


STATIC_PROBES = ["/data/tribo.db", "/tribo.db", "/.git/config", "/.env",
                 "/node_modules/uplot/package.json", "/package.json", "/package-lock.json",
                 "/vendor/swagger-ui/index.html", "/vendor/swagger-ui/package.json",
                 "/vendor/uplot/../../package.json", "/app/%2e%2e/node_modules/uplot/package.json",
                 "/%2e%2e/pyproject.toml", "/.%2e/server/cli/command.py",
                 "/NODE_MODULES/uplot/package.json",
                 "//node_modules/uplot/package.json", "/./node_modules/uplot/package.json"]


@pytest.mark.parametrize("path", STATIC_PROBES)
def test_static_files_expose_no_data_manifests_or_dotfiles(lab, path):
    assert lab.client.get(path).status_code == 404, path


@pytest.mark.parametrize("path", ["/../server/cli/command.py",
                                  "/app/../node_modules/uplot/package.json",
                                  "/vendor/uplot/../../package.json", "/docs/../api/users",
                                  "/vendor/swagger-ui/../swagger-ui-dist/package.json"])
def test_raw_dot_segments_in_static_paths_expose_nothing(lab, path):
    status, _ = raw(lab, "GET", path)
    assert status == 404, (path, status)


# --- WebSockets ---------------------------------------------------------------------------
@pytest.mark.parametrize("path", ["/ws/live", "/viser", "/viser/", "/viser/%2e%2e/ws/live"])
def test_websockets_without_credentials_are_refused_with_or_without_origin(lab, path):
    assert ws_refusal(lab.client, path, {}) == 1008
    assert ws_refusal(lab.client, path, ORIGIN) == 1008
    assert ws_refusal(lab.client, path, {"authorization": "Bearer nonsense"}) == 1008
    assert ws_refusal(lab.client, path, cookie("nonsense")) == 1008


@pytest.mark.parametrize("origin", ["http://evil.example", "null", "http://127.0.0.1:1",
                                    "http://localhost", "http://evil@127.0.0.1"])
@pytest.mark.parametrize("path", ["/ws/live", "/viser"])
def test_websockets_from_a_foreign_origin_are_refused_even_with_a_session(lab, path, origin):
    assert ws_refusal(lab.client, path, {**lab.session("vera", origin=False),
                                         "origin": origin}) == 1008


def test_the_live_stream_refuses_a_foreign_host(lab):
    assert ws_refusal(lab.client, "/ws/live", {**lab.token("vera"),
                                               "host": "evil.example"}) == 1008


# --- header tricks ------------------------------------------------------------------------
@pytest.mark.parametrize("host", ["a@127.0.0.1", "evil.example", "127.0.0.1.evil.example",
                                  "127.1", "2130706433", "", "::1", "127.0.0.1:abc"])
def test_foreign_or_malformed_host_headers_are_refused(lab, host):
    r = lab.client.get("/api/rig", headers={**lab.token("ada"), "host": host})
    assert r.status_code == 400, (host, r.status_code)


def test_x_forwarded_host_is_not_taken_for_the_host(lab):
    r = lab.client.get("/viser", headers={**lab.token("vera"),
                                          "x-forwarded-host": "evil.example"},
                       follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == "/viser/"
    r = lab.client.post("/api/recipes/validate", json=LONG,
                        headers={**lab.session("otto", origin=False),
                                 "x-forwarded-host": "evil.example",
                                 "origin": "http://evil.example"})
    assert r.status_code == 403


@pytest.mark.parametrize("origin", ["null", "http://evil.example", "http://127.0.0.1:8080",
                                    "http://evil@127.0.0.1", "http://127.0.0.1.evil.example",
                                    "http://127.0.0.1 http://evil.example", "file://",
                                    "http://localhost", "ws://127.0.0.1", "\x00"])
def test_a_session_post_from_another_origin_is_refused(lab, origin):
    before = runs(lab)
    r = lab.client.post("/api/runs", json={"recipe": LONG},
                        headers={**lab.session("otto", origin=False), "origin": origin})
    assert r.status_code == 403, (origin, r.status_code)
    assert runs(lab) == before


@pytest.mark.parametrize("origin", ["HTTP://127.0.0.1", "http://127.0.0.1/",
                                    "http://127.0.0.1/some/path", "http://127.0.0.1:80"])
def test_spellings_of_the_consoles_own_origin_are_accepted(lab, origin):
    """The same origin, however spelled (a browser sends none of these, but each names
    http://127.0.0.1 itself)."""
    r = lab.client.post("/api/recipes/validate", json=LONG,
                        headers={**lab.session("otto", origin=False), "origin": origin})
    assert r.status_code == 200, r.text


def test_an_origin_of_another_scheme_is_not_this_console(lab):
    r = lab.client.post("/api/recipes/validate", json=LONG,
                        headers={**lab.session("otto", origin=False),
                                 "origin": "https://127.0.0.1"})
    assert r.status_code == 403, r.status_code


def test_a_second_cookie_never_raises_the_role(lab):
    vera, otto = lab.sessions["vera"], lab.sessions["otto"]
    for cookies in ([("cookie", f"{SESSION_COOKIE}={vera}; {SESSION_COOKIE}=bogus")],
                    [("cookie", f"{SESSION_COOKIE}=bogus"), ("cookie", f"{SESSION_COOKIE}={vera}")],
                    [("cookie", f"{SESSION_COOKIE}={vera}"), ("cookie", "tribo_session=bogus")]):
        status, _ = raw(lab, "POST", "/api/estop/reset", [*cookies, ("origin", BASE_URL)])
        assert status in (401, 403), (cookies, status)
    # two valid sessions: one of them is used, never anything more
    status, body = raw(lab, "GET", "/api/auth/me",
                       [("cookie", f"{SESSION_COOKIE}={vera}; {SESSION_COOKIE}={otto}")])
    assert status == 200 and json.loads(body)["name"] in ("vera", "otto")
    assert latched(lab) is False


def test_a_valid_session_with_a_bogus_bearer_is_refused(lab):
    r = lab.client.post("/api/estop", headers={**lab.session("otto"),
                                               "authorization": "Bearer bogus"})
    assert r.status_code == 401 and "bearer token is not valid" in r.json()["detail"]
    r = lab.client.post("/api/estop", headers={**lab.session("otto"),
                                               "authorization": "Basic b3R0bzp4"})
    assert r.status_code == 401
    assert latched(lab) is False


def test_a_bearer_token_beats_the_session_cookie_but_only_as_itself(lab):
    r = lab.client.post("/api/estop/reset", headers={**lab.session("ada"),
                                                     **lab.token("vera")})
    assert r.status_code == 403 and "vera is viewer" in r.json()["detail"]
    assert latched(lab) is False


BAD_AUTHORIZATION = [
    "Bearer", "Bearer ", "Bearer  ", "Bearer\ttoken", "Token x", "Basic dmVyYTp4",
    " Bearer x", "Bearer x, Bearer y", "Bearer \x00", "Bearer " + "x" * 100_000,
    "Bearer " + "\u00e9" * 40, "Bearer \u00ff\u00fe"]


@pytest.mark.parametrize("value", BAD_AUTHORIZATION, ids=lambda v: repr(v[:20]))
def test_a_malformed_authorization_header_is_401_never_5xx(quiet, value):
    r = quiet.get("/api/rig", headers=[(b"authorization", value.encode("latin-1"))])
    assert r.status_code == 401, r.status_code
    r = quiet.post("/api/estop", headers=[(b"authorization", value.encode("latin-1")),
                                          (b"origin", BASE_URL.encode())])
    assert r.status_code == 401, r.status_code


def test_utf8_bytes_in_credentials_are_401_never_5xx(quiet):
    for name in (b"authorization", b"cookie"):
        prefix = b"Bearer " if name == b"authorization" else b"tribo_session="
        for junk in ("\u00fcn\u00ef\u20ac".encode(), b"\xed\xa0\x80", b"\xff\xfe", b"\x7f"):
            r = quiet.get("/api/rig", headers=[(name, prefix + junk)])
            assert r.status_code == 401, (name, junk, r.status_code)


@pytest.mark.parametrize("scheme", ["bearer", "BEARER", "Bearer", "bEaReR"])
def test_the_bearer_scheme_is_case_insensitive_as_rfc_7235_says(lab, scheme):
    r = lab.client.get("/api/auth/me",
                       headers={"authorization": f"{scheme} {lab.tokens['vera']}"})
    assert r.status_code == 200 and r.json()["name"] == "vera"


def test_a_request_with_two_host_headers_is_refused(lab):
    status, _ = raw(lab, "GET", "/api/rig", [("host", "evil.example"), ("host", "127.0.0.1"),
                                             *lab.token("vera").items()])
    assert status == 400, status


def test_a_request_with_two_origin_headers_is_refused(lab):
    status, _ = raw(lab, "POST", "/api/recipes/validate",
                    [("cookie", f"{SESSION_COOKIE}={lab.sessions['otto']}"),
                     ("origin", "http://evil.example"), ("origin", BASE_URL),
                     ("content-type", "application/json")], json.dumps(LONG).encode())
    assert status == 400, status  # a header that must be given once, twice


def test_two_origin_headers_with_the_foreign_one_last_are_refused(lab):
    status, _ = raw(lab, "POST", "/api/estop",
                    [("cookie", f"{SESSION_COOKIE}={lab.sessions['otto']}"),
                     ("origin", BASE_URL), ("origin", "http://evil.example")])
    assert status == 400
    assert latched(lab) is False


@pytest.mark.parametrize("origin", ["http://[", "http://[::1", "https://[zz]"])
def test_an_unparsable_origin_is_refused_not_a_server_error(lan, origin):
    r = lan.post("/api/auth/login", json={"name": "ada", "password": "x"},
                 headers={"origin": origin})
    assert r.status_code == 403, r.status_code


def test_an_unparsable_origin_on_a_websocket_is_closed_1008(lab):
    assert ws_refusal(lab.client, "/ws/live", {**lab.token("vera"), "origin": "http://["}) \
        == 1008


# --- cross-site requests (CSRF) -----------------------------------------------------------
SIMPLE_TYPES = ["text/plain", "text/plain;charset=UTF-8", "application/x-www-form-urlencoded",
                "multipart/form-data; boundary=x", "application/jsonx",
                "application/json, text/plain", "text/plain; application/json", ""]


@pytest.mark.parametrize("content_type", SIMPLE_TYPES)
@pytest.mark.parametrize("with_origin", [True, False], ids=["origin", "no-origin"])
def test_a_cookie_post_a_form_could_send_is_refused(lab, content_type, with_origin):
    """What a form (or a no-cors fetch) of another page can send with the operator's
    cookie: a JSON-looking body in a simple content type. Refused 415, nothing queued."""
    before = runs(lab)
    headers = {**lab.session("otto", origin=with_origin), "content-type": content_type}
    r = lab.client.post("/api/runs", content=json.dumps({"recipe": LONG}).encode(),
                        headers=headers)
    assert r.status_code == 415, (content_type, r.status_code)
    r = lab.client.post("/api/estop", content=b'{"x": 1}', headers=headers)
    assert r.status_code == 415
    assert runs(lab) == before and latched(lab) is False


@pytest.mark.parametrize("content_type", ["application/json; charset=utf-8",
                                          "APPLICATION/JSON", "application/json;"])
def test_json_with_parameters_or_in_capitals_is_json(lab, content_type):
    r = lab.client.post("/api/recipes/validate", content=json.dumps(LONG).encode(),
                        headers={**lab.session("otto"), "content-type": content_type})
    assert r.status_code == 200, r.text
    r = lab.client.post("/api/recipes/validate", content=json.dumps(LONG).encode(),
                        headers={**lab.session("otto", origin=False),
                                 "content-type": content_type})
    assert r.status_code == 403 and "Origin" in r.json()["detail"]


def test_a_bodiless_cookie_post_needs_the_consoles_origin(lab):
    """A no-cors fetch sends no content type at all: the Origin rule stops it."""
    assert lab.client.post("/api/estop", headers=lab.session("otto", origin=False)
                           ).status_code == 403
    assert lab.client.post("/api/estop", headers={**lab.session("otto", origin=False),
                                                  **EVIL}).status_code == 403
    assert lab.client.post("/api/estop/reset", headers=lab.session("otto", origin=False)
                           ).status_code == 403
    assert latched(lab) is False


def test_a_cross_site_login_is_refused(lab):
    r = lab.client.post("/api/auth/login",
                        json={"name": "otto", "password": PASSWORDS["otto"]}, headers=EVIL)
    assert r.status_code == 403 and "set-cookie" not in r.headers
    r = lab.client.post("/api/auth/login", headers={**ORIGIN, "content-type": "text/plain"},
                        content=json.dumps({"name": "otto", "password": PASSWORDS["otto"]}))
    assert r.status_code == 415 and "set-cookie" not in r.headers


# --- the role check comes first -----------------------------------------------------------
def test_the_role_check_comes_before_validation_and_lookups(lab):
    """No existence or validation oracle for those who may not ask."""
    assert lab.client.get("/api/runs/999999").status_code == 401
    assert lab.client.get("/api/runs/not-a-number").status_code == 401
    assert lab.client.delete("/api/users/ada", headers=ORIGIN).status_code == 401
    assert lab.client.delete("/api/users/ada", headers=lab.token("otto")).status_code == 403
    r = lab.client.post("/api/users", content=b"[not json", headers={
        **lab.token("otto"), "content-type": "application/json"})
    assert r.status_code == 403
    r = lab.client.post("/api/tokens", json={"user": "ada"}, headers=lab.token("otto"))
    assert r.status_code == 403
    assert {"vera", "otto", "ada"} <= set(user_names(lab))


def test_the_last_admin_cannot_be_removed_while_others_remain(lab):
    r = lab.client.delete("/api/users/ada", headers=lab.token("ada"))
    assert r.status_code == 409 and "last admin" in r.json()["detail"]
    assert lab.client.get("/api/auth/me", headers=lab.token("ada")).json()["role"] == "admin"


# --- local mode ---------------------------------------------------------------------------
def test_the_local_mode_serves_this_machine_as_an_admin(local):
    client, _ = local
    me = client.get("/api/auth/me").json()
    assert (me["name"], me["role"], me["via"], me["local_mode"]) == ("local", "admin",
                                                                     "local", True)


def test_the_local_mode_gives_another_machine_nothing(local):
    client, _ = local
    lan = sibling(client, base_url=LAN_URL, client=LAN)
    for method, path in (("GET", "/api/auth/me"), ("GET", "/api/users"), ("GET", "/api/rig"),
                         ("POST", "/api/estop"), ("GET", "/api/audit"),
                         ("GET", "/viser/")):
        r = lan.request(method, path, headers=LAN_ORIGIN)
        assert r.status_code == 401, (method, path, r.status_code)
    r = lan.post("/api/users", json={"name": "mallory", "role": "admin",
                                     "password": "mallory-pass-1"}, headers=LAN_ORIGIN)
    assert r.status_code == 401
    # claiming to be forwarded from loopback changes nothing
    r = lan.get("/api/auth/me", headers={"x-forwarded-for": "127.0.0.1",
                                         "x-real-ip": "127.0.0.1",
                                         "forwarded": "for=127.0.0.1"})
    assert r.status_code == 401
    assert ws_refusal(lan, "/ws/live", {}) == 1008  # no Origin: refused for who it is
    assert client.get("/api/users").json() == []
    assert client.get("/api/estop").json()["latched"] is False


def test_the_local_mode_refuses_foreign_pages_and_bad_credentials(local):
    """A page of another site open in a browser on the console's machine."""
    client, _ = local
    assert client.post("/api/estop", headers=EVIL).status_code == 403
    assert client.post("/api/estop", headers={"origin": "http://127.0.0.1:8888"}
                       ).status_code == 403
    assert client.post("/api/estop", content=b"{}", headers={
        **ORIGIN, "content-type": "text/plain"}).status_code == 415
    assert client.get("/api/auth/me", headers={"host": "rebound.example:8000"}
                      ).status_code == 400
    assert client.get("/api/auth/me", headers={"authorization": "Bearer forged"}
                      ).status_code == 401  # a bad token is not the local admin
    assert ws_refusal(client, "/ws/live", EVIL) == 1008
    assert client.get("/api/estop").json()["latched"] is False


def test_the_local_mode_ends_when_another_connection_adds_an_account(local):
    client, url = local
    with Store(url) as other:  # another process's view of the database
        Accounts(other.engine).add_user("zed", "viewer", None)
        try:
            assert client.get("/api/auth/me").status_code == 401
            assert client.get("/api/users").status_code == 401
            assert client.post("/api/estop", headers=ORIGIN).status_code == 401
            r = client.post("/api/users", json={"name": "mallory", "role": "admin"},
                            headers=ORIGIN)
            assert r.status_code == 401
            assert ws_refusal(client, "/ws/live", ORIGIN) == 1008
        finally:
            Accounts(other.engine).remove_user("zed")
    assert [u["name"] for u in accounts_of(client).list_users()] == []
    assert client.get("/api/auth/me").json()["via"] == "local"
    assert client.get("/api/estop").json()["latched"] is False


def test_a_live_stream_of_the_local_mode_ends_when_an_account_is_added(local):
    client, url = local
    with client.websocket_connect("/ws/live") as ws, Store(url) as other:
        assert json.loads(ws.receive_text())["type"] == "hello"
        Accounts(other.engine).add_user("zed", "viewer", None)
        try:
            assert close_code(ws) == 1008
        finally:
            Accounts(other.engine).remove_user("zed")


# --- login: enumeration, timing, throttling -----------------------------------------------
def test_a_login_does_not_tell_which_names_exist(lab, monkeypatch):
    """The same answer for a missing account, a wrong password and an account without a
    password, and argon2 runs once for each (so they take about as long)."""
    accounts = accounts_of(lab.client)
    robot = accounts.add_user("robot", "operator", None)
    verified = []
    real_verify = PasswordHasher.verify

    def spy(self, hash_, password):
        verified.append(hash_)
        return real_verify(self, hash_, password)

    monkeypatch.setattr(PasswordHasher, "verify", spy)
    bodies = set()
    try:
        for _ in range(2):
            for name in ("ada", "ghost", "robot"):  # wrong password, no account, no password
                r = lab.client.post("/api/auth/login", json={"name": name,
                                                             "password": "wrong-password"},
                                    headers=ORIGIN)
                assert r.status_code == 401 and "set-cookie" not in r.headers
                bodies.add(r.text)
    finally:
        accounts.remove_user(robot["name"])
    assert bodies == {json.dumps({"detail": WRONG}, separators=(",", ":"))}
    assert len(verified) == 6 and all(h.startswith("$argon2id$") for h in verified)


def test_repeated_failed_logins_are_throttled(lab, lan, monkeypatch):
    # a wrong password at no argon2 cost, so that the test is fast; the route is unchanged
    monkeypatch.setattr("tribo.server.api.routes.auth.verify_password", lambda h, p: False)
    # a throttle of its own: the module's other logins from this address start afresh
    monkeypatch.setattr(lab.client.app.state.auth, "throttle", LoginThrottle())
    statuses = [lan.post("/api/auth/login", json={"name": "ada", "password": f"guess-{i}"},
                         headers=LAN_ORIGIN).status_code for i in range(30)]
    assert statuses == [401] * 5 + [429] * 25  # the account's limit comes first


# --- sessions and tokens ------------------------------------------------------------------
def test_an_expired_session_authenticates_nothing(lab):
    user, secret, _ = temp_account(lab, "expiring")
    try:
        assert lab.client.get("/api/auth/me", headers=cookie(secret)).status_code == 200
        engine = lab.client.app.state.console.store.engine
        with engine.begin() as conn:
            conn.execute(sa.text("UPDATE login_sessions SET expires_at = :past "
                                 "WHERE user_id = :uid"),
                         {"past": "2000-01-01 00:00:00.000000", "uid": user["id"]})
        assert lab.client.get("/api/auth/me", headers=cookie(secret)).status_code == 401
        r = lab.client.post("/api/estop", headers={**cookie(secret), **ORIGIN})
        assert r.status_code == 401
        assert ws_refusal(lab.client, "/ws/live", {**cookie(secret), **ORIGIN}) == 1008
    finally:
        accounts_of(lab.client).remove_user("expiring")
    assert latched(lab) is False


def test_a_session_is_dead_after_logout(lab):
    _, secret, _ = temp_account(lab, "leaver")
    try:
        headers = {**cookie(secret), **ORIGIN}
        assert lab.client.post("/api/auth/logout", headers=headers).status_code == 204
        lab.client.cookies.clear()
        assert lab.client.get("/api/auth/me", headers=headers).status_code == 401
        assert lab.client.post("/api/estop", headers=headers).status_code == 401
        assert lab.client.post("/api/auth/logout", headers=headers).status_code == 401
    finally:
        lab.client.cookies.clear()
        accounts_of(lab.client).remove_user("leaver")
    assert latched(lab) is False


def test_a_removed_accounts_sessions_and_tokens_die_and_stay_dead(lab):
    _, secret, token = temp_account(lab, "fired")
    bearer = {"authorization": f"Bearer {token}"}
    assert lab.client.get("/api/auth/me", headers=bearer).json()["name"] == "fired"
    r = lab.client.delete("/api/users/fired", headers=lab.token("ada"))
    assert r.status_code == 200
    assert lab.client.get("/api/auth/me", headers=bearer).status_code == 401
    assert lab.client.get("/api/auth/me", headers=cookie(secret)).status_code == 401
    assert lab.client.post("/api/estop", headers={**cookie(secret), **ORIGIN}
                           ).status_code == 401
    # an account of the same name, added later, does not revive them
    accounts_of(lab.client).add_user("fired", "admin", None)
    try:
        assert lab.client.get("/api/auth/me", headers=bearer).status_code == 401
        assert lab.client.get("/api/auth/me", headers=cookie(secret)).status_code == 401
    finally:
        accounts_of(lab.client).remove_user("fired")
    assert latched(lab) is False


def test_a_revoked_token_is_dead_for_http_and_websockets(lab):
    temp_account(lab, "bot")
    try:
        made = lab.client.post("/api/tokens", json={"user": "bot", "label": "x"},
                               headers=lab.token("ada")).json()
        bearer = {"authorization": f"Bearer {made['token']}"}
        assert lab.client.get("/api/auth/me", headers=bearer).status_code == 200
        lab.client.delete(f"/api/tokens/{made['id']}", headers=lab.token("ada"))
        assert lab.client.get("/api/auth/me", headers=bearer).status_code == 401
        assert lab.client.post("/api/estop", headers=bearer).status_code == 401
        assert ws_refusal(lab.client, "/ws/live", bearer) == 1008
        assert ws_refusal(lab.client, "/viser", {**bearer, **ORIGIN}) == 1008
    finally:
        accounts_of(lab.client).remove_user("bot")
    assert latched(lab) is False


def test_open_live_streams_stop_when_their_credentials_end(lab):
    """The role check of a WebSocket is not only at its handshake: an account removed, a
    token revoked, a session logged out close the streams they opened (1008)."""
    accounts = accounts_of(lab.client)
    _, _, removed_token = temp_account(lab, "watcher", "viewer")
    _, _, revoked_token = temp_account(lab, "robot2", "viewer")
    _, session, _ = temp_account(lab, "leaver2", "viewer")
    revoked_id = max(t["id"] for t in accounts.list_tokens() if t["user"] == "robot2")
    try:
        with lab.client.websocket_connect("/ws/live", headers={
                "authorization": f"Bearer {removed_token}"}) as removed, \
                lab.client.websocket_connect("/ws/live", headers={
                    "authorization": f"Bearer {revoked_token}"}) as revoked, \
                lab.client.websocket_connect("/ws/live", headers={
                    **cookie(session), **ORIGIN}) as logged_out:
            for ws in (removed, revoked, logged_out):
                assert json.loads(ws.receive_text())["type"] == "hello"
            accounts.remove_user("watcher")
            accounts.revoke_token(revoked_id)
            accounts.close_session(session)
            assert [close_code(ws) for ws in (removed, revoked, logged_out)] == [1008] * 3
    finally:
        for name in ("watcher", "robot2", "leaver2"):
            if accounts.get_user(name) is not None:
                accounts.remove_user(name)


# --- the audit trail ----------------------------------------------------------------------
def test_only_logins_are_recorded_without_an_identity(lab, lan):
    """Requests without valid credentials are not recorded (nobody to name), whatever they
    try; a failed login is, with the name it tried, its source and no secret."""
    before = audit_total(lab)
    for path in ("/api/estop", "/api/estop/reset", "/api/runs", "/api/users", "/api/tokens",
                 "/api/auth/logout", "/api/rig/config", "/api/recipes"):
        lan.post(path, json={}, headers=LAN_ORIGIN)
        lan.post(path, json={}, headers={"authorization": "Bearer forged"})
        lan.post(path, json={}, headers={**cookie("forged"), **LAN_ORIGIN})
    lan.delete("/api/users/ada", headers=LAN_ORIGIN)
    lan.post("/api/auth/login", json={"name": "ada"}, headers=LAN_ORIGIN)  # 422
    lan.post("/api/auth/login", json={"name": "ada", "password": "x"}, headers=EVIL)  # 403
    lan.post("/api/auth/login", content=b"{}", headers={"content-type": "text/plain"})
    assert audit_total(lab) == before
    r = lan.post("/api/auth/login", json={"name": "ada", "password": "not-her-password"},
                 headers=LAN_ORIGIN)
    assert r.status_code == 401
    assert audit_total(lab) == before + 1
    record = lab.client.get("/api/audit", params={"limit": 1},
                            headers=lab.token("ada")).json()["items"][0]
    assert (record["actor"], record["via"], record["action"], record["status_code"],
            record["source"]) == ("ada", "none", "login", 401, LAN[0])
    assert record["detail"] == {"reason": WRONG}
    assert latched(lab) is False


def test_no_password_token_or_hash_reaches_the_audit_trail_or_the_logs(lab, caplog):
    password, wrong, short = "Sekrit-Passw0rd-XYZ", "Wr0ng-Passw0rd-QRS", "Sh0rt!x"
    admin = lab.token("ada")
    # the console's own loggers at DEBUG, everything else at its default level
    with caplog.at_level(logging.DEBUG, logger="tribo"):
        r = lab.client.post("/api/users", json={"name": "carol", "role": "operator",
                                                "password": password}, headers=admin)
        assert r.status_code == 201, r.text
        made = lab.client.post("/api/tokens", json={"user": "carol", "label": "ci"},
                               headers=admin)
        secret = made.json()["token"]
        ok = lab.client.post("/api/auth/login", json={"name": "carol", "password": password},
                             headers=ORIGIN)
        session = ok.cookies[SESSION_COOKIE]
        lab.client.cookies.clear()
        lab.client.post("/api/auth/login", json={"name": "carol", "password": wrong},
                        headers=ORIGIN)
        lab.client.post("/api/users", json={"name": "dave", "role": "viewer",
                                            "password": short}, headers=admin)  # 422
        lab.client.post("/api/auth/logout", headers={**cookie(session), **ORIGIN})
        lab.client.cookies.clear()
        listed = (lab.client.get("/api/users", headers=admin).text
                  + lab.client.get("/api/tokens", headers=admin).text)
        trail = lab.client.get("/api/audit", params={"limit": 1000}, headers=admin).text
        lab.client.delete("/api/users/carol", headers=admin)
    secrets = (password, wrong, short, secret, secret.removeprefix("tribo_"), session,
               "$argon2")
    for where, text in (("the audit trail", trail), ("the logs", caplog.text),
                        ("the account lists", listed)):
        for s in secrets:
            assert s not in text, (s[:10], where)
    assert '"user.add"' in trail and '"token.create"' in trail and '"login"' in trail


@pytest.mark.parametrize("query", [{"since": "0001-01-01T00:00:00+14:00"},
                                   {"until": "9999-12-31T23:59:59-14:00"}])
def test_audit_dates_at_the_edge_of_time_are_422_not_500(lab, quiet, query):
    r = quiet.get("/api/audit", params=query, headers=lab.token("ada"))
    assert r.status_code in (200, 422), r.status_code


# --- malformed bodies: never a 5xx --------------------------------------------------------
BODIES = {
    "array": "[]", "null": "null", "string": '"x"', "number": "1", "NaN": "NaN",
    "true": "true", "empty object": "{}", "empty": "", "spaces": "   ",
    "duplicate keys": '{"name": "ada", "password": "x", "name": "vera"}',
    "NaN password": '{"name": "ada", "password": NaN}',
    "Infinity name": '{"name": Infinity, "password": "x"}',
    "1e400": '{"name": "ada", "password": 1e400}',
    "array name": '{"name": ["ada"], "password": "x"}',
    "operator object": '{"name": {"$ne": 1}, "password": {"$ne": 1}}',
    "unknown key": '{"name": "ada", "password": "x", "role": "admin", "is_admin": true}',
    "huge name": '{"name": "' + "a" * 1_000_000 + '", "password": "x"}',
    "too large": '{"name": "' + "a" * 3_000_000 + '", "password": "x"}',
    "long password": '{"name": "ada", "password": "' + "p" * 1025 + '"}',
    "lone surrogate": '{"name": "ada", "user": "ada", "password": "\\ud800\\ud800\\ud800'
                      '\\ud800\\ud800\\ud800\\ud800\\ud800", "label": "\\udfff"}',
    "surrogate name": '{"name": "\\ud800", "user": "\\ud800", "password": "xxxxxxxxx"}',
    "NUL name": '{"name": "a\\u0000b", "user": "a\\u0000b", "password": "xxxxxxxxx"}',
    "deep": "[" * 100 + "]" * 100,
    "trailing data": '{"name": "ada", "password": "x"} {}',
    "not utf-8": "\udcff\udcfe",
    "role number": '{"name": "newbie", "role": 2}',
    "role case": '{"name": "newbie", "role": "ADMIN"}',
    "role space": '{"name": "newbie", "role": "admin "}',
    "label null": '{"user": "ada", "label": null}',
    "label too long": '{"user": "ada", "label": "' + "x" * 201 + '"}',
    "token role": '{"user": "ada", "label": "x", "role": "admin"}',
}


@pytest.mark.parametrize("body", BODIES.values(), ids=BODIES.keys())
def test_a_malformed_body_is_refused_never_5xx_and_changes_nothing(lab, quiet, body):
    raw_body = body.encode("utf-8", "surrogateescape")
    users, tokens = user_names(lab), len(accounts_of(lab.client).list_tokens())
    for path, headers in (("/api/auth/login", ORIGIN), ("/api/users", lab.token("ada")),
                          ("/api/tokens", lab.token("ada"))):
        r = quiet.post(path, content=raw_body,
                       headers={**headers, "content-type": "application/json"})
        assert r.status_code in (401, 404, 413, 422), (path, r.status_code, r.text[:200])
        assert "set-cookie" not in r.headers
    assert user_names(lab) == users
    assert len(accounts_of(lab.client).list_tokens()) == tokens


NUL_REQUESTS = [
    ("POST", "/api/auth/login", None, {"name": "a\u0000b", "password": "xxxxxxxxx"}),
    ("POST", "/api/tokens", "ada", {"user": "ada\u0000"}),
    ("POST", "/api/tokens", "ada", {"user": "vera", "label": "ci\u0000"}),
    ("DELETE", "/api/users/a%00b", "ada", None),
    ("GET", "/api/audit?actor=%00", "ada", None),
    ("GET", "/api/audit?action=%00", "ada", None),
]


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_a_nul_character_is_refused_never_5xx(request, backend):
    lab = request.getfixturevalue("lab" if backend == "sqlite" else "pg_lab")
    client = sibling(lab.client)
    answers = {}
    for method, path, who, body in NUL_REQUESTS:
        headers = {**ORIGIN, **(lab.token(who) if who else {})}
        r = client.request(method, path, headers=headers, json=body)
        answers[(method, path, json.dumps(body))] = r.status_code
    assert all(s < 500 for s in answers.values()), answers
    assert {"vera", "otto", "ada"} <= set(user_names(lab))


@pytest.mark.parametrize("path", ["/api/users/%ED%A0%80", "/api/users/a%00b",
                                  "/api/users/" + "a" * 65, "/api/tokens/0",
                                  "/api/tokens/99999999999999999999999", "/api/tokens/-1",
                                  "/api/tokens/NaN", "/api/tokens/1e3"])
def test_malformed_account_and_token_ids_are_refused_never_5xx(lab, quiet, path):
    r = quiet.delete(path, headers=lab.token("ada"))
    assert r.status_code in (404, 422), (path, r.status_code)


@pytest.mark.parametrize("query", ["since=not-a-date", "limit=1e9", "limit=0", "offset=-1",
                                   "actor=%00", "actor=%ED%A0%80", "action=%FF", "refused=maybe",
                                   "since=9999-12-31T23:59:59", "until=0001-01-01",
                                   "rig_name=" + "x" * 65, "since=2026-13-45T99:99:99"])
def test_malformed_audit_queries_are_refused_never_5xx(lab, quiet, query):
    r = quiet.get(f"/api/audit?{query}", headers=lab.token("ada"))
    assert r.status_code in (200, 422), (query, r.status_code)
