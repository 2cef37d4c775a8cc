"""The rig the console runs and the rig-model version that tunes its runs.

A rig change is applied once the control process took it (its `Reply`), and only between
runs, with nothing queued for the old rig and nothing latched; a model version is
activated between runs, only for the current rig configuration and only if the default
controllers can be tuned from it. Runs already queued keep the version they were
validated against (`ActiveModel`, `server.console.rig_model`).
"""

from __future__ import annotations

from tribo.controller.lifecycle import ConsoleEventKind, RunStatus
from tribo.controller.sim.rig_file import RigConfig
from tribo.server.console.errors import ConflictError
from tribo.server.console.host import ControlHost, Request, check_answer
from tribo.server.console.rig_model import (
    ActiveModel,
    active_model,
    rig_key,
    tuning_refusal,
    version_on,
)
from tribo.server.console.state import ConsoleState
from tribo.server.control.commands import SetRig
from tribo.server.storage import Store


class RigSetup:
    """`rig` and `active` (its model) as the control process runs them."""

    def __init__(self, state: ConsoleState, host: ControlHost, store: Store,
                 rig: RigConfig) -> None:
        self.state = state
        self.host = host
        self.store = store
        self.rig = rig
        self.active = ActiveModel.of(rig, None)  # the store's choice once loaded
        self._request: Request | None = None  # a rig change the control process has

    def load(self) -> None:
        """The current rig's active version, from the store (at start-up)."""
        self.active = active_model(self.store, self.rig)

    @property
    def changing(self) -> bool:
        """A rig change is on its way to the control process: nothing is offered or
        queued, no model activated, until it is answered."""
        return self._request is not None

    def profile_available(self) -> bool:
        """Whether a disk profile recorded on the current rig is stored (for the
        feedforward)."""
        return self.store.latest_profile(rig_key(self.rig)) is not None

    def set_rig(self, rig: RigConfig) -> RigConfig:
        """Replace the rig (validated, tuning included) once the control process took it."""
        state = self.state
        with state.lock:
            run = state.running()
            if run is not None:
                raise ConflictError(f"run {run} is active: the rig can only be changed while "
                                    "idle")
            if self._request is not None:
                raise ConflictError("another rig change is in progress")
            if state.latched is not None:
                raise ConflictError(f"the {state.latched.reason} is latched: reset it before "
                                    "changing the rig")
            if self.store.count_runs(RunStatus.QUEUED):
                raise ConflictError("runs are queued for the current rig: cancel them first")
            request = self.host.ask(lambda rid: SetRig(rig.model_dump(mode="json"), rid),
                                    payload=active_model(self.store, rig))
            self._request = request
        try:
            answer = request.wait()
        finally:
            with state.lock:
                self._request = None
        check_answer(answer)
        return rig

    def applied(self, active: ActiveModel) -> None:
        """The control process took a rig change: `active` is its rig and model now."""
        self.active = active
        self.rig = active.rig
        self.state.changed()

    def activate_model(self, version_id: int) -> ActiveModel:
        """Make a stored rig-model version the one that tunes the runs queued from now on
        (KeyError: no such version; 409 during a run or a rig change, for a version of
        another rig, or one the controllers cannot be tuned from). Runs already queued keep
        the version they were validated against."""
        with self.state.lock:
            version = self.store.get_model_version(version_id)
            if version is None:
                raise KeyError(version_id)
            run = self.state.running()
            if run is not None:
                raise ConflictError(f"run {run} is active: a rig model can only be "
                                    "activated between runs")
            if self._request is not None:
                raise ConflictError("the rig is being changed: activate the model once it "
                                    "is done")
            try:
                candidate = version_on(self.rig, version)
            except ValueError as exc:
                raise ConflictError(str(exc)) from None
            refusal = tuning_refusal(candidate.model)
            if refusal is not None:
                raise ConflictError(f"rig-model version {version_id} is not activated: "
                                    f"{refusal}")
            stored = self.store.activate_model_version(version_id)
            self.active = ActiveModel.of(self.rig, stored)
            self.state.changed()
        self.store.add_console_event(ConsoleEventKind.MODEL_ACTIVATED,
                                     f"rig-model version {version_id} activated",
                                     run_id=version["run_id"],
                                     data={"version_id": version_id})
        return self.active
