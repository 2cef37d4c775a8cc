"""Rig-model versions: what commissioning measured on this rig in one configuration, kept
inactive until an operator activates one (strictly after the last activation)."""

from __future__ import annotations

from datetime import timedelta
from typing import Any

import sqlalchemy as sa

from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import NotFound
from tribo.server.storage.models import RigModelVersion, Run
from tribo.server.storage.records import ModelVersionRecord
from tribo.server.storage.types import as_utc, iso, utcnow


def _model_version_dict(m: RigModelVersion) -> ModelVersionRecord:
    return {"id": m.id, "rig_key": m.rig_key, "run_id": m.run_id,
            "created_at": iso(m.created_at), "activated_at": iso(m.activated_at),
            "body": m.body, "figures": m.figures}


class ModelVersionStore(StoreCore):
    """The store's rig-model versions."""

    def create_model_version(self, rig_key: str, run_id: int | None, body: dict[str, Any],
                             figures: dict[str, Any] | None = None) -> ModelVersionRecord:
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

    def get_model_version(self, version_id: int) -> ModelVersionRecord | None:
        """One rig-model version of any rig, or None when there is no such id."""
        if not self._fits(version_id):
            return None
        with self._session() as s:
            version = s.get(RigModelVersion, version_id)
            return None if version is None else _model_version_dict(version)

    def list_model_versions(self, rig_key: str | None = None, *, limit: int | None = None,
                            offset: int = 0) -> list[ModelVersionRecord]:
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

    def activate_model_version(self, version_id: int) -> ModelVersionRecord:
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

    def active_model_version(self, rig_key: str) -> ModelVersionRecord | None:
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
