"""One rig's view of the database, what every part of the store builds on: the engine and
its sessions, the ids' range, the rig's name and the locks that serialise its queue and
its model activations across every console of the database.

The store is one class (`server.storage.store.Store`) made of one part per concern
(recipes, runs, traces, events, run results, profiles, rig-model versions), each a
`StoreCore`: the parts share this state and nothing else.
"""

from __future__ import annotations

import hashlib
import re
import threading
from typing import Any, Self

import sqlalchemy as sa
from sqlalchemy.engine import URL
from sqlalchemy.orm import Session, sessionmaker

from tribo.server.storage.db import DEFAULT_URL, make_engine
from tribo.server.storage.errors import Conflict
from tribo.server.storage.models import (
    ALL_RIGS,
    DEFAULT_RIG_NAME,
    RIG_NAME_LENGTH,
    RigModelVersion,
    Run,
)

RIG_NAME_PATTERN = re.compile(rf"[A-Za-z0-9._-]{{1,{RIG_NAME_LENGTH}}}")
RIG_NAME_RULE = f"1 to {RIG_NAME_LENGTH} characters: letters, digits and . _ -"
INT32_MAX = 2**31 - 1
"""PostgreSQL's INTEGER, the ids' type: a larger id is no row (and not an out-of-range
error from the database)."""


def check_rig_name(name: str) -> str:
    """`name` if it is a valid rig name, else ValueError naming the rule (the CLI's and the
    API's refusal)."""
    if not isinstance(name, str) or RIG_NAME_PATTERN.fullmatch(name) is None:
        raise ValueError(f"a rig name is {RIG_NAME_RULE}, got {name!r}")
    return name


def lock_key(name: str) -> int:
    """A stable signed 64-bit key for pg_advisory_xact_lock (the same in every process)."""
    return int.from_bytes(hashlib.blake2b(name.encode(), digest_size=8).digest(), "big",
                          signed=True)


class StoreCore:
    """The database as rig `rig_name`'s console sees it; `StoreCore(url)` connects lazily."""

    def __init__(self, url: str | URL = DEFAULT_URL, rig_name: str = DEFAULT_RIG_NAME) -> None:
        self.rig_name = check_rig_name(rig_name)
        self.url = url
        self.engine = make_engine(url)
        self._is_postgresql = self.engine.dialect.name == "postgresql"
        self._max_id = INT32_MAX if self._is_postgresql else 2**63 - 1
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)
        # One queue writer at a time in this process; other processes: _lock_rig.
        self._queue_lock = threading.Lock()

    def close(self) -> None:
        """Release the pooled connections (tests and shutdown)."""
        self.engine.dispose()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _session(self) -> Session:
        return self._sessions()

    def _fits(self, row_id: Any) -> bool:
        """Whether `row_id` can be an id in this database (False: an int out of the ids'
        range, so there is no such row; anything else is the database's to judge)."""
        return not isinstance(row_id, int) or -self._max_id - 1 <= row_id <= self._max_id

    def _lock_rig(self, s: Session, what: str) -> None:
        """Serialise `what` (the queue, the model activations) of this rig across every
        console on the database until the transaction ends. PostgreSQL: an advisory
        transaction lock. SQLite takes its write lock at the writing statement, which
        computes what it needs itself (see create_run)."""
        if self._is_postgresql:
            s.execute(sa.select(sa.func.pg_advisory_xact_lock(
                lock_key(f"tribo:{what}:{self.rig_name}"))))

    def _rig(self, rig_name: str | None) -> str | None:
        """The rig a listing is for: None -> this store's, ALL_RIGS -> None (every rig)."""
        if rig_name is None:
            return self.rig_name
        if rig_name == ALL_RIGS:
            return None
        return check_rig_name(rig_name)

    def _check_own_run(self, run_id: int, rig_name: str) -> None:
        if rig_name != self.rig_name:
            raise Conflict(f"run {run_id} is rig {rig_name!r}'s: only its own console "
                           f"changes it (this is rig {self.rig_name!r})")

    def _check_own_version(self, version: RigModelVersion) -> None:
        if version.rig_name != self.rig_name:
            raise Conflict(f"rig-model version {version.id} was measured on rig "
                           f"{version.rig_name!r}, not on this rig {self.rig_name!r}")

    def _has_run(self, run_id: Any) -> bool:
        """Whether run `run_id` of any rig exists."""
        if not self._fits(run_id):
            return False
        with self.engine.connect() as conn:
            return conn.scalar(sa.select(Run.id).where(Run.id == run_id)) is not None
