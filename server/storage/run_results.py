"""A run's analysis (figures, Stribeck points and fit, profile) and its kept decimated
trace (`server.results.series`), each replaced whole when stored again."""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa

from tribo.server.storage.core import StoreCore
from tribo.server.storage.errors import NotFound
from tribo.server.storage.models import Result, Run, RunDocument
from tribo.server.storage.records import ResultRecord


def _result_dict(r: Result) -> ResultRecord:
    return {"run_id": r.run_id, "figures": r.figures, "stribeck_points": r.stribeck_points,
            "stribeck_fit": r.stribeck_fit, "profile": r.profile}


class RunResultStore(StoreCore):
    """The store's run results."""

    def set_results(self, run_id: int, figures: Any, stribeck_points: dict[str, Any] | None,
                    stribeck_fit: dict[str, Any] | None,
                    profile: dict[str, Any] | None = None) -> ResultRecord:
        """Store (or replace) a run's analysis. stribeck_points is
        {"sliding_speed_m_s": [...], "friction_coefficient": [...]} and, from runs that
        keep the branches, "accelerating_mu" and "decelerating_mu" (`STRIBECK_COLUMNS`)."""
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

    def get_results(self, run_id: int) -> ResultRecord | None:
        """A run's analysis, or None before set_results."""
        if not self._fits(run_id):
            return None
        with self._session() as s:
            result = s.get(Result, run_id)
            return None if result is None else _result_dict(result)
