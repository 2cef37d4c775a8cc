"""Disk profiles: recorded on this rig in one configuration, the newest is the one a run
with feedforward uses (another rig's disk is another disk)."""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa

from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import NotFound
from tribo.server.storage.models import Profile, Run
from tribo.server.storage.records import ProfileRecord
from tribo.server.storage.types import iso


def _profile_dict(p: Profile) -> ProfileRecord:
    return {"id": p.id, "rig_key": p.rig_key, "run_id": p.run_id,
            "created_at": iso(p.created_at), "body": p.body}


class ProfileStore(StoreCore):
    """The store's disk profiles."""

    def save_profile(self, rig_key: str, run_id: int | None,
                     body: dict[str, Any]) -> ProfileRecord:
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

    def latest_profile(self, rig_key: str) -> ProfileRecord | None:
        """The newest profile of this rig in configuration `rig_key`: the one a run with
        feedforward uses (another rig's disk is another disk, whatever its configuration)."""
        stmt = (sa.select(Profile).where(Profile.rig_name == self.rig_name,
                                         Profile.rig_key == rig_key)
                .order_by(Profile.created_at.desc(), Profile.id.desc()).limit(1))
        with self._session() as s:
            profile = s.scalars(stmt).first()
            return None if profile is None else _profile_dict(profile)
