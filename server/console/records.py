"""The stored records the API reads: the runs (a page of the history and its search, one
run, the queue's ids), a run's results, trace, events and comparison series (made, and
kept once the run has ended, when first asked for), the rig-model versions, the console's
own events. Nothing here changes what the console recorded.

The routes read through here, never through the store behind the console: what the
console records is its parts' business (`runs`, `queue`, `latch`, ...), and what the API
shows of it is this list.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from tribo.controller.lifecycle import RunStatus
from tribo.server.results.series import kept_series
from tribo.server.storage import Store


class Records:
    """The read side of the console's store."""

    def __init__(self, store: Store) -> None:
        self._store = store

    @property
    def rig_name(self) -> str:
        """The rig whose records these are (a database may hold several rigs')."""
        return self._store.rig_name

    # --- runs ----------------------------------------------------------------------------
    def run(self, run_id: int) -> dict[str, Any] | None:
        return self._store.get_run(run_id)

    def runs(self, status: RunStatus | None = None, *, limit: int | None = None,
             offset: int = 0, rig_name: str | None = None, q: str | None = None,
             material: str | None = None, tag: str | None = None,
             lubricant: str | None = None) -> list[dict[str, Any]]:
        """A page of the runs, newest first, filtered and searched (`Store.list_runs`)."""
        return self._store.list_runs(status, limit=limit, offset=offset, newest_first=True,
                                     rig_name=rig_name, q=q, material=material, tag=tag,
                                     lubricant=lubricant)

    def count_runs(self, status: RunStatus | None = None, *, rig_name: str | None = None,
                   q: str | None = None, material: str | None = None,
                   tag: str | None = None, lubricant: str | None = None) -> int:
        """How many runs `runs` pages through."""
        return self._store.count_runs(status, rig_name=rig_name, q=q, material=material,
                                      tag=tag, lubricant=lubricant)

    def queued_ids(self) -> list[int]:
        """The queue, in the order its runs are offered."""
        return self._store.run_ids(RunStatus.QUEUED)

    # --- a run's data ---------------------------------------------------------------------
    def results(self, run_id: int) -> dict[str, Any] | None:
        return self._store.get_results(run_id)

    def trace_rows(self, run_id: int, start_s: float | None = None,
                   end_s: float | None = None, every: int = 1) -> Iterator[np.ndarray]:
        """The run's trace, a stored block at a time (`Store.iter_trace_rows`)."""
        return self._store.iter_trace_rows(run_id, start_s=start_s, end_s=end_s, every=every)

    def events(self, run_id: int) -> list[dict[str, Any]]:
        return self._store.list_events(run_id)

    def series(self, run_id: int, ended: bool) -> dict[str, Any]:
        """The run's comparison series (`server.results.series`; kept once it has ended)."""
        return kept_series(self._store, run_id, ended=ended)

    # --- rig-model versions and console events ------------------------------------------
    def model_version(self, version_id: int) -> dict[str, Any] | None:
        return self._store.get_model_version(version_id)

    def model_versions(self, rig_key: str | None = None, *, limit: int | None = None,
                       offset: int = 0) -> list[dict[str, Any]]:
        """The versions of one rig configuration (None: every one), newest first."""
        return self._store.list_model_versions(rig_key, limit=limit, offset=offset)

    def count_model_versions(self, rig_key: str | None = None) -> int:
        return self._store.count_model_versions(rig_key)

    def console_events(self, *, limit: int | None = None, offset: int = 0
                       ) -> list[dict[str, Any]]:
        """The console's own events, newest first."""
        return self._store.list_console_events(limit=limit, offset=offset)

    def count_console_events(self) -> int:
        return self._store.count_console_events()
