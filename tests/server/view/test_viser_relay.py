"""The viser relay: an app with just the router and a RigView. viser's client page comes
through `/viser/` byte for byte, and its WebSocket through `/viser` (the URL the client
derives from the page `/viser/`) with the `viser-v…` subprotocol echoed; viser's own port
gives the scene to no connection without the view's key; no path breaks the relay."""

from __future__ import annotations

import gzip
import socket
from pathlib import Path

import httpx
import msgspec
import pytest
import viser
import websockets.sync.client
import zstandard
from fastapi import FastAPI
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from viser import _messages

from tests.waiting import wait_until
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.view import viser_relay
from tribo.server.view.rig_view import VIEW_KEY_HEADER, RigView
from tribo.server.view.viser_relay import viser_router

PROTOCOL = f"viser-v{viser.__version__}"
INDEX = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_bytes()


@pytest.fixture(scope="module")
def view():
    v = RigView(lambda: None, RigConfig)
    yield v
    v.stop()


@pytest.fixture(scope="module")
def client(view):
    app = FastAPI()
    app.include_router(viser_router(lambda: view.port, info=view.info,
                                    get_key=lambda: view.key))
    with TestClient(app) as c:
        yield c


def decode(frame: bytes) -> list[dict]:
    """viser's wire frame: [u64 raw length][u64 zstd length][zstd msgpack][binary buffers]."""
    raw_len = int.from_bytes(frame[:8], "little")
    zlen = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + zlen], max_output_size=raw_len)
    return msgspec.msgpack.decode(inner)["messages"]


def receive_until(ws, predicate, max_frames: int = 50) -> list[dict]:
    seen: list[dict] = []
    for _ in range(max_frames):
        seen.extend(decode(ws.receive_bytes()))
        if predicate(seen):
            return seen
    raise AssertionError(f"not received in {max_frames} frames: {[m['type'] for m in seen]}")


def camera_message() -> bytes:
    """What the browser sends once its canvas is up: viser counts a client from then on."""
    msg = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.4, -0.4, 0.3), fov=1.0, near=0.01, far=100.0,
        image_height=600, image_width=800, look_at=(0.0, 0.0, 0.0), up_direction=(0, 0, 1.0))
    return msgspec.msgpack.encode(msg.as_serializable_dict())


def soon(predicate, what: str, timeout_s: float = 5.0) -> None:
    """Wait for a state viser reaches at once (its own threads): 5 s only bounds a hang."""
    wait_until(predicate, timeout_s, what, interval_s=0.02)


def test_index_html_comes_through_the_relay(client):
    r = client.get("/viser/")  # TestClient asks for gzip: viser's gzip is passed through
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert r.headers["content-encoding"] == "gzip"
    assert r.content == INDEX
    r = client.get("/viser/", headers={"accept-encoding": "identity"})
    assert r.headers.get("content-encoding", "identity") == "identity"
    assert int(r.headers["content-length"]) == len(INDEX)
    assert r.content == INDEX
    assert client.get("/viser/index.html").content == INDEX
    with client.stream("GET", "/viser/", headers={"accept-encoding": "gzip"}) as r:
        raw = b"".join(r.iter_raw())  # the bytes on the wire: viser's gzip, untouched
    assert len(raw) == int(r.headers["content-length"]) < len(INDEX)
    assert gzip.decompress(raw) == INDEX
    head = client.head("/viser/", headers={"accept-encoding": "identity"})
    assert head.status_code == 200 and head.content == b""
    assert head.headers["content-type"].startswith("text/html")
    assert int(head.headers["content-length"]) == len(INDEX)


def test_relay_redirects_the_bare_prefix_and_passes_404(client):
    r = client.get("/viser?darkMode", follow_redirects=False)
    assert r.status_code == 307
    assert r.headers["location"] == "/viser/?darkMode"
    assert client.get("/viser/no-such-file.js").status_code == 404
    assert client.get("/viser/%2e%2e/%2e%2e/pyproject.toml").status_code == 404


def test_websocket_through_the_relay_gets_the_scene_and_counts_the_client(client, view):
    with client.websocket_connect("/viser", subprotocols=[PROTOCOL]) as ws:
        assert ws.accepted_subprotocol == PROTOCOL
        seen = receive_until(ws, lambda ms: any(m["type"] == "ReplayDoneMessage" for m in ms))
        created = {(m["type"], m.get("name")) for m in seen}
        assert ("CylinderMessage", "/rig/disk") in created
        assert ("BoxMessage", "/rig/carrier") in created
        assert ("FrameMessage", "/rig/normal_force") in created
        assert client.get("/api/rig-view").json()["relay_connections"] == 1

        ws.send_bytes(camera_message())  # browser -> viser
        soon(lambda: view.client_count == 1, "the view's one client")
        info = client.get("/api/rig-view").json()
        assert info["clients"] == 1 and info["port"] == view.port

        view.update({"disk_angle_deg": 90.0, "normal_force_n": 100.0}, RigConfig())
        moved = receive_until(ws, lambda ms: any(
            m["type"] == "SetOrientationMessage" and m["name"] == "/rig/disk" for m in ms))
        wxyz = next(m["wxyz"] for m in reversed(moved) if m["type"] == "SetOrientationMessage"
                    and m["name"] == "/rig/disk")
        assert wxyz == pytest.approx(list(view.disk_handle.wxyz))  # live updates reach it
    soon(lambda: view.client_count == 0, "the view's client gone")
    soon(lambda: client.get("/api/rig-view").json()["relay_connections"] == 0,
             "the relay's connection closed")


def test_trailing_slash_path_works_too(client):
    with client.websocket_connect("/viser/", subprotocols=[PROTOCOL]) as ws:
        assert ws.accepted_subprotocol == PROTOCOL
        assert decode(ws.receive_bytes())


def test_version_mismatch_close_reaches_the_browser(client):
    with client.websocket_connect("/viser", subprotocols=["viser-v0.0.1"]) as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_bytes()
    assert closed.value.code == 1002  # the client shows viser's version-mismatch notice
    assert "Version mismatch" in closed.value.reason


def test_relay_without_viser_answers_502_and_refuses_the_websocket():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        dead = s.getsockname()[1]  # closed again: nothing listens there
    app = FastAPI()
    app.include_router(viser_router(lambda: dead))
    with TestClient(app) as c:
        assert c.get("/viser/").status_code == 502
        with pytest.raises(WebSocketDisconnect):
            with c.websocket_connect("/viser", subprotocols=[PROTOCOL]):
                pass
        assert c.get("/api/rig-view").json() == {"path": "/viser/", "port": dead,
                                                 "relay_connections": 0,
                                                 "relay_connections_total": 0}


def direct(view, **headers):
    """A WebSocket straight to viser's port, as any process on the machine could open."""
    return websockets.sync.client.connect(f"ws://127.0.0.1:{view.port}",
                                          subprotocols=[PROTOCOL], additional_headers=headers,
                                          open_timeout=10, close_timeout=10)


def test_viser_port_gives_the_scene_only_to_the_key():
    view = RigView(lambda: None, RigConfig)  # its own: the refusals counted from 0
    try:
        for headers in ({}, {VIEW_KEY_HEADER: "guessed"}, {VIEW_KEY_HEADER: view.key[:-1]},
                        {"Authorization": f"Bearer {view.key}"}):
            with direct(view, **headers) as ws:
                with pytest.raises(websockets.exceptions.ConnectionClosed) as closed:
                    ws.recv(timeout=10)  # closed before viser sends the first message
            assert closed.value.rcvd.code == 1008, headers
            assert "/viser/" in closed.value.rcvd.reason
        assert view.refused_connections == 4
        assert view.info()["refused_connections"] == 4
        assert view.client_count == 0
        with direct(view, **{VIEW_KEY_HEADER: view.key}) as ws:  # the relay's way in
            seen: list[dict] = []
            while not any(m["type"] == "ReplayDoneMessage" for m in seen):
                seen.extend(decode(ws.recv(timeout=10)))
            created = {(m["type"], m.get("name")) for m in seen}
            assert ("CylinderMessage", "/rig/disk") in created
        assert view.refused_connections == 4
    finally:
        view.stop()


def test_a_relay_without_the_key_gets_no_scene(view):
    app = FastAPI()
    app.include_router(viser_router(lambda: view.port, info_path=None))
    with TestClient(app) as c:
        with c.websocket_connect("/viser", subprotocols=[PROTOCOL]) as ws:
            with pytest.raises(WebSocketDisconnect) as closed:
                ws.receive_bytes()
    assert closed.value.code == 1008


@pytest.mark.parametrize("path", ["/viser/index.html%00", "/viser/index.html%7f",
                                  "/viser/%1b%5b31m", "/viser/index.html%e2%80%ae",
                                  "/viser/a%20b?x=%00"])
def test_any_path_is_a_404_and_the_upstream_client_is_closed(client, monkeypatch, path):
    made: list[httpx.AsyncClient] = []

    class Recorded(httpx.AsyncClient):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(viser_relay.httpx, "AsyncClient", Recorded)
    r = client.get(path)
    assert r.status_code == 404, r.text
    assert len(made) == 1 and made[0].is_closed


def test_a_connection_made_before_the_guard_is_closed_before_the_scene(monkeypatch):
    """viser listens from its construction on; a process that connects in the moment
    before the view guards the port is closed too, before the scene is built."""
    early: dict = {}

    class Early(viser.ViserServer):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            early["ws"] = websockets.sync.client.connect(
                f"ws://127.0.0.1:{self.get_port()}", subprotocols=[PROTOCOL], open_timeout=10)
            soon(lambda: len(self._websock_server._live_connections) == 1,
                     "the early connection live")

    monkeypatch.setattr(viser, "ViserServer", Early)
    view = RigView(lambda: None, RigConfig)
    try:
        seen: list[dict] = []
        with pytest.raises(websockets.exceptions.ConnectionClosed) as closed:
            while True:
                seen.extend(decode(early["ws"].recv(timeout=10)))
        assert closed.value.rcvd.code == 1008
        assert not [m for m in seen if str(m.get("name", "")).startswith("/rig")]
        assert view.refused_connections == 1
    finally:
        early["ws"].close()
        view.stop()


def raw_frames_with_handshake(port: int, frames: list[bytes]) -> bytes:
    """The upgrade request with `frames` right behind it in one send, as a local process
    without the key could write them; returns what viser answered until it closed."""
    import base64
    import os

    from websockets.frames import Frame, Opcode

    request = (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               "Connection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}\r\n"
               f"Sec-WebSocket-Protocol: {PROTOCOL}\r\n\r\n").encode()
    data = b"".join(Frame(Opcode.BINARY, f).serialize(mask=True, extensions=[])
                    for f in frames)
    answer = b""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(request + data)
        try:
            while chunk := s.recv(65536):
                answer += chunk
                if b"\x88" in answer.split(b"\r\n\r\n", 1)[-1][:1]:  # viser's close frame
                    break
        except TimeoutError:
            pass
    return answer


def test_frames_sent_with_the_handshake_of_a_refused_connection_change_nothing(monkeypatch):
    """A refused connection's frames already in viser's buffer are dropped, not handled:
    its GUI update setting the vertical scale to ×1 is never applied, while the same
    update from the keyed connection opened after it is (×5, the only one recorded)."""
    view = RigView(lambda: None, RigConfig)
    applied: list[float | None] = []
    original = view.set_vertical_scale

    def recorded(scale):
        applied.append(scale)
        original(scale)

    monkeypatch.setattr(view, "set_vertical_scale", recorded)
    live = view.server._websock_server._live_connections
    try:
        uuid = view._gui_scale_choice._impl.uuid

        def update(value: str) -> bytes:
            return msgspec.msgpack.encode(_messages.GuiUpdateMessage(
                uuid=uuid, updates={"value": value}).as_serializable_dict())

        answer = raw_frames_with_handshake(view.port, [camera_message(), update("×1"),
                                                       update("×1")])
        assert b" 101 " in answer.split(b"\r\n", 1)[0]
        soon(lambda: view.refused_connections == 1 and not live,
                 "the connection refused")
        with direct(view, **{VIEW_KEY_HEADER: view.key}) as ws:
            ws.send(camera_message())
            ws.send(update("×5"))
            soon(lambda: applied, "the message applied")
        assert applied == [5.0]
        assert view._fixed_scale == 5.0
    finally:
        view.stop()


def test_a_connection_the_guard_cannot_find_is_refused(monkeypatch):
    """Fail closed: even the key does not admit a connection the view cannot look up."""
    monkeypatch.setattr(RigView, "_connection_of", staticmethod(lambda live, client_id: None))
    view = RigView(lambda: None, RigConfig)
    try:
        with direct(view, **{VIEW_KEY_HEADER: view.key}) as ws:
            seen: list[dict] = []
            with pytest.raises(websockets.exceptions.ConnectionClosed) as closed:
                while True:
                    seen.extend(decode(ws.recv(timeout=10)))
        assert closed.value.rcvd.code == 1011
        assert not seen
        assert view.refused_connections == 1
        assert view.client_count == 0
    finally:
        view.stop()


@pytest.mark.parametrize(("accept", "encoding"), [
    (b"gzip\xe9", "identity"), (b"gzip, \xff\xfe", "gzip"), (b"br;q=1, GZIP ;q=0.5", "gzip"),
    (b"gzip;q=0", "identity"), (b"x" * 4000, "identity"), (b"identity", "identity")])
def test_any_accept_encoding_is_answered_with_gzip_or_identity(client, accept, encoding):
    r = client.get("/viser/", headers={"accept-encoding": accept})
    assert r.status_code == 200
    assert r.headers.get("content-encoding") == encoding
    assert r.content == INDEX


@pytest.mark.parametrize("offered", [b"viser-v\xe9", b"viser-v1 2", b'viser-v"1"',
                                     b"viser-v" + b"1" * 5000, b"viser-v" + b"1" * 33])
def test_a_subprotocol_viser_cannot_take_is_not_passed_on(client, offered):
    """Not passed on: viser sees no version and answers 1002, with a short reason."""
    with client.websocket_connect("/viser", headers={"sec-websocket-protocol": offered}) as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_bytes()
    assert closed.value.code == 1002
    assert "Client: unknown" in closed.value.reason


def test_the_longest_subprotocol_passed_on_still_reaches_viser(client):
    offered = "viser-v" + "1" * 32
    with client.websocket_connect("/viser", subprotocols=[offered]) as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_bytes()
    assert closed.value.code == 1002
    assert f"Client: {'1' * 32}" in closed.value.reason
