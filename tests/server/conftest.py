"""Fixtures of the server's tests: a migrated store, the console app in fast pace (both on
SQLite and on PostgreSQL), and a control loop stepped by the test."""

from __future__ import annotations

import os
from multiprocessing import Pipe

import pytest

from tests.localclient import local_client
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.control.loop import ControlLoop
from tribo.server.control.ring import SampleRing
from tribo.server.storage import Store


@pytest.fixture(params=["sqlite", "postgresql"], ids=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    """A database of the test's own: a SQLite file, or a fresh PostgreSQL database at the
    newest migration (tests.pg.SQLITE_ONLY keeps a test on SQLite)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'tribo.db'}"
        return
    server = request.getfixturevalue("pg_server")
    url = server.migrated_database()
    yield url
    server.drop_database(url)


@pytest.fixture(scope="module", params=["sqlite", "postgresql"], ids=["sqlite", "postgresql"])
def module_db_url(request, tmp_path_factory):
    """`db_url` for a module's one console (a module-scoped `client` of its own)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path_factory.mktemp('db') / 'tribo.db'}"
        return
    server = request.getfixturevalue("pg_server")
    url = server.migrated_database()
    yield url
    server.drop_database(url)


@pytest.fixture
def store(db_url):
    """An upgraded store of its own (SQLite and PostgreSQL)."""
    s = Store(db_url)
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
def client(db_url):
    """The console (its own database, the reference rig, fast pace), started."""
    store = Store(db_url)
    app = create_app(store, load_rig(None), "fast")
    with local_client(app) as c:
        yield c
    store.close()  # its pooled connections, before a PostgreSQL database is dropped
