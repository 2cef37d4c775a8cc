"""The console's store: recipes, the run queue, traces, events, results and profiles.

Every method opens its own short transaction and returns plain JSON-ready dicts
(datetimes as ISO 8601 strings in UTC), so callers never hold ORM objects or sessions.

A store works for one rig (`Store(url, rig_name=...)`): several consoles, one per rig, can
share one database (PostgreSQL), each with its own queue, console events, disk profiles and
rig-model versions. Recipes are shared; any rig's run can be read by id.

`Store` is made of one part per concern, each in its own module on the same `StoreCore`
(`core`): `recipes`, `runs` (and the queue), `traces`, `events` (a run's and the
console's), `run_results`, `profiles`, `model_versions`; here the schema's upgrade.
"""

from __future__ import annotations

import sqlalchemy as sa

from tribo.server.storage.core import lock_key
from tribo.server.storage.db import ALEMBIC_INI, MIGRATIONS_DIR
from tribo.server.storage.events import EventStore
from tribo.server.storage.model_versions import ModelVersionStore
from tribo.server.storage.profiles import ProfileStore
from tribo.server.storage.recipes import RecipeStore
from tribo.server.storage.run_results import RunResultStore
from tribo.server.storage.runs import RunStore
from tribo.server.storage.traces import TraceStore

MIGRATION_LOCK = "tribo:migrations"


class Store(RecipeStore, RunStore, TraceStore, EventStore, RunResultStore, ProfileStore,
            ModelVersionStore):
    """The console's database, as rig `rig_name`'s console sees it. `Store(url)` connects
    lazily; call `upgrade()` once at start-up so the schema is the one these methods
    expect."""

    def checkpoint(self) -> None:
        """Move SQLite's write-ahead log into the database (PASSIVE: never waits for a
        reader or writer); called by the supervisor, off the requests' path. Other
        databases: nothing to do."""
        if self.engine.dialect.name == "sqlite":
            with self.engine.connect() as conn:
                conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")

    def upgrade(self, revision: str = "head") -> None:
        """Run `alembic upgrade <revision>` on this store's database, from any CWD.

        alembic.ini and migrations/ are found from this package's location; the store's own
        connection is handed to env.py, so even an in-memory database is migrated in place,
        and the application's logging configuration is left alone. On PostgreSQL the
        migration holds an advisory lock, so consoles started at once do not race it.
        """
        # lazy: Alembic only when the schema is upgraded (once, at start-up)
        from alembic import command
        from alembic.config import Config

        if not MIGRATIONS_DIR.is_dir():
            raise FileNotFoundError(f"no Alembic migrations at {MIGRATIONS_DIR}")
        cfg = Config(str(ALEMBIC_INI)) if ALEMBIC_INI.is_file() else Config()
        cfg.set_main_option("script_location", str(MIGRATIONS_DIR).replace("%", "%%"))
        cfg.attributes["configure_logger"] = False
        with self.engine.begin() as connection:
            if self._is_postgresql:
                # Consoles starting together migrate one after the other: the next one
                # finds the schema done (DDL is transactional here; the lock is released
                # when this transaction commits).
                connection.execute(sa.select(sa.func.pg_advisory_xact_lock(
                    lock_key(MIGRATION_LOCK))))
            cfg.attributes["connection"] = connection
            command.upgrade(cfg, revision)
