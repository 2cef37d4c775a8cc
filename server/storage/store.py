"""The console's store: recipes, the run queue, traces, events, results and profiles.

Every method opens its own short transaction and returns plain JSON-ready dicts
(datetimes as ISO 8601 strings in UTC), so callers never hold ORM objects or sessions.

A store works for one rig (`Store(url, rig_name=...)`): several consoles, one per rig, can
share one database (PostgreSQL), each with its own queue, console events, disk profiles and
rig-model versions. Recipes are shared; any rig's run can be read by id.
"""

from __future__ import annotations

import hashlib
import logging
import re
import threading
from collections.abc import Iterator
from datetime import datetime, timedelta
from typing import Any

import numpy as np
import sqlalchemy as sa
from sqlalchemy.engine import URL
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from tribo.controller.lifecycle import TERMINAL_STATUSES, RunStatus, transition_allowed
from tribo.controller.trace import FIRST_TRACE_COLUMNS, TRACE_COLUMNS
from tribo.server.storage import search, trace
from tribo.server.storage.db import ALEMBIC_INI, DEFAULT_URL, MIGRATIONS_DIR, make_engine
from tribo.server.storage.errors import Conflict, InvalidTransition, NotFound
from tribo.server.storage.models import (
    ALL_RIGS,
    DEFAULT_RIG_NAME,
    RIG_NAME_LENGTH,
    ConsoleEvent,
    Event,
    Profile,
    Recipe,
    Result,
    RigModelVersion,
    Run,
    RunDocument,
    TraceBlock,
)
from tribo.server.storage.types import as_utc, utcnow

log = logging.getLogger(__name__)

INTERRUPTED_REASON = "server stopped during the run"
RIG_NAME_PATTERN = re.compile(rf"[A-Za-z0-9._-]{{1,{RIG_NAME_LENGTH}}}")
RIG_NAME_RULE = f"1 to {RIG_NAME_LENGTH} characters: letters, digits and . _ -"
INT32_MAX = 2**31 - 1
"""PostgreSQL's INTEGER, the ids' type: a larger id is no row (and not an out-of-range
error from the database)."""
MIGRATION_LOCK = "tribo:migrations"
QUEUE_CLEARED_REASON = "queue cleared at restart"
TRACE_PAGE_BLOCKS = 16
"""Blocks fetched per query while iterating a trace: ~0.5 MB at 16 columns, so memory is
flat however long the run, and no connection is held between two yields."""

DOCUMENT_FIELDS = frozenset(c.key for c in RunDocument.__table__.columns) - {"run_id"}
TEST_FIELDS = frozenset({"test", "search_text", "filter_keys"})
"""A run's test section and the texts it is found by: set together (create_run, set_test)."""
RUN_FIELDS = (frozenset(c.key for c in Run.__table__.columns)
              - {"id", "status", "created_at", "rig_name"} | DOCUMENT_FIELDS) - TEST_FIELDS
"""The fields `update_run` and `set_status` may set (status only through set_status; a
run's rig never changes; the test section only with its search texts)."""
SEARCH_LENGTH = 200
"""The longest `q` or filter value taken: the longest name a test section holds."""
EVENT_KEYS = frozenset({"t_s", "kind", "step", "message", "data"})


def _iso(value: datetime | None) -> str | None:
    return None if value is None else as_utc(value).isoformat()


def _recipe_dict(r: Recipe) -> dict[str, Any]:
    return {"id": r.id, "name": r.name, "body": r.body,
            "created_at": _iso(r.created_at), "updated_at": _iso(r.updated_at)}


def check_rig_name(name: str) -> str:
    """`name` if it is a valid rig name, else ValueError naming the rule (the CLI's and the
    API's refusal)."""
    if not isinstance(name, str) or RIG_NAME_PATTERN.fullmatch(name) is None:
        raise ValueError(f"a rig name is {RIG_NAME_RULE}, got {name!r}")
    return name


def _lock_key(name: str) -> int:
    """A stable signed 64-bit key for pg_advisory_xact_lock (the same in every process)."""
    return int.from_bytes(hashlib.blake2b(name.encode(), digest_size=8).digest(), "big",
                          signed=True)


def _run_dict(r: Run) -> dict[str, Any]:
    d = r.documents
    return {
        "id": r.id, "rig_name": r.rig_name, "status": r.status, "recipe_id": r.recipe_id,
        "recipe_snapshot": d.recipe_snapshot, "rig_snapshot": d.rig_snapshot,
        "tuning_snapshot": d.tuning_snapshot, "seed": r.seed,
        "queue_position": r.queue_position, "created_at": _iso(r.created_at),
        "started_at": _iso(r.started_at), "ended_at": _iso(r.ended_at), "reason": r.reason,
        "current_step": r.current_step, "summary": d.summary,
        "estimated_duration_s": r.estimated_duration_s, "samples_lost": r.samples_lost,
        "model_version_id": r.model_version_id, "queued_by": r.queued_by,
        "stopped_by": r.stopped_by, "test": d.test,
    }


def _search_columns(recipe_snapshot: Any, test: dict[str, Any] | None) -> dict[str, Any]:
    """The test section and the texts the history finds the run by (server.storage.search)."""
    name = recipe_snapshot.get("name") if isinstance(recipe_snapshot, dict) else None
    return {"test": test, "search_text": search.search_text(name, test),
            "filter_keys": search.filter_keys(test) or None}


def _full_width(rows: np.ndarray) -> np.ndarray:
    """Trace rows of a run stored before columns were appended to the trace (at least
    FIRST_TRACE_COLUMNS, fewer than TRACE_COLUMNS), widened to every column with nan for
    those it did not record; any other width as stored."""
    n_rows, n_cols = rows.shape
    if not FIRST_TRACE_COLUMNS <= n_cols < len(TRACE_COLUMNS):
        return rows
    out = np.full((n_rows, len(TRACE_COLUMNS)), np.nan)
    out[:, :n_cols] = rows
    return out


def _check_search(**values: str | None) -> None:
    for name, value in values.items():
        if value is not None and (not isinstance(value, str) or len(value) > SEARCH_LENGTH):
            raise ValueError(f"{name} is a text of at most {SEARCH_LENGTH} characters")


def _split(fields: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A run's fields as (those of its row, those of its documents)."""
    docs = {k: v for k, v in fields.items() if k in DOCUMENT_FIELDS}
    return {k: v for k, v in fields.items() if k not in DOCUMENT_FIELDS}, docs


def _event_dict(e: Event) -> dict[str, Any]:
    return {"id": e.id, "run_id": e.run_id, "t_s": e.t_s, "kind": e.kind, "step": e.step,
            "message": e.message, "data": e.data if e.data is not None else {}}


def _result_dict(r: Result) -> dict[str, Any]:
    return {"run_id": r.run_id, "figures": r.figures, "stribeck_points": r.stribeck_points,
            "stribeck_fit": r.stribeck_fit, "profile": r.profile}


def _console_event_dict(e: ConsoleEvent) -> dict[str, Any]:
    return {"id": e.id, "at": _iso(e.at), "kind": e.kind, "message": e.message,
            "run_id": e.run_id, "data": e.data if e.data is not None else {}}


def _status(value: RunStatus | str) -> RunStatus:
    try:
        return RunStatus(value)
    except ValueError:
        raise ValueError(f"unknown run status {value!r}") from None


def _profile_dict(p: Profile) -> dict[str, Any]:
    return {"id": p.id, "rig_key": p.rig_key, "run_id": p.run_id,
            "created_at": _iso(p.created_at), "body": p.body}


def _model_version_dict(m: RigModelVersion) -> dict[str, Any]:
    return {"id": m.id, "rig_key": m.rig_key, "run_id": m.run_id,
            "created_at": _iso(m.created_at), "activated_at": _iso(m.activated_at),
            "body": m.body, "figures": m.figures}


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ValueError("a recipe name is a non-empty string")
    return name


def _check_fields(fields: dict[str, Any]) -> None:
    unknown = sorted(set(fields) - RUN_FIELDS)
    if "status" in unknown:
        raise ValueError("a run's status changes only through set_status")
    if unknown:
        raise ValueError(f"unknown run field(s): {', '.join(unknown)}")


def _commit_recipe(s: Session, recipe: Recipe, name: str | None) -> dict[str, Any]:
    """Commit a new or changed recipe; a name already taken raises Conflict, nothing kept."""
    try:
        s.commit()
    except IntegrityError:
        s.rollback()
        raise Conflict(f"a recipe named {name!r} already exists") from None
    s.refresh(recipe)  # what was stored, not the caller's objects
    return _recipe_dict(recipe)


class Store:
    """The console's database, as rig `rig_name`'s console sees it. `Store(url)` connects
    lazily; call `upgrade()` once at start-up so the schema is the one these methods
    expect."""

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

    def __enter__(self) -> Store:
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
                _lock_key(f"tribo:{what}:{self.rig_name}"))))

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

    def checkpoint(self) -> None:
        """Move SQLite's write-ahead log into the database (PASSIVE: never waits for a
        reader or writer); called by the supervisor, off the requests' path. Other
        databases: nothing to do."""
        if self.engine.dialect.name == "sqlite":
            with self.engine.connect() as conn:
                conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")

    # --- schema -------------------------------------------------------------------------
    def upgrade(self, revision: str = "head") -> None:
        """Run `alembic upgrade <revision>` on this store's database, from any CWD.

        alembic.ini and migrations/ are found from this package's location; the store's own
        connection is handed to env.py, so even an in-memory database is migrated in place,
        and the application's logging configuration is left alone. On PostgreSQL the
        migration holds an advisory lock, so consoles started at once do not race it.
        """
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
                    _lock_key(MIGRATION_LOCK))))
            cfg.attributes["connection"] = connection
            command.upgrade(cfg, revision)

    # --- recipes ------------------------------------------------------------------------
    def create_recipe(self, name: str, body: dict[str, Any]) -> dict[str, Any]:
        """Save a new recipe; a name already taken raises Conflict and changes nothing."""
        _check_name(name)
        with self._session() as s:
            recipe = Recipe(name=name, body=body)
            s.add(recipe)
            return _commit_recipe(s, recipe, name)

    def get_recipe(self, recipe_id: int) -> dict[str, Any] | None:
        """One recipe, or None when there is no such id."""
        if not self._fits(recipe_id):
            return None
        with self._session() as s:
            recipe = s.get(Recipe, recipe_id)
            return None if recipe is None else _recipe_dict(recipe)

    def list_recipes(self) -> list[dict[str, Any]]:
        """Every recipe, by name (what the recipe picker shows)."""
        with self._session() as s:
            return [_recipe_dict(r) for r in s.scalars(sa.select(Recipe).order_by(Recipe.name))]

    def update_recipe(self, recipe_id: int, name: str | None = None,
                      body: dict[str, Any] | None = None) -> dict[str, Any]:
        """Rename and/or replace a recipe's body. Runs already made keep their snapshots."""
        if name is not None:
            _check_name(name)
        if not self._fits(recipe_id):
            raise NotFound(f"no recipe {recipe_id}")
        with self._session() as s:
            recipe = s.get(Recipe, recipe_id)
            if recipe is None:
                raise NotFound(f"no recipe {recipe_id}")
            if name is not None:
                recipe.name = name
            if body is not None:
                recipe.body = body
            recipe.updated_at = utcnow()
            return _commit_recipe(s, recipe, name)

    def delete_recipe(self, recipe_id: int) -> None:
        """Delete a recipe; its runs stay, with recipe_id set to NULL (they own snapshots)."""
        if not self._fits(recipe_id):
            raise NotFound(f"no recipe {recipe_id}")
        with self._session() as s, s.begin():
            # Explicit as well as ON DELETE SET NULL: correct even where FKs are not enforced.
            s.execute(sa.update(Run).where(Run.recipe_id == recipe_id).values(recipe_id=None))
            deleted = s.execute(sa.delete(Recipe).where(Recipe.id == recipe_id)).rowcount
            if not deleted:
                raise NotFound(f"no recipe {recipe_id}")

    # --- runs ---------------------------------------------------------------------------
    def create_run(self, recipe_snapshot: dict[str, Any], rig_snapshot: dict[str, Any],
                   seed: int, recipe_id: int | None = None,
                   estimated_duration_s: float | None = None,
                   model_version_id: int | None = None,
                   queued_by: str | None = None,
                   test: dict[str, Any] | None = None) -> dict[str, Any]:
        """Queue a run at the back of this rig's queue; it carries its own recipe and rig
        copies, its estimated duration (computed once, when it was validated), the
        rig-model version of this rig that will tune it (None: the nominal model), who
        queued it and its test section (validated by the caller: `TestMetadata.stored()`;
        None: none given), with the texts the history finds it by."""
        if recipe_id is not None and not self._fits(recipe_id):
            raise NotFound(f"no recipe {recipe_id}")
        if model_version_id is not None and not self._fits(model_version_id):
            raise NotFound(f"no rig-model version {model_version_id}")
        with self._queue_lock, self._session() as s, s.begin():
            if recipe_id is not None and s.get(Recipe, recipe_id) is None:
                raise NotFound(f"no recipe {recipe_id}")
            if model_version_id is not None:
                version = s.get(RigModelVersion, model_version_id)
                if version is None:
                    raise NotFound(f"no rig-model version {model_version_id}")
                self._check_own_version(version)
            self._lock_rig(s, "queue")
            # The position is computed by the INSERT itself: one statement, so SQLite's
            # write lock covers it, and on PostgreSQL the advisory lock above does.
            last = (sa.select(sa.func.coalesce(sa.func.max(Run.queue_position), 0) + 1)
                    .where(Run.rig_name == self.rig_name, Run.status == RunStatus.QUEUED)
                    .scalar_subquery())
            run = Run(rig_name=self.rig_name, status=RunStatus.QUEUED, recipe_id=recipe_id,
                      seed=int(seed), queue_position=last,
                      estimated_duration_s=estimated_duration_s,
                      model_version_id=model_version_id, queued_by=queued_by,
                      documents=RunDocument(recipe_snapshot=recipe_snapshot,
                                            rig_snapshot=rig_snapshot,
                                            **_search_columns(recipe_snapshot, test)))
            s.add(run)
            s.flush()
            s.refresh(run)
            return _run_dict(run)

    def get_run(self, run_id: int) -> dict[str, Any] | None:
        """One run of any rig (browsing across rigs), or None when there is no such id."""
        if not self._fits(run_id):
            return None
        with self._session() as s:
            run = s.get(Run, run_id)
            return None if run is None else _run_dict(run)

    def _runs_where(self, status: RunStatus | str | None, rig_name: str | None,
                    q: str | None = None, material: str | None = None,
                    tag: str | None = None, lubricant: str | None = None) -> list[Any]:
        where = []
        if status is not None:
            where.append(Run.status == _status(status))
        rig = self._rig(rig_name)
        if rig is not None:
            where.append(Run.rig_name == rig)
        _check_search(q=q, material=material, tag=tag, lubricant=lubricant)
        found = [RunDocument.search_text.contains(word, autoescape=True)
                 for word in (search.query_words(q) if q else [])]
        found += [RunDocument.filter_keys.contains(search.filter_key(kind, value),
                                                   autoescape=True)
                  for kind, value in (("material", material), ("tag", tag),
                                      ("lubricant", lubricant)) if value is not None]
        if found:
            where.append(Run.documents.has(sa.and_(*found)))
        return where

    def list_runs(self, status: RunStatus | str | None = None, *, limit: int | None = None,
                  offset: int = 0, newest_first: bool = False, rig_name: str | None = None,
                  q: str | None = None, material: str | None = None, tag: str | None = None,
                  lubricant: str | None = None) -> list[dict[str, Any]]:
        """This rig's runs by id (oldest first, or newest first); `status` keeps only those
        in that state; `limit` and `offset` page through them. `rig_name`: another rig's
        runs, or ALL_RIGS for every rig's. The history's search (`server.storage.search`,
        ignoring case): `q` keeps the runs whose recipe name or test texts contain each of
        its words; `material` those whose specimen or counterface is of that material,
        `tag` those with that tag, `lubricant` those with that lubricant (whole values)."""
        order = Run.id.desc() if newest_first else Run.id
        where = self._runs_where(status, rig_name, q, material, tag, lubricant)
        stmt = sa.select(Run).where(*where).order_by(order).offset(offset).limit(limit)
        with self._session() as s:
            return [_run_dict(r) for r in s.scalars(stmt)]

    def count_runs(self, status: RunStatus | str | None = None, *,
                   rig_name: str | None = None, q: str | None = None,
                   material: str | None = None, tag: str | None = None,
                   lubricant: str | None = None) -> int:
        """How many runs this rig (or `rig_name`, or ALL_RIGS) has (in `status`, matching
        the search as list_runs)."""
        stmt = (sa.select(sa.func.count()).select_from(Run)
                .where(*self._runs_where(status, rig_name, q, material, tag, lubricant)))
        with self._session() as s:
            return int(s.scalar(stmt))

    def set_test(self, run_id: int, test: dict[str, Any] | None) -> dict[str, Any]:
        """Replace the test section of one of this rig's runs (validated by the caller),
        and the texts the history finds it by; another rig's raises Conflict."""
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            run = s.get(Run, run_id)
            if run is None:
                raise NotFound(f"no run {run_id}")
            self._check_own_run(run_id, run.rig_name)
            for key, value in _search_columns(run.documents.recipe_snapshot, test).items():
                setattr(run.documents, key, value)
            s.flush()
            s.refresh(run.documents)  # what was stored, not what was passed
            return _run_dict(run)

    def run_ids(self, status: RunStatus | str, *, rig_name: str | None = None) -> list[int]:
        """The ids of this rig's (or `rig_name`'s, or ALL_RIGS') runs in `status`, oldest
        first."""
        stmt = sa.select(Run.id).where(*self._runs_where(status, rig_name)).order_by(Run.id)
        with self._session() as s:
            return list(s.scalars(stmt))

    def clear_queue(self, reason: str, keep: int | None = None,
                    stopped_by: str | None = None) -> list[int]:
        """Every run queued on this rig but `keep` becomes aborted with `reason` (and who
        stopped it), in one statement (an emergency stop with thousands queued must answer
        at once). Their ids."""
        now = utcnow()
        with self._queue_lock, self._session() as s, s.begin():
            self._lock_rig(s, "queue")
            where = [Run.rig_name == self.rig_name, Run.status == RunStatus.QUEUED]
            if keep is not None:
                where.append(Run.id != keep)
            ids = list(s.scalars(sa.select(Run.id).where(*where).order_by(Run.id)))
            if ids:
                s.execute(sa.update(Run).where(*where).values(
                    status=RunStatus.ABORTED, reason=reason, ended_at=now,
                    queue_position=None, stopped_by=stopped_by))
            return ids

    def next_queued_run(self) -> dict[str, Any] | None:
        """The run at the front of this rig's queue (what its sequencer starts next)."""
        stmt = (sa.select(Run).where(Run.rig_name == self.rig_name,
                                     Run.status == RunStatus.QUEUED)
                .order_by(Run.queue_position, Run.id).limit(1))
        with self._session() as s:
            run = s.scalars(stmt).first()
            return None if run is None else _run_dict(run)

    def set_status(self, run_id: int, new: RunStatus | str, **fields: Any) -> dict[str, Any]:
        """Move a run to `new` if RUN_TRANSITIONS allows it, else raise InvalidTransition.

        Going to running stamps started_at, to a terminal state ended_at (unless given in
        `fields`); leaving the queue clears queue_position. The update is a compare-and-set
        on the old status, so two writers cannot both move the same run. Only this rig's
        runs: another rig's raises Conflict (its console owns it).
        """
        new = _status(new)
        _check_fields(fields)
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            found = s.execute(sa.select(Run.status, Run.rig_name).where(Run.id == run_id)).first()
            if found is None:
                raise NotFound(f"no run {run_id}")
            current = found.status
            self._check_own_run(run_id, found.rig_name)
            if not transition_allowed(current, new):
                raise InvalidTransition(run_id, current, new)
            row, docs = _split(fields)
            values: dict[str, Any] = {"status": new}
            if current == RunStatus.QUEUED:
                values["queue_position"] = None
            if new is RunStatus.RUNNING:
                values["started_at"] = utcnow()
            if new in TERMINAL_STATUSES:
                values["ended_at"] = utcnow()
            values.update(row)
            changed = s.execute(
                sa.update(Run).where(Run.id == run_id, Run.status == current).values(values)
            ).rowcount
            if not changed:  # someone else moved it between the read and the write
                now = s.scalar(sa.select(Run.status).where(Run.id == run_id))
                raise InvalidTransition(run_id, now or current, new)
            if docs:
                s.execute(sa.update(RunDocument).where(RunDocument.run_id == run_id)
                          .values(docs))
            return _run_dict(s.get(Run, run_id, populate_existing=True))

    def update_run(self, run_id: int, **fields: Any) -> dict[str, Any]:
        """Set other columns of one of this rig's runs (current_step, tuning_snapshot,
        summary, reason, ...); another rig's raises Conflict."""
        _check_fields(fields)
        row, docs = _split(fields)
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            own = (Run.id == run_id, Run.rig_name == self.rig_name)
            if row:
                changed = s.execute(sa.update(Run).where(*own).values(row)).rowcount
            else:
                changed = s.scalar(sa.select(sa.func.count()).where(*own))
            if not changed:
                rig_name = s.scalar(sa.select(Run.rig_name).where(Run.id == run_id))
                if rig_name is None:
                    raise NotFound(f"no run {run_id}")
                self._check_own_run(run_id, rig_name)
            if docs:
                s.execute(sa.update(RunDocument).where(RunDocument.run_id == run_id)
                          .values(docs))
            return _run_dict(s.get(Run, run_id, populate_existing=True))

    def mark_unfinished_interrupted(self) -> list[int]:
        """At start-up: this rig's runs left `running` become `interrupted` (ended_at now,
        reason "server stopped during the run"), and its queue is cleared: queued runs
        become `aborted` with reason "queue cleared at restart", so nothing starts by
        surprise on a rig nobody is watching. Other rigs' runs are their consoles' (and may
        be running now). Returns the ids of the interrupted runs."""
        interrupted: list[int] = []
        for run_id in self.run_ids(RunStatus.RUNNING):
            try:
                self.set_status(run_id, RunStatus.INTERRUPTED, reason=INTERRUPTED_REASON,
                                current_step=None)
            except InvalidTransition:  # it ended meanwhile: nothing to mark
                continue
            interrupted.append(run_id)
            log.warning("run %d: %s", run_id, INTERRUPTED_REASON)
        cleared = self.clear_queue(QUEUE_CLEARED_REASON)
        if cleared:
            log.info("runs %s: %s", cleared, QUEUE_CLEARED_REASON)
        return interrupted

    # --- trace --------------------------------------------------------------------------
    def append_trace_blocks(self, run_id: int, blocks: list[tuple[int, np.ndarray]]) -> None:
        """Store blocks `(block_index, rows)` of a run's trace in one transaction (the
        recorder's batch: one commit however many blocks a fast run produced meanwhile).

        `rows` is (n_rows, n_cols) with t_s in column 0, kept exactly (float64); the other
        columns are kept as float32. Every block of a run has the same number of columns;
        a block index already stored raises Conflict, and then nothing of the batch is.
        """
        rows = []
        for block_index, columns in blocks:
            arr = trace.as_block(columns)
            n_rows, n_cols = arr.shape
            rows.append({"run_id": run_id, "block_index": int(block_index),
                         "t0_s": float(arr[0, 0]), "t1_s": float(arr[-1, 0]),
                         "n_rows": n_rows, "n_cols": n_cols, "data": trace.pack(arr)})
        if not rows:
            return
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        widths = {r["n_cols"] for r in rows}
        tb = TraceBlock.__table__
        try:
            with self.engine.begin() as conn:
                stored = conn.scalar(
                    sa.select(tb.c.n_cols).where(tb.c.run_id == run_id).limit(1))
                if stored is not None:
                    widths.add(stored)
                if len(widths) > 1:
                    raise ValueError(f"run {run_id}: trace blocks of {sorted(widths)} columns")
                conn.execute(tb.insert(), rows)
        except IntegrityError:
            if self.get_run(run_id) is None:
                raise NotFound(f"no run {run_id}") from None
            indexes = ", ".join(str(r["block_index"]) for r in rows)
            raise Conflict(f"run {run_id} already has one of trace blocks {indexes}") from None

    def trace_row_count(self, run_id: int) -> int:
        """How many trace rows a run has stored."""
        if not self._fits(run_id):
            return 0
        blocks = TraceBlock.__table__
        with self.engine.connect() as conn:
            return int(conn.scalar(
                sa.select(sa.func.coalesce(sa.func.sum(blocks.c.n_rows), 0))
                .where(blocks.c.run_id == run_id)))

    def iter_trace_rows(self, run_id: int, start_s: float | None = None,
                        end_s: float | None = None, every: int = 1) -> Iterator[np.ndarray]:
        """Yield a run's trace rows as float64 arrays (n, n_cols), one per stored block: a
        run stored before columns were appended to the trace gets every column, nan for
        those it did not record.

        Rows with start_s <= t_s < end_s (either bound optional; half-open so adjacent
        windows never share a row); `every` keeps every n-th of those rows, counting from
        the first one kept, across block boundaries. Blocks are read a page at a time, so
        memory stays flat for a run of any length. Raises NotFound (at the call) for an
        unknown run.
        """
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        if self.get_run(run_id) is None:
            raise NotFound(f"no run {run_id}")
        return self._trace_rows(run_id, start_s, end_s, int(every))

    def _trace_rows(self, run_id: int, start_s: float | None, end_s: float | None,
                    every: int) -> Iterator[np.ndarray]:
        b = TraceBlock.__table__.c
        base = sa.select(b.block_index, b.n_rows, b.n_cols, b.data).where(b.run_id == run_id)
        if start_s is not None:
            base = base.where(b.t1_s >= start_s)
        if end_s is not None:
            base = base.where(b.t0_s < end_s)
        base = base.order_by(b.block_index).limit(TRACE_PAGE_BLOCKS)
        last_index: int | None = None
        kept = 0  # rows in the window so far, for `every` across blocks
        while True:
            stmt = base if last_index is None else base.where(b.block_index > last_index)
            with self.engine.connect() as conn:
                page = conn.execute(stmt).all()
            if not page:
                return
            for block_index, n_rows, n_cols, data in page:
                last_index = block_index
                if start_s is None and end_s is None:
                    rows = np.arange(n_rows)
                else:
                    t = trace.unpack_times(data, n_rows, n_cols)
                    mask = np.ones(n_rows, dtype=bool)
                    if start_s is not None:
                        mask &= t >= start_s
                    if end_s is not None:
                        mask &= t < end_s
                    rows = np.flatnonzero(mask)
                n_in = rows.shape[0]
                if every > 1:
                    rows = rows[(-kept) % every::every]
                kept += n_in
                if rows.shape[0]:
                    yield _full_width(trace.unpack_rows(data, n_rows, n_cols, rows))
            del page

    # --- events -------------------------------------------------------------------------
    def add_events(self, run_id: int, events: list[dict[str, Any]]) -> int:
        """Store engine events ({t_s, kind, step, message, data}); returns how many."""
        rows = []
        for i, ev in enumerate(events):
            unknown = set(ev) - EVENT_KEYS
            if unknown:
                raise ValueError(f"event {i}: unknown key(s) {', '.join(sorted(unknown))}")
            if "t_s" not in ev or "kind" not in ev:
                raise ValueError(f"event {i}: t_s and kind are required")
            rows.append(Event(run_id=run_id, t_s=float(ev["t_s"]), kind=str(ev["kind"]),
                              step=None if ev.get("step") is None else int(ev["step"]),
                              message=str(ev.get("message", "")),
                              data=ev.get("data") or None))
        if not rows:
            return 0
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            if s.get(Run, run_id) is None:
                raise NotFound(f"no run {run_id}")
            s.add_all(rows)
        return len(rows)

    def list_events(self, run_id: int) -> list[dict[str, Any]]:
        """A run's events in time order."""
        if not self._fits(run_id):
            return []
        stmt = sa.select(Event).where(Event.run_id == run_id).order_by(Event.t_s, Event.id)
        with self._session() as s:
            return [_event_dict(e) for e in s.scalars(stmt)]

    # --- results ------------------------------------------------------------------------
    def set_results(self, run_id: int, figures: Any, stribeck_points: dict[str, Any] | None,
                    stribeck_fit: dict[str, Any] | None,
                    profile: dict[str, Any] | None = None) -> dict[str, Any]:
        """Store (or replace) a run's analysis. stribeck_points is
        {"sliding_speed_m_s": [...], "friction_coefficient": [...]}."""
        if stribeck_points is not None:
            missing = {"sliding_speed_m_s", "friction_coefficient"} - set(stribeck_points)
            if missing:
                raise ValueError(f"stribeck_points lacks {', '.join(sorted(missing))}")
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            if s.get(Run, run_id) is None:
                raise NotFound(f"no run {run_id}")
            result = s.get(Result, run_id)
            if result is None:
                result = Result(run_id=run_id)
                s.add(result)
            result.figures = figures
            result.stribeck_points = stribeck_points
            result.stribeck_fit = stribeck_fit
            result.profile = profile
            s.flush()
            s.refresh(result)  # what was stored (NaN -> null), not what was passed
            return _result_dict(result)

    def set_series(self, run_id: int, series: dict[str, Any]) -> None:
        """Keep a run's decimated trace (`server.results.series.comparison_series`): made
        from the stored trace, of any rig's run (a cross-rig comparison keeps it too)."""
        if not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            doc = s.get(RunDocument, run_id)
            if doc is None:
                raise NotFound(f"no run {run_id}")
            doc.series = series

    def get_series(self, run_id: int) -> dict[str, Any] | None:
        """A run's kept decimated trace, None if none is kept (or the run is unknown)."""
        if not self._fits(run_id):
            return None
        with self._session() as s:
            series = s.scalar(sa.select(RunDocument.series)
                              .where(RunDocument.run_id == run_id))
            return series if isinstance(series, dict) else None

    def get_results(self, run_id: int) -> dict[str, Any] | None:
        """A run's analysis, or None before set_results."""
        if not self._fits(run_id):
            return None
        with self._session() as s:
            result = s.get(Result, run_id)
            return None if result is None else _result_dict(result)

    # --- console events -----------------------------------------------------------------
    def add_console_event(self, kind: str, message: str, run_id: int | None = None,
                          data: dict[str, Any] | None = None) -> dict[str, Any]:
        """Record something that happened to this rig's console (emergency stop, reset, a
        replaced control process)."""
        if run_id is not None and not self._fits(run_id):
            run_id = None
        with self._session() as s, s.begin():
            if run_id is not None and s.get(Run, run_id) is None:
                run_id = None  # the run went away: the event stays
            event = ConsoleEvent(rig_name=self.rig_name, kind=kind, message=message,
                                 run_id=run_id, data=data or None)
            s.add(event)
            s.flush()
            s.refresh(event)
            return _console_event_dict(event)

    def list_console_events(self, *, limit: int | None = None, offset: int = 0,
                            kind: str | None = None) -> list[dict[str, Any]]:
        """This rig's console events, newest first."""
        stmt = (sa.select(ConsoleEvent).where(ConsoleEvent.rig_name == self.rig_name)
                .order_by(ConsoleEvent.id.desc()))
        if kind is not None:
            stmt = stmt.where(ConsoleEvent.kind == kind)
        with self._session() as s:
            return [_console_event_dict(e) for e in s.scalars(stmt.offset(offset).limit(limit))]

    def count_console_events(self, kind: str | None = None) -> int:
        """How many console events this rig has (of `kind`)."""
        stmt = (sa.select(sa.func.count()).select_from(ConsoleEvent)
                .where(ConsoleEvent.rig_name == self.rig_name))
        if kind is not None:
            stmt = stmt.where(ConsoleEvent.kind == kind)
        with self._session() as s:
            return int(s.scalar(stmt))

    # --- profiles -----------------------------------------------------------------------
    def save_profile(self, rig_key: str, run_id: int | None,
                     body: dict[str, Any]) -> dict[str, Any]:
        """Keep a disk profile recorded on this rig, configured as `rig_key` (by run
        `run_id`)."""
        if run_id is not None and not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            if run_id is not None and s.get(Run, run_id) is None:
                raise NotFound(f"no run {run_id}")
            profile = Profile(rig_name=self.rig_name, rig_key=rig_key, run_id=run_id,
                              body=body)
            s.add(profile)
            s.flush()
            s.refresh(profile)
            return _profile_dict(profile)

    def latest_profile(self, rig_key: str) -> dict[str, Any] | None:
        """The newest profile of this rig in configuration `rig_key`: the one a run with
        feedforward uses (another rig's disk is another disk, whatever its configuration)."""
        stmt = (sa.select(Profile).where(Profile.rig_name == self.rig_name,
                                         Profile.rig_key == rig_key)
                .order_by(Profile.created_at.desc(), Profile.id.desc()).limit(1))
        with self._session() as s:
            profile = s.scalars(stmt).first()
            return None if profile is None else _profile_dict(profile)

    # --- rig-model versions -------------------------------------------------------------
    def create_model_version(self, rig_key: str, run_id: int | None, body: dict[str, Any],
                             figures: dict[str, Any] | None = None) -> dict[str, Any]:
        """Keep what commissioning run `run_id` measured on this rig, configured as
        `rig_key` (not active)."""
        if run_id is not None and not self._fits(run_id):
            raise NotFound(f"no run {run_id}")
        with self._session() as s, s.begin():
            if run_id is not None and s.get(Run, run_id) is None:
                raise NotFound(f"no run {run_id}")
            version = RigModelVersion(rig_name=self.rig_name, rig_key=rig_key, run_id=run_id,
                                      body=body, figures=figures)
            s.add(version)
            s.flush()
            s.refresh(version)
            return _model_version_dict(version)

    def get_model_version(self, version_id: int) -> dict[str, Any] | None:
        """One rig-model version of any rig, or None when there is no such id."""
        if not self._fits(version_id):
            return None
        with self._session() as s:
            version = s.get(RigModelVersion, version_id)
            return None if version is None else _model_version_dict(version)

    def list_model_versions(self, rig_key: str | None = None, *, limit: int | None = None,
                            offset: int = 0) -> list[dict[str, Any]]:
        """This rig's model versions, newest first (of configuration `rig_key` only, if
        given)."""
        stmt = (sa.select(RigModelVersion).where(RigModelVersion.rig_name == self.rig_name)
                .order_by(RigModelVersion.id.desc()))
        if rig_key is not None:
            stmt = stmt.where(RigModelVersion.rig_key == rig_key)
        with self._session() as s:
            return [_model_version_dict(m) for m in s.scalars(stmt.offset(offset).limit(limit))]

    def count_model_versions(self, rig_key: str | None = None) -> int:
        """How many model versions this rig has (of configuration `rig_key`)."""
        stmt = (sa.select(sa.func.count()).select_from(RigModelVersion)
                .where(RigModelVersion.rig_name == self.rig_name))
        if rig_key is not None:
            stmt = stmt.where(RigModelVersion.rig_key == rig_key)
        with self._session() as s:
            return int(s.scalar(stmt))

    def activate_model_version(self, version_id: int) -> dict[str, Any]:
        """Make a version of this rig its active one: activated now, and strictly after the
        rig's last activation (the clock's resolution cannot make two activations tie). A
        version of another rig raises Conflict."""
        if not self._fits(version_id):
            raise NotFound(f"no rig-model version {version_id}")
        with self._queue_lock, self._session() as s, s.begin():
            version = s.get(RigModelVersion, version_id)
            if version is None:
                raise NotFound(f"no rig-model version {version_id}")
            self._check_own_version(version)
            self._lock_rig(s, "model")
            last = s.scalar(sa.select(sa.func.max(RigModelVersion.activated_at))
                            .where(RigModelVersion.rig_name == self.rig_name,
                                   RigModelVersion.rig_key == version.rig_key))
            now = utcnow()
            if last is not None and as_utc(last) >= now:
                now = as_utc(last) + timedelta(microseconds=1)
            version.activated_at = now
            s.flush()
            s.refresh(version)
            return _model_version_dict(version)

    def active_model_version(self, rig_key: str) -> dict[str, Any] | None:
        """This rig's version in configuration `rig_key` activated last; None: the rig runs
        on nominal."""
        stmt = (sa.select(RigModelVersion)
                .where(RigModelVersion.rig_name == self.rig_name,
                       RigModelVersion.rig_key == rig_key,
                       RigModelVersion.activated_at.is_not(None))
                .order_by(RigModelVersion.activated_at.desc(), RigModelVersion.id.desc())
                .limit(1))
        with self._session() as s:
            version = s.scalars(stmt).first()
            return None if version is None else _model_version_dict(version)
