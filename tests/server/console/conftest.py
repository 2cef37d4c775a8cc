"""The console tests' console: one started per test module (its own database, SQLite and
PostgreSQL, the reference rig, fast pace), shared by the module's tests, each of which
leaves it as it found it."""

from __future__ import annotations

import pytest

from tests.localclient import local_client
from tests.server.console.waits import wait_idle
from tribo.controller.sim.rig_file import load_rig
from tribo.server.api.app import create_app
from tribo.server.storage import Store


@pytest.fixture(scope="module")
def shared_client(module_db_url):
    store = Store(module_db_url)
    app = create_app(store, load_rig(None), "fast")
    with local_client(app) as c:
        yield c
    store.close()  # its pooled connections, before a PostgreSQL database is dropped


@pytest.fixture
def client(shared_client):
    """The module's console: idle, nothing latched or queued, before and after the test."""
    wait_idle(shared_client)
    yield shared_client
    wait_idle(shared_client)
