"""Runs and this rig's queue: a run's row and its documents (snapshots, summary, test
section), every status change checked against `controller.lifecycle`'s table with a
compare-and-set, the history's search (`server.storage.search`)."""

from __future__ import annotations

import logging
from typing import Any

import sqlalchemy as sa

from tribo.controller.lifecycle import TERMINAL_STATUSES, RunStatus, transition_allowed
from tribo.server.storage import search
from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import InvalidTransition, NotFound
from tribo.server.storage.models import Recipe, RigModelVersion, Run, RunDocument
from tribo.server.storage.records import RunRecord
from tribo.server.storage.types import iso, utcnow

log = logging.getLogger(__name__)

INTERRUPTED_REASON = "server stopped during the run"
QUEUE_CLEARED_REASON = "queue cleared at restart"
DOCUMENT_FIELDS = frozenset(c.key for c in RunDocument.__table__.columns) - {"run_id"}
TEST_FIELDS = frozenset({"test", "search_text", "filter_keys"})
"""A run's test section and the texts it is found by: set together (create_run, set_test)."""
RUN_FIELDS = (frozenset(c.key for c in Run.__table__.columns)
              - {"id", "status", "created_at", "rig_name"} | DOCUMENT_FIELDS) - TEST_FIELDS
"""The fields `update_run` and `set_status` may set (status only through set_status; a
run's rig never changes; the test section only with its search texts)."""
SEARCH_LENGTH = 200
"""The longest `q` or filter value taken: the longest name a test section holds."""


def _run_dict(r: Run) -> RunRecord:
    d = r.documents
    return {
        "id": r.id, "rig_name": r.rig_name, "status": r.status, "recipe_id": r.recipe_id,
        "recipe_snapshot": d.recipe_snapshot, "rig_snapshot": d.rig_snapshot,
        "tuning_snapshot": d.tuning_snapshot, "seed": r.seed,
        "queue_position": r.queue_position, "created_at": iso(r.created_at),
        "started_at": iso(r.started_at), "ended_at": iso(r.ended_at), "reason": r.reason,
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


def _check_search(**values: str | None) -> None:
    for name, value in values.items():
        if value is not None and (not isinstance(value, str) or len(value) > SEARCH_LENGTH):
            raise ValueError(f"{name} is a text of at most {SEARCH_LENGTH} characters")


def _split(fields: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A run's fields as (those of its row, those of its documents)."""
    docs = {k: v for k, v in fields.items() if k in DOCUMENT_FIELDS}
    return {k: v for k, v in fields.items() if k not in DOCUMENT_FIELDS}, docs


def _status(value: RunStatus | str) -> RunStatus:
    try:
        return RunStatus(value)
    except ValueError:
        raise ValueError(f"unknown run status {value!r}") from None


def _check_fields(fields: dict[str, Any]) -> None:
    unknown = sorted(set(fields) - RUN_FIELDS)
    if "status" in unknown:
        raise ValueError("a run's status changes only through set_status")
    if unknown:
        raise ValueError(f"unknown run field(s): {', '.join(unknown)}")


class RunStore(StoreCore):
    """The store's runs: queued, started, ended, found again."""

    def create_run(self, recipe_snapshot: dict[str, Any], rig_snapshot: dict[str, Any],
                   seed: int, recipe_id: int | None = None,
                   estimated_duration_s: float | None = None,
                   model_version_id: int | None = None,
                   queued_by: str | None = None,
                   test: dict[str, Any] | None = None) -> RunRecord:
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

    def get_run(self, run_id: int) -> RunRecord | None:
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
                  lubricant: str | None = None) -> list[RunRecord]:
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

    def set_test(self, run_id: int, test: dict[str, Any] | None) -> RunRecord:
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

    def next_queued_run(self) -> RunRecord | None:
        """The run at the front of this rig's queue (what its sequencer starts next)."""
        stmt = (sa.select(Run).where(Run.rig_name == self.rig_name,
                                     Run.status == RunStatus.QUEUED)
                .order_by(Run.queue_position, Run.id).limit(1))
        with self._session() as s:
            run = s.scalars(stmt).first()
            return None if run is None else _run_dict(run)

    def set_status(self, run_id: int, new: RunStatus | str, **fields: Any) -> RunRecord:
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

    def update_run(self, run_id: int, **fields: Any) -> RunRecord:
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
