"""Fixtures of the API's tests: a networked lab console, on SQLite and on PostgreSQL."""

from __future__ import annotations

import pytest

from tests.server.api.lab import open_lab


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def lab(request, tmp_path_factory):
    """A console as a networked lab runs it (no local mode), an account of each role with a
    session and a token (tests.server.api.lab), one per test module and backend."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('lab') / 'tribo.db'}"
    else:
        url = request.getfixturevalue("pg_server").create_database()
    with open_lab(url) as lab:
        yield lab
