"""Holes a hostile tester found in the accounts and the HTTP rules, each closed: the last
admin removed by two admins removing each other at once, refusals of requests with valid
credentials missing from the audit trail, X-Forwarded-For trusted from loopback (the login
throttle escaped, the audit's source spoofed), connections that never finish their headers
held open for ever."""

from __future__ import annotations

import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import uvicorn
from starlette.websockets import WebSocketDisconnect
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from tests import liveserver
from tests.liveserver import LiveServer
from tests.localclient import local_client
from tests.waiting import wait_until
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.api.connection_limits import HEADER_TIMEOUT_S, KEEP_ALIVE_S, limited_protocol
from tribo.server.auth.config import AuthConfig
from tribo.server.auth.passwords import hash_password
from tribo.server.auth.throttle import PER_ACCOUNT_SOURCE
from tribo.server.storage import Store
from tribo.server.storage.accounts import Accounts
from tribo.server.storage.audit import AuditFilter, AuditLog

ROUNDS = 10
"""Rounds of two admins removing each other: the tester saw both succeed 10 times in 10."""


# --- the last admin, under concurrency ----------------------------------------------------
def _remove(client, start: threading.Barrier, headers: dict, name: str) -> int:
    start.wait()
    return client.delete(f"/api/users/{name}", headers=headers).status_code


def test_two_admins_removing_each_other_at_once_leave_one(db_url):
    store = Store(db_url)
    store.upgrade()
    accounts = Accounts(store.engine)
    accounts.add_user("vera", "viewer", None)
    app = create_app(store, load_rig(None), "fast", auth=AuthConfig(local_mode=False))
    outcomes, survivor = [], None
    with local_client(app) as client, ThreadPoolExecutor(2) as pool:
        for i in range(ROUNDS):
            a, b = f"a{i}", f"b{i}"
            tokens = {}
            for name in (a, b):
                accounts.add_user(name, "admin", None)
                tokens[name] = {"authorization": f"Bearer {accounts.create_token(name)[1]}"}
            if survivor is not None:  # a and b are the only admins now
                accounts.remove_user(survivor)
            assert accounts.count_admins() == 2
            start = threading.Barrier(2)
            statuses = sorted(f.result() for f in [
                pool.submit(_remove, client, start, tokens[a], b),
                pool.submit(_remove, client, start, tokens[b], a)])
            names = {u["name"] for u in accounts.list_users() if u["role"] == "admin"}
            outcomes.append((statuses, names))
            # one removal is done; the other is refused: the last admin (409), or its
            # token died with its account before it was checked (401)
            assert statuses in ([200, 401], [200, 409]), outcomes
            assert len(names) == 1, outcomes
            survivor = names.pop()
    store.close()


# --- refusals of requests with valid credentials are audited -------------------------------
EVIL = "http://evil.example"


def _newest(lab, before: int) -> list[dict]:
    """The audit records added since there were `before`, oldest first."""
    audit = lab.client.app.state.audit
    return list(reversed(audit.list(limit=audit.count() - before)))


REFUSALS = {
    # (who, how): method, path, headers, body -> status, action, target, words of the reason
    "cross-origin E-STOP, live session": (
        "otto", "session", "POST", "/api/estop", [("origin", EVIL)], None,
        403, "estop", None, "cross-origin"),
    "cross-origin abort, live session": (
        "otto", "session", "POST", "/api/runs/5/abort", [("origin", EVIL)], None,
        403, "run.abort", "run 5", "cross-origin"),
    "text/plain body, token": (
        "otto", "token", "POST", "/api/recipes", [("content-type", "text/plain")], b"{}",
        415, "recipe.create", None, "json"),
    "two Origin headers, live session": (
        "otto", "session", "POST", "/api/estop/reset",
        [("origin", "http://127.0.0.1"), ("origin", EVIL)], None,
        400, "estop.reset", None, "origin header is given twice"),
    "a query parameter twice, token": (
        "ada", "token", "DELETE", "/api/tokens/7?x=1&x=2", [], None,
        422, "token.revoke", "token 7", "given more than once"),
    "the role, token": (  # a viewer may stop (ISO 13850: anyone may), not reset
        "vera", "token", "POST", "/api/estop/reset", [], None, 403, "estop.reset", None,
        "operator role"),
    "an unknown route, token": (  # no route at that path: 404 (405 is a known path's)
        "otto", "token", "POST", "/api/nothing-here", [], None,
        404, "request", "POST /api/nothing-here", "not found"),
    "a method the route has not, token": (
        "otto", "token", "PATCH", "/api/estop", [], None,
        405, "request", "PATCH /api/estop", "not allowed"),
}


def _send(lab, who: str, via: str | None, method: str, path: str, headers: list,
          body: bytes | None) -> int:
    creds = (lab.token(who) if via == "token" else
             {"cookie": lab.session(who, origin=False)["cookie"]} if via == "session" else {})
    return lab.client.request(method, path, headers=[*creds.items(), *headers],
                              content=body).status_code


@pytest.mark.parametrize("case", REFUSALS, ids=list(REFUSALS))
def test_a_refused_request_with_valid_credentials_is_audited_with_its_reason(lab, case):
    who, via, method, path, headers, body, status, action, target, reason = REFUSALS[case]
    latched = lab.client.get("/api/estop", headers=lab.token("vera")).json()["latched"]
    before = lab.client.app.state.audit.count()
    assert _send(lab, who, via, method, path, headers, body) == status
    [record] = _newest(lab, before)
    assert (record["actor"], record["via"], record["action"], record["status_code"],
            record["source"]) == (who, via, action, status, "127.0.0.1"), record
    assert target is None or record["target"] == target, record
    assert reason in record["detail"]["reason"].lower(), record
    assert lab.client.get("/api/estop", headers=lab.token("vera")).json()["latched"] == latched


def test_a_cross_origin_live_stream_with_a_live_session_is_audited(lab):
    before = lab.client.app.state.audit.count()
    headers = {"cookie": lab.session("vera", origin=False)["cookie"], "origin": EVIL}
    with pytest.raises(WebSocketDisconnect) as refused:
        with lab.client.websocket_connect("/ws/live", headers=headers) as ws:
            ws.receive_text()
    assert refused.value.code == 1008
    [record] = _newest(lab, before)
    assert (record["actor"], record["via"], record["status_code"], record["target"]) == (
        "vera", "session", 403, None), record
    assert "cross-origin" in record["detail"]["reason"]
    with pytest.raises(WebSocketDisconnect):  # a forged cookie: nothing recorded
        with lab.client.websocket_connect("/ws/live", headers={
                "cookie": "tribo_session=forged", "origin": EVIL}) as ws:
            ws.receive_text()
    assert lab.client.get("/api/health").status_code == 200  # a request after it
    assert lab.client.app.state.audit.count() == before + 1


@pytest.mark.parametrize("case", REFUSALS, ids=list(REFUSALS))
def test_the_same_refusals_without_valid_credentials_write_nothing(lab, case):
    _, via, method, path, headers, body, *_ = REFUSALS[case]
    before = lab.client.app.state.audit.count()
    forged = ({"authorization": "Bearer tribo_forged"} if via == "token"
              else {"cookie": "tribo_session=forged"})
    for creds in (forged, {}):
        status = lab.client.request(method, path, headers=[*creds.items(), *headers],
                                    content=body).status_code
        assert 400 <= status < 500
    assert lab.client.app.state.audit.count() == before


# --- forwarded headers ----------------------------------------------------------------------
def _seed_account(tmp: Path) -> None:
    store = Store(liveserver.db_url(tmp))
    store.upgrade()
    Accounts(store.engine).add_user("ada", "admin", hash_password("admin-password-3"))
    store.close()


def _login_sources(tmp: Path) -> list[str | None]:
    store = Store(liveserver.db_url(tmp))
    records = AuditLog(store.engine, store.rig_name).list(AuditFilter(action="login"))
    store.close()
    return [r["source"] for r in records]


@pytest.mark.parametrize("trusted", [False, True], ids=["default", "proxy-trusted"])
def test_x_forwarded_for_is_believed_only_from_the_proxies_named(tmp_path, trusted):
    _seed_account(tmp_path)
    server = LiveServer(tmp_path, args=("--forwarded-allow-ips", "127.0.0.1") if trusted
                        else ())
    try:
        statuses = [server.api("POST", "/api/auth/login",
                               json={"name": "ada", "password": f"guess {i}"},
                               headers={"x-forwarded-for": f"10.0.0.{i}"}).status_code
                    for i in range(1, PER_ACCOUNT_SOURCE + 2)]
    finally:
        server.stop()
    sources = _login_sources(tmp_path)
    if trusted:  # a proxy on this machine names each client: five addresses, one failure each
        assert statuses == [401] * (PER_ACCOUNT_SOURCE + 1)
        assert sorted(sources) == sorted(f"10.0.0.{i}" for i in range(1, PER_ACCOUNT_SOURCE + 2))
    else:  # one client (127.0.0.1) whatever it claims: throttled after five failures
        assert statuses == [401] * PER_ACCOUNT_SOURCE + [429]
        assert set(sources) == {"127.0.0.1"}


# --- connections that never finish their headers --------------------------------------------
def _closed_after(sock: socket.socket, drip: bytes = b"", bound_s: float = 30.0
                  ) -> tuple[float, bytes]:
    """Seconds until the server closes `sock` (sending `drip` a byte every 0.2 s meanwhile)
    and what it answered; the test fails past `bound_s`."""
    start = time.monotonic()
    sock.settimeout(0.2)
    answer = b""
    while time.monotonic() - start < bound_s:
        if drip:
            try:
                sock.send(drip[:1])
            except OSError:  # closed under our feet
                return time.monotonic() - start, answer
            drip = drip[1:] or b"x"
        try:
            chunk = sock.recv(4096)
        except TimeoutError:
            continue
        except ConnectionResetError:
            return time.monotonic() - start, answer
        if not chunk:
            return time.monotonic() - start, answer
        answer += chunk
    raise AssertionError(f"still open after {bound_s} s (answer so far {answer!r})")


def test_connections_that_never_finish_their_headers_are_closed(tmp_path):
    """With the defaults: 10 s for the headers, whether the client sends nothing, part of
    them, or a byte at a time; 5 s idle after an answer; 16 KiB of headers at most."""
    server = LiveServer(tmp_path)
    port = server.port
    partial = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n"
    try:
        def measure(kind: str) -> tuple[float, bytes]:
            with socket.create_connection(("127.0.0.1", port)) as sock:
                if kind == "partial":
                    sock.sendall(partial)
                elif kind == "keep-alive":
                    sock.sendall(partial + b"\r\n")
                elif kind == "too large":
                    sock.sendall(partial + b"X-Pad: " + b"a" * 20_000 + b"\r\n")
                return _closed_after(sock, drip=partial if kind == "drip" else b"")

        kinds = ["silent", "partial", "drip", "keep-alive", "too large"]
        with ThreadPoolExecutor(len(kinds)) as pool:
            results = dict(zip(kinds, pool.map(measure, kinds), strict=True))
    finally:
        server.stop()
    for kind in ("silent", "partial", "drip"):
        seconds, answer = results[kind]
        assert HEADER_TIMEOUT_S - 0.5 < seconds < HEADER_TIMEOUT_S + 5, (kind, results)
    assert results["silent"][1] == b""
    assert results["partial"][1].startswith(b"HTTP/1.1 408 "), results
    seconds, answer = results["keep-alive"]
    assert answer.startswith(b"HTTP/1.1 200 ") and KEEP_ALIVE_S - 0.5 < seconds < (
        KEEP_ALIVE_S + 5), results
    seconds, answer = results["too large"]
    assert answer.startswith(b"HTTP/1.1 431 ") and seconds < 5, results


class _Server(uvicorn.Server):
    def install_signal_handlers(self) -> None:  # in a thread: no signals of its own
        pass


@pytest.mark.parametrize("base", [H11Protocol, HttpToolsProtocol], ids=["h11", "httptools"])
def test_both_http_implementations_keep_the_header_deadline(base):
    """uvicorn picks httptools when it is installed, h11 otherwise: both are limited."""
    async def app(scope, receive, send):
        await send({"type": "http.response.start", "status": 204, "headers": []})
        await send({"type": "http.response.body", "body": b""})

    port = liveserver.free_port()
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                            lifespan="off", h11_max_incomplete_event_size=4096,
                            timeout_keep_alive=1,
                            http=limited_protocol(base, header_timeout_s=0.5,
                                                  max_header_bytes=4096))
    server = _Server(config)
    thread = threading.Thread(target=server.run)
    thread.start()
    try:
        wait_until(lambda: server.started or not thread.is_alive(), 30, "uvicorn started",
                   interval_s=0.02)
        assert server.started, "uvicorn did not start"
        with socket.create_connection(("127.0.0.1", port)) as sock:
            sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
            seconds, answer = _closed_after(sock, bound_s=10)
        assert answer.startswith(b"HTTP/1.1 204 ") and 0.9 < seconds < 3  # idle 1 s
        with socket.create_connection(("127.0.0.1", port)) as sock:
            seconds, answer = _closed_after(sock, drip=b"GET / HTTP/1.1\r\n", bound_s=10)
        assert 0.4 < seconds < 2.5 and answer.startswith(b"HTTP/1.1 408 "), (seconds, answer)
        with socket.create_connection(("127.0.0.1", port)) as sock:
            sock.sendall(b"GET / HTTP/1.1\r\nX-Pad: " + b"a" * 8000)
            seconds, answer = _closed_after(sock, bound_s=10)
        assert seconds < 0.4 and answer[:12] in (b"HTTP/1.1 431", b"HTTP/1.1 400"), answer
    finally:
        server.should_exit = True
        thread.join(30)
