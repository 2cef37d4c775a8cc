"""Fixtures of the whole suite: the PostgreSQL server the database tests run against."""

from __future__ import annotations

import pytest

from tests.pg import FAST_SETTINGS, PostgresServer, bin_dir_or_skip


@pytest.fixture(scope="session")
def pg_server():
    """A PostgreSQL server of this session's own, started on first use and stopped at the
    end (skipped without Debian's binaries; in CI their absence fails instead)."""
    server = PostgresServer.start(bin_dir_or_skip(), FAST_SETTINGS)
    yield server
    server.stop()
