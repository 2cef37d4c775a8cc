"""The console's store: SQLAlchemy 2 models, Alembic-migrated, SQLite (WAL) by default.

    store = Store("sqlite:///data/tribo.db")
    store.upgrade()                       # alembic upgrade head, from any CWD
    run = store.create_run(recipe, rig, seed=1)

Run statuses and their transitions are `controller.lifecycle`'s.
"""

from tribo.server.storage.db import DEFAULT_URL, make_engine
from tribo.server.storage.errors import Conflict, InvalidTransition, NotFound, StoreError
from tribo.server.storage.models import Base
from tribo.server.storage.runs import INTERRUPTED_REASON, QUEUE_CLEARED_REASON
from tribo.server.storage.store import Store

__all__ = [
    "DEFAULT_URL", "INTERRUPTED_REASON", "QUEUE_CLEARED_REASON", "Base", "Conflict",
    "InvalidTransition", "NotFound", "Store", "StoreError", "make_engine",
]
