"""What happened: a run's engine events (in the run's time) and this rig's console events
(emergency stop, reset, a replaced control process; in wall-clock time)."""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa

from tribo.controller.lifecycle import ConsoleEventKind
from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import NotFound
from tribo.server.storage.models import ConsoleEvent, Event, Run
from tribo.server.storage.records import ConsoleEventRecord, RunEventRecord
from tribo.server.storage.types import iso

EVENT_KEYS = frozenset({"t_s", "kind", "step", "message", "data"})


def _event_dict(e: Event) -> RunEventRecord:
    return {"id": e.id, "run_id": e.run_id, "t_s": e.t_s, "kind": e.kind, "step": e.step,
            "message": e.message, "data": e.data if e.data is not None else {}}


def _console_event_dict(e: ConsoleEvent) -> ConsoleEventRecord:
    return {"id": e.id, "at": iso(e.at), "kind": e.kind, "message": e.message,
            "run_id": e.run_id, "data": e.data if e.data is not None else {}}


class EventStore(StoreCore):
    """The store's run and console events."""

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

    def list_events(self, run_id: int) -> list[RunEventRecord]:
        """A run's events in time order."""
        if not self._fits(run_id):
            return []
        stmt = sa.select(Event).where(Event.run_id == run_id).order_by(Event.t_s, Event.id)
        with self._session() as s:
            return [_event_dict(e) for e in s.scalars(stmt)]

    def add_console_event(self, kind: ConsoleEventKind, message: str, run_id: int | None = None,
                          data: dict[str, Any] | None = None) -> ConsoleEventRecord:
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
                            kind: str | None = None) -> list[ConsoleEventRecord]:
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
