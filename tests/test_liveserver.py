"""The live-server helper starts the server on another port when its first one is taken
(a second test run on the machine may take a free port before the server binds it), and
takes only its own server's answer for "up"."""

from __future__ import annotations

import socket

from tests import liveserver
from tests.liveserver import LiveServer, free_port


def test_a_taken_port_is_left_for_another_and_the_server_is_ours(tmp_path, monkeypatch):
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()  # answers nothing: as a foreign program on the port would
    ports = iter([taken.getsockname()[1], free_port()])
    monkeypatch.setattr(liveserver, "free_port", lambda: next(ports))
    try:
        server = LiveServer(tmp_path)
        try:
            assert server.port != taken.getsockname()[1]
            health = server.api("GET", "/api/health").json()
            assert liveserver.started_by(health["control_process_pid"], server.proc.pid)
        finally:
            server.stop()
    finally:
        taken.close()
