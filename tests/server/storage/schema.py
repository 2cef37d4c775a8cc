"""Test helpers: what a database's schema is, against the models (any backend)."""

from __future__ import annotations

import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

from tribo.server.storage.models import Base


def schema_diff(url: str, metadata: sa.MetaData = Base.metadata) -> list:
    """What autogenerate would change to bring the database at `url` to `metadata`."""
    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            mc = MigrationContext.configure(conn, opts={"compare_type": True})
            return compare_metadata(mc, metadata)
    finally:
        engine.dispose()


def tables_and_version(url: str) -> tuple[set[str], list[str]]:
    """The database's tables and its Alembic revision(s)."""
    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            tables = set(sa.inspect(conn).get_table_names())
            versions = []
            if "alembic_version" in tables:
                versions = list(conn.exec_driver_sql("SELECT version_num FROM alembic_version")
                                .scalars())
        return tables, versions
    finally:
        engine.dispose()
