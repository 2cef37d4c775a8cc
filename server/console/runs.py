"""The run records: what the control process reports of a run, recorded in the order it
reports it.

Its start, its events (the step it is at), its end: the results, the disk profile, the
samples the recorder could not store, the status with who stopped it; a completed
commissioning run's new rig-model version; the ended run's comparison series, made off the
supervisor's thread. Each part of an end that cannot be stored is logged and the rest still
is. A run the control process left when it exited is ended here too (failed, or cleared
if it never ran). Abort requests go to the control process from here, which decides.
"""

from __future__ import annotations

import contextlib
import logging
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from tribo.controller.identification import (
    COMMISSIONING_STEP_TYPES,
    IDENTIFICATION_STEP_TYPES,
    measured_from_steps,
)
from tribo.controller.lifecycle import ConsoleEventKind, EventKind, RunStatus
from tribo.controller.sim.rig_file import load_rig
from tribo.server.console.errors import ConflictError, logged
from tribo.server.console.host import ControlHost
from tribo.server.console.recorder import Recorder
from tribo.server.console.rig_model import ActiveModel, rig_key
from tribo.server.console.state import ConsoleState
from tribo.server.control.commands import Abort
from tribo.server.control.messages import EMERGENCY_STOP, RunEnded, RunEvent, RunStarted
from tribo.server.control.ring import SampleRing
from tribo.server.results.csv_writer import STRIBECK_COLUMNS
from tribo.server.results.series import kept_series
from tribo.server.storage import InvalidTransition, Store

log = logging.getLogger("tribo.console")


class RunRecords:
    """The runs' records as the control process reports them; the supervisor thread calls
    the recording methods with the console's lock held."""

    def __init__(self, state: ConsoleState, host: ControlHost, store: Store) -> None:
        self.state = state
        self.host = host
        self.store = store
        self.recorder: Recorder | None = None
        self._abort_by: dict[int, str] = {}  # who asked to abort a run, until it ends
        # an ended run's trace decimated for comparisons, made off the supervisor's thread
        # (an hour's run takes a fraction of a second that the recorder must not wait)
        self._series = ThreadPoolExecutor(1, thread_name_prefix="tribo-series")

    def start(self, ring: SampleRing) -> None:
        """Runs a previous server left unfinished are marked interrupted; the recorder
        reads `ring` from now on."""
        interrupted = self.store.mark_unfinished_interrupted()
        if interrupted:
            log.warning("runs %s were unfinished at start-up: marked interrupted", interrupted)
        self.recorder = Recorder(ring, self.store)

    def stop(self) -> None:
        self._series.shutdown(wait=True, cancel_futures=True)

    def drain(self) -> None:
        """Store the ring's new rows of the run (before the messages that follow them)."""
        try:
            self.recorder.drain()
        except Exception:  # the rows stay pending and are stored at the next drain
            log.exception("the recorder could not store the trace: trying again")

    def offered(self, run_id: int) -> None:
        """The run was offered to the control process: its rows may come at once."""
        self.recorder.begin(run_id)

    def abort(self, run_id: int, by: str | None = None) -> dict[str, Any]:
        """Ask the control process to abort `run_id` (active, or being started); `by`:
        who asked (KeyError: no such run; 409: not the active run)."""
        with self.state.lock:
            run = self.store.get_run(run_id)
            if run is None:
                raise KeyError(run_id)
            if run_id not in (self.state.active_run_id, self.state.starting_run_id):
                raise ConflictError(f"run {run_id} is {run['status']}, not the active run")
            try:
                self.host.control.send(Abort(run_id, f"aborted by {by or 'the operator'}"))
            except RuntimeError:
                raise ConflictError("the control process has exited: the run is being "
                                    "ended") from None
            if by is not None:  # recorded if the run ends aborted (it may complete first)
                self._abort_by[run_id] = by
            return run

    # --- what the control process reports ------------------------------------------------
    def started(self, msg: RunStarted) -> None:
        state = self.state
        if msg.run_id != state.starting_run_id:
            log.error("the control process started run %s, offered was %s", msg.run_id,
                      state.starting_run_id)
        state.starting_run_id = None
        state.active_run_id = msg.run_id
        state.current_step = 0
        self.recorder.begin(msg.run_id)
        state.changed()
        self.store.set_status(msg.run_id, RunStatus.RUNNING, tuning_snapshot=msg.tuning)
        # (should this write fail, the run's end records the start: _record_end)

    def events(self, events: list[RunEvent]) -> None:
        """Events of one run, in order: stored together, the step noted; each a change a
        live client shows (its status frame names the step, the trip)."""
        step = None
        for msg in events:
            if msg.kind == EventKind.STEP_STARTED:
                step = msg.step
            self.state.changed()
        run_id = events[0].run_id
        if step is not None:
            self.state.current_step = step
            self.store.update_run(run_id, current_step=step)
        self.store.add_events(run_id, [msg.as_dict() for msg in events])

    def ended(self, msg: RunEnded, estop_by: str | None) -> None:
        """Record the run's end (`estop_by`: who sent the last emergency stop, named if it
        ended the run); the console goes idle whatever the store does."""
        try:
            self._record_end(msg, estop_by)
        finally:
            self.state.idle()
        with contextlib.suppress(RuntimeError):  # stopping: made when first compared
            self._series.submit(self._keep_series, msg.run_id)

    def process_exited(self, reason: str) -> None:
        """The control process exited (`reason`): the run it had is ended (failed, as it
        sent no end), the run it was offered failed if it has rows, else cleared."""
        ended = f"the control process exited during the run ({reason})"
        state = self.state
        if state.active_run_id is not None:  # it died without ending the run
            self._end_lost_run(state.active_run_id, ended)
        elif state.starting_run_id is not None:
            run_id = state.starting_run_id
            if self.recorder.rows_seen:  # it ran: its rows are in the ring
                self.store.set_status(run_id, RunStatus.RUNNING)
                self._end_lost_run(run_id, ended)
            else:
                self.store.set_status(run_id, RunStatus.ABORTED, reason="not started: "
                                      f"the control process exited ({reason})")

    # --- the end of a run -----------------------------------------------------------------
    def _keep_series(self, run_id: int) -> None:
        """Keep the ended run's comparison series (`server.results.series`)."""
        with logged(f"run {run_id}: its comparison series"):
            kept_series(self.store, run_id, ended=True)

    def _record_end(self, msg: RunEnded, estop_by: str | None) -> None:
        """The run's results, profile and losses, each on its own (one that cannot be stored
        is logged and the rest still is), then its status."""
        run_id = msg.run_id
        summary = msg.summary
        samples = summary.get("samples")
        lost = self.recorder.end(run_id, samples)
        figures = [{"index": s["index"], "type": s["type"], "start_s": s["start_s"],
                    "end_s": s["end_s"], "figures": s["figures"], "error": s.get("error"),
                    **({"plot": s["plot"]} if s.get("plot") else {})}
                   for s in summary.get("steps", [])]
        points = fit = None
        if msg.stribeck:
            points = {k: msg.stribeck[k] for k in STRIBECK_COLUMNS}
            fit = msg.stribeck.get("fit")
        with logged(f"run {run_id}: its results"):
            self.store.set_results(run_id, figures, points, fit, msg.profile)
        if msg.profile:
            with logged(f"run {run_id}: its disk profile"):
                rig = load_rig(self.store.get_run(run_id)["rig_snapshot"])
                self.store.save_profile(rig_key(rig), run_id, msg.profile)
        if lost:
            text = f"{lost} of {samples} samples were not stored (the recorder fell behind)"
            log.error("run %d: %s", run_id, text)
            with logged(f"run {run_id}: its samples_lost event"):
                self.store.add_events(run_id, [{"t_s": summary.get("duration_s") or 0.0,
                                                "kind": EventKind.SAMPLES_LOST, "step": None,
                                                "message": text,
                                                "data": {"samples_lost": lost}}])
        if msg.status is RunStatus.COMPLETED:
            with logged(f"run {run_id}: its rig-model version"):
                self._record_model_version(run_id, figures)
        if self.store.get_run(run_id)["status"] == RunStatus.QUEUED:  # its start went unrecorded
            self.store.set_status(run_id, RunStatus.RUNNING)
        by = self._abort_by.pop(run_id, None)
        if by is None and (msg.reason or "").startswith(EMERGENCY_STOP):
            by = estop_by
        self.store.set_status(run_id, msg.status, reason=msg.reason, summary=summary,
                              current_step=None, samples_lost=lost,
                              **({"stopped_by": by} if by and msg.status is not
                                 RunStatus.COMPLETED else {}))

    def _record_model_version(self, run_id: int, steps: list[dict[str, Any]]) -> None:
        """A completed commissioning run (one that identified a drive or measured a loading
        curve; a tare alone only zeroes that run's load cell) becomes a new rig-model
        version of its rig, not active until an operator activates it. What it did not
        measure is kept from the version that tuned it."""
        if not any(s["type"] in COMMISSIONING_STEP_TYPES for s in steps):
            return
        run = self.store.get_run(run_id)
        rig = load_rig(run["rig_snapshot"])
        version = (self.store.get_model_version(run["model_version_id"])
                   if run["model_version_id"] is not None else None)
        try:
            base = ActiveModel.of(rig, version).measured
        except ValueError:  # a version that no longer builds: start from nominal
            base = ActiveModel.of(rig, None).measured
        try:
            measured = measured_from_steps(steps, base)
        except ValueError as exc:
            self.store.add_console_event(ConsoleEventKind.MODEL_REFUSED,
                                         f"run {run_id} measured no usable rig model: {exc}",
                                         run_id=run_id)
            return
        if measured is None:
            return
        figures = {f"{s['index']}:{s['type']}": s["figures"] for s in steps
                   if s["type"] in IDENTIFICATION_STEP_TYPES}
        created = self.store.create_model_version(rig_key(rig), run_id,
                                                  measured.model_dump(mode="json"), figures)
        self.state.changed()
        self.store.add_console_event(ConsoleEventKind.MODEL_CREATED,
                                     f"run {run_id} identified rig-model version "
                                     f"{created['id']} (not active until activated)",
                                     run_id=run_id, data={"version_id": created["id"]})

    def _end_lost_run(self, run_id: int, reason: str) -> None:
        lost = self.recorder.end(run_id, None)
        try:
            self.store.set_status(run_id, RunStatus.FAILED, current_step=None, reason=reason,
                                  samples_lost=lost)
        except InvalidTransition:
            log.exception("run %d could not be ended", run_id)
