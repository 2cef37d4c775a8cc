"""Fixtures of the server's tests: a migrated store, and the console app in fast pace."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from controller.recipe import load_rig
from server.api.app import create_app
from server.storage import Store


@pytest.fixture
def store(tmp_path):
    """An upgraded SQLite store of its own."""
    s = Store(f"sqlite:///{tmp_path / 'tribo.db'}")
    s.upgrade()
    yield s
    s.close()


@pytest.fixture
def client(tmp_path):
    """The console (its own database, the reference rig, fast pace), started."""
    app = create_app(Store(f"sqlite:///{tmp_path / 'tribo.db'}"), load_rig(None), "fast")
    with TestClient(app) as c:
        yield c
