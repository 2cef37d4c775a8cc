"""Engine creation and the locations of the Alembic files, independent of the CWD."""

from __future__ import annotations

from pathlib import Path

import sqlalchemy as sa
from sqlalchemy.engine import URL, Engine, make_url
from sqlalchemy.pool import StaticPool

import tribo.migrations

DEFAULT_URL = "sqlite:///data/tribo.db"
"""The console's database when none is named; the path is relative to the CWD."""

PROJECT_ROOT = Path(__file__).resolve().parents[2]
ALEMBIC_INI = PROJECT_ROOT / "alembic.ini"
"""The developers' Alembic configuration (a checkout only; an installed wheel has none)."""
MIGRATIONS_DIR = Path(tribo.migrations.__file__).resolve().parent
"""The migrations (the repository's migrations/, installed as `tribo.migrations`), so an
installed wheel upgrades its own database."""


def _is_sqlite_memory(url: URL) -> bool:
    db = url.database
    return db in (None, "", ":memory:") or url.query.get("mode") == "memory"


WAL_AUTOCHECKPOINT_PAGES = 20000
"""SQLite checkpoints the WAL by itself only past 80 MB: the supervisor checkpoints it
every few seconds (`Store.checkpoint`), so a request's commit (an emergency stop's) does not
pay for a checkpoint and its fsync."""


def _on_sqlite_connect(dbapi_connection, connection_record) -> None:
    """Per connection: WAL (readers never block the run writing its trace), foreign keys
    enforced (SQLite leaves them off by default, so ON DELETE would silently not happen),
    synchronous=NORMAL, which WAL makes safe against corruption and which keeps one commit
    per trace block cheap, and the checkpoints left to the supervisor."""
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute(f"PRAGMA wal_autocheckpoint={WAL_AUTOCHECKPOINT_PAGES}")
    finally:
        cursor.close()


PG_POOL_SIZE = 5
"""Connections a console keeps open to PostgreSQL: its supervisor, its recorder, the live
stream and a few requests at once (each holds one only for its short transaction)."""
PG_MAX_OVERFLOW = 15
"""Extra connections under a burst of requests, closed again when returned."""
PG_CONNECT_TIMEOUT_S = 10
"""A server that does not answer fails the start-up or the request instead of hanging."""


def make_engine(url: str | URL = DEFAULT_URL, **kwargs) -> Engine:
    """An engine for any SQLAlchemy URL; SQLite gets WAL and foreign keys on every connection.

    A file database's folder is created if missing. An in-memory SQLite database is one
    shared connection (StaticPool), so the migrations and the store see the same database.
    PostgreSQL (`postgresql+psycopg://`): a small pool whose connections are tested before
    use (pool_pre_ping: a restarted server or a dropped connection costs a reconnect, not a
    failed request) and a connect timeout.
    """
    u = make_url(url)
    is_sqlite = u.get_backend_name() == "sqlite"
    if u.get_backend_name() == "postgresql":
        if u.drivername == "postgresql":  # SQLAlchemy's default is psycopg2: we ship psycopg 3
            u = u.set(drivername="postgresql+psycopg")
        kwargs.setdefault("pool_pre_ping", True)
        if "poolclass" not in kwargs:  # a NullPool or StaticPool takes no size
            kwargs.setdefault("pool_size", PG_POOL_SIZE)
            kwargs.setdefault("max_overflow", PG_MAX_OVERFLOW)
        if u.get_driver_name() in ("psycopg", "psycopg2") and "connect_timeout" not in u.query:
            connect_args = dict(kwargs.get("connect_args") or {})
            connect_args.setdefault("connect_timeout", PG_CONNECT_TIMEOUT_S)
            kwargs["connect_args"] = connect_args
    if is_sqlite:
        if _is_sqlite_memory(u):
            kwargs.setdefault("poolclass", StaticPool)
            kwargs.setdefault("connect_args", {"check_same_thread": False})
        elif u.database and not u.database.startswith("file:"):
            Path(u.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
    engine = sa.create_engine(u, **kwargs)
    if is_sqlite:
        sa.event.listen(engine, "connect", _on_sqlite_connect)
    return engine
