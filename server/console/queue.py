"""The queue: the console's own state before a run reaches the control process.

Runs are queued (validated on the rig and model that will tune them), cancelled while
nobody has them, cleared as a whole (an emergency stop, an exited control process), and
offered one at a time whenever the rig is idle, the latch released and no rig change on
its way. A run offered (`starting_run_id`) is the control process's to answer: it is
never cancelled or cleared meanwhile.
"""

from __future__ import annotations

import logging
from typing import Any

from tribo.controller.lifecycle import RunStatus
from tribo.controller.recipe import Recipe, estimate_duration_s
from tribo.controller.sim.rig_file import load_rig
from tribo.server.console.errors import ConflictError
from tribo.server.console.host import ControlHost
from tribo.server.console.rig_model import ActiveModel, rig_key
from tribo.server.console.rig_setup import RigSetup
from tribo.server.console.runs import RunRecords
from tribo.server.console.state import ConsoleState
from tribo.server.control.commands import StartRun
from tribo.server.control.messages import EMERGENCY_STOP, RefusalCause, Refused
from tribo.server.storage import Store

log = logging.getLogger("tribo.console")


class RunQueue:
    """The queue's commands (the API's threads) and its offering (the supervisor's), with
    the console's lock held."""

    def __init__(self, state: ConsoleState, host: ControlHost, rig_setup: RigSetup,
                 runs: RunRecords, store: Store) -> None:
        self.state = state
        self.host = host
        self.rig_setup = rig_setup
        self.runs = runs
        self.store = store
        self._pending_clear: str | None = None  # a clearing the store still owes
        self._cleared_by: str | None = None  # who asked for it (an emergency stop's)

    def add(self, recipe: Recipe, seed: int, recipe_id: int | None,
            validated_on: ActiveModel, by: str | None = None,
            test: dict[str, Any] | None = None) -> dict[str, Any]:
        """Put a recipe validated on `validated_on` (the rig and its active model, as
        `RigSetup.active` was then) at the back of the queue: it will be tuned by that
        model version (409 while latched, or when the rig or its model changed since).
        `by`: who queued it; `test`: its test section (`TestMetadata.stored()`)."""
        with self.state.lock:
            latched = self.state.latched
            if latched is not None:
                raise ConflictError(f"the {latched.reason} is latched: reset it "
                                    "(POST /api/estop/reset) before queueing runs")
            setup = self.rig_setup
            if setup.changing or validated_on is not setup.active:
                raise ConflictError("the rig or its model is being changed: queue the run "
                                    "once it is done")
            rig = setup.rig
            run = self.store.create_run(recipe.model_dump(mode="json"),
                                        rig.model_dump(mode="json"), seed, recipe_id,
                                        estimated_duration_s=estimate_duration_s(recipe, rig),
                                        model_version_id=setup.active.version_id,
                                        queued_by=by, test=test)
            self.state.changed()
            return run

    def cancel(self, run_id: int, by: str | None = None) -> dict[str, Any]:
        """A queued run, not offered yet, aborted before it started (KeyError: no such
        run; 409 for any other)."""
        with self.state.lock:
            run = self.store.get_run(run_id)
            if run is None:
                raise KeyError(run_id)
            if run["status"] != RunStatus.QUEUED:
                raise ConflictError(f"run {run_id} is {run['status']}, only a queued run can "
                                    "be cancelled")
            if run_id == self.state.starting_run_id:
                raise ConflictError(f"run {run_id} is being started: abort it instead")
            self.state.changed()
            return self.store.set_status(run_id, RunStatus.ABORTED, stopped_by=by,
                                         reason="cancelled before it started"
                                         + (f" by {by}" if by else ""))

    # --- clearing -------------------------------------------------------------------------
    @property
    def clearing(self) -> bool:
        """A clearing was asked and the store has not done it yet: nothing is offered and
        no reset is accepted meanwhile."""
        return self._pending_clear is not None

    def clear(self, reason: str, by: str | None = None) -> list[int]:
        """Clear the queue with `reason` (`by`: who asked), now or, should the store fail,
        at the next tick (`clear_pending`); with the lock held. The runs cleared now."""
        self._pending_clear = reason
        self._cleared_by = by
        return self.clear_pending()

    def clear_pending(self) -> list[int]:
        """Do the clearing asked (with the lock held): every queued run but the one
        offered. A store that fails now is asked again at the next tick."""
        if self._pending_clear is None:
            return []
        try:
            cleared = self.store.clear_queue(self._pending_clear,
                                             keep=self.state.starting_run_id,
                                             stopped_by=self._cleared_by)
        except Exception:
            log.exception("the queue could not be cleared: trying again")
            return []
        self._pending_clear = None
        return cleared

    # --- offering -------------------------------------------------------------------------
    def offer_next(self) -> None:
        """Offer the next queued run to the control process if nothing holds it back;
        with the lock held (the supervisor's tick)."""
        self.clear_pending()
        state = self.state
        if (state.latched is not None or self._pending_clear is not None
                or state.active_run_id is not None
                or state.starting_run_id is not None or self.rig_setup.changing
                or not self.host.control.is_alive()):
            return
        run = self.store.next_queued_run()
        if run is None:
            return
        recipe = run["recipe_snapshot"]
        profile = None
        if recipe.get("controller", {}).get("feedforward"):
            stored = self.store.latest_profile(rig_key(load_rig(run["rig_snapshot"])))
            profile = stored["body"] if stored else None
        model = None
        if run["model_version_id"] is not None:
            version = self.store.get_model_version(run["model_version_id"])
            if version is None:  # versions are never deleted: a store that lost one
                self.store.set_status(run["id"], RunStatus.FAILED, reason="not started: its "
                                      f"rig-model version {run['model_version_id']} is gone")
                state.changed()
                return
            model = version["body"]
        try:
            self.host.control.send(StartRun(run["id"], recipe, run["rig_snapshot"],
                                            run["seed"], profile, model))
        except RuntimeError:  # it has just exited: the run stays queued for the next one
            return
        state.starting_run_id = run["id"]
        self.runs.offered(run["id"])

    def refused(self, msg: Refused) -> None:
        """The control process refused the run offered: busy, it stays queued (offered
        again at the next tick); latched, it is cleared (the stop reached the loop first);
        otherwise it failed, with the reason."""
        state = self.state
        run_id = msg.run_id if msg.run_id is not None else state.starting_run_id
        if run_id == state.starting_run_id:
            state.starting_run_id = None
        state.changed()
        if run_id is None or msg.cause is RefusalCause.BUSY:
            return
        if msg.cause is RefusalCause.LATCHED:
            latch = state.latched.reason if state.latched is not None else EMERGENCY_STOP
            self.store.set_status(run_id, RunStatus.ABORTED,
                                  reason=f"not started: the {latch} is latched")
        else:
            self.store.set_status(run_id, RunStatus.FAILED, reason=msg.message)
