"""The audit trail: one record per state-changing action, appended and never changed.

Records are per rig (the console that answered); accounts are lab-wide, so a record of an
account change names the console it was made on.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import sessionmaker

from tribo.server.storage.models import ALL_RIGS, AuditRecord
from tribo.server.storage.records import AuditEntry
from tribo.server.storage.types import as_utc


@dataclass(frozen=True)
class AuditFilter:
    """Which records to list; every field None: all of this rig's."""

    actor: str | None = None
    action: str | None = None
    since: datetime | None = None
    until: datetime | None = None
    refused: bool | None = None
    """True: only refused actions (status 400 or more); False: only those done."""
    rig_name: str | None = None
    """None: the store's own rig; ALL_RIGS: every rig."""


def _record_dict(r: AuditRecord) -> AuditEntry:
    return {"id": r.id, "rig_name": r.rig_name, "at": as_utc(r.at).isoformat(),
            "actor": r.actor, "via": r.via, "token_id": r.token_id, "source": r.source,
            "action": r.action, "target": r.target, "status_code": r.status_code,
            "detail": r.detail}


class AuditLog:
    """The audit trail of rig `rig_name` in the database behind `engine`."""

    def __init__(self, engine: sa.Engine, rig_name: str) -> None:
        self._sessions = sessionmaker(engine, expire_on_commit=False)
        self.rig_name = rig_name

    def append(self, *, actor: str, via: str, action: str, status_code: int,
               target: str | None = None, source: str | None = None,
               token_id: int | None = None, detail: dict[str, Any] | None = None
               ) -> AuditEntry:
        with self._sessions() as s:
            record = AuditRecord(rig_name=self.rig_name, actor=actor[:200], via=via,
                                 token_id=token_id, source=None if source is None
                                 else source[:100], action=action,
                                 target=None if target is None else target[:200],
                                 status_code=status_code, detail=detail)
            s.add(record)
            s.commit()
            return _record_dict(record)

    def _where(self, f: AuditFilter) -> list[Any]:
        rig = self.rig_name if f.rig_name is None else f.rig_name
        clauses = [] if rig == ALL_RIGS else [AuditRecord.rig_name == rig]
        if f.actor is not None:
            clauses.append(AuditRecord.actor == f.actor)
        if f.action is not None:
            clauses.append(AuditRecord.action == f.action)
        if f.since is not None:
            clauses.append(AuditRecord.at >= as_utc(f.since))
        if f.until is not None:
            clauses.append(AuditRecord.at < as_utc(f.until))
        if f.refused is not None:
            clauses.append(AuditRecord.status_code >= 400 if f.refused
                           else AuditRecord.status_code < 400)
        return clauses

    def list(self, f: AuditFilter = AuditFilter(), *, limit: int = 100,
             offset: int = 0) -> list[AuditEntry]:
        """Newest first."""
        stmt = (sa.select(AuditRecord).where(*self._where(f))
                .order_by(AuditRecord.id.desc()).offset(offset).limit(limit))
        with self._sessions() as s:
            return [_record_dict(r) for r in s.scalars(stmt)]

    def count(self, f: AuditFilter = AuditFilter()) -> int:
        stmt = sa.select(sa.func.count()).select_from(AuditRecord).where(*self._where(f))
        with self._sessions() as s:
            return s.scalar(stmt) or 0
