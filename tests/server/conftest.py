"""Fixtures of the server's tests: a migrated store, the console app in fast pace, and a
control loop stepped by the test."""

from __future__ import annotations

import os
from multiprocessing import Pipe

import pytest
from fastapi.testclient import TestClient

from controller.recipe import load_rig
from server.api.app import create_app
from server.control.loop import ControlLoop
from server.control.ring import SampleRing
from server.storage import Store


@pytest.fixture
def store(tmp_path):
    """An upgraded SQLite store of its own."""
    s = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    s.upgrade()
    yield s
    s.close()


@pytest.fixture
def loop():
    """A control loop (no process of its own, fast pace, the reference rig) that the test
    steps (`_period`) and commands (`_handle`); its messages are collected in `sent`."""
    cmd_r, cmd_w = Pipe(duplex=False)
    msg_r, msg_w = Pipe(duplex=False)
    with SampleRing() as ring:
        control = ControlLoop(ring.name, {}, "fast", 0, cmd_r, msg_w, os.getpid())
        control.sent = []
        control._send = control.sent.append
        yield control
        control.ring.close()
    for conn in (cmd_r, cmd_w, msg_r, msg_w):
        conn.close()


@pytest.fixture
def client(tmp_path):
    """The console (its own database, the reference rig, fast pace), started."""
    app = create_app(Store(f"sqlite:///{tmp_path / 'tribo.db'}"), load_rig(None), "fast")
    with TestClient(app) as c:
        yield c
