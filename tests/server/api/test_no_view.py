"""A console whose 3D view cannot be guarded starts without it: the rest works, the relay
and `/api/rig-view` answer 503 saying why, and stopping it stops what it started."""

from __future__ import annotations

import logging

import pytest
from starlette.websockets import WebSocketDisconnect

from tests.localclient import local_client
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.live.stream import LiveStream
from tribo.server.storage import Store
from tribo.server.view.rig_view import RigView

REASON = "viser 9.9 cannot be guarded (its WebSocket server is not the one this view knows)"


def test_a_view_that_cannot_be_guarded_leaves_the_console_running_without_it(
        tmp_path, monkeypatch, caplog):
    def unguardable(self) -> None:
        raise RuntimeError(REASON)

    monkeypatch.setattr(RigView, "_guard", unguardable)
    store = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    app = create_app(store, load_rig(None), "fast")
    console = app.state.console
    with caplog.at_level(logging.ERROR, logger="tribo.app"), local_client(app) as client:
        assert app.state.rig_view is None
        assert console.host.control.is_alive()
        r = client.get("/api/rig")
        assert r.status_code == 200, r.text
        for path in ("/api/rig-view", "/viser/", "/viser/index.html"):
            r = client.get(path)
            assert r.status_code == 503, (path, r.text)
            assert REASON in r.text, (path, r.text)
        with pytest.raises(WebSocketDisconnect) as closed:
            with client.websocket_connect("/viser", subprotocols=["viser-v1.1.1"]) as ws:
                ws.receive_bytes()
        assert closed.value.code == 1011
        assert any("without its 3D view" in m and REASON in m for m in caplog.messages)
    assert not console.host.control.is_alive()


def test_a_start_up_that_fails_after_the_console_started_stops_it(tmp_path, monkeypatch):
    """Not a control process left running: what the lifespan started, it stops again."""
    def broken(self) -> None:
        raise RuntimeError("the live stream cannot start")

    monkeypatch.setattr(LiveStream, "start", broken)
    store = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    app = create_app(store, load_rig(None), "fast")
    with pytest.raises(RuntimeError, match="live stream"):
        with local_client(app):
            pass
    assert app.state.console.host.control is not None
    assert not app.state.console.host.control.is_alive()
