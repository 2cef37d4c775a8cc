"""The emergency-stop latch as the console keeps it: the stop, the reset, the trips.

The stop goes to the control process first, whatever else is going on (`stop_now`: no
lock, no store); then the console latches its own view and clears every queued run it
has not offered, in one statement and in the same critical section as it offers runs
(`emergency_stop`). The latch is released only by a reset the control process accepts
(the rig in its safe state): the control process owns the latch, the console follows it.
An interlock trip latches in the control process itself (the run failed into its safe
stop): the console adopts that latch as it is reported, and keeps the trip the run's
interlock event described (`Trips`) until the reset releases the latch.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from typing import Any

from tribo.controller.lifecycle import ConsoleEventKind
from tribo.server.console.errors import ConflictError, logged
from tribo.server.console.host import ControlHost, Request, check_answer
from tribo.server.console.queue import RunQueue
from tribo.server.console.receipts import StopReceipts
from tribo.server.console.state import ConsoleState, Latched, now
from tribo.server.console.trips import Trips, latch_interlock
from tribo.server.control.commands import EmergencyStop, ResetLatch
from tribo.server.control.messages import EMERGENCY_STOP, StateChanged
from tribo.server.control.process import ControlProcess
from tribo.server.storage import Store

log = logging.getLogger("tribo.console")

QUEUE_CLEARED = "queue cleared by the emergency stop"


@dataclass(frozen=True)
class SentStop:
    """An emergency stop sent: to which control process, its number, when (monotonic s),
    and the run it stopped as the console knew it then (None: none active)."""

    control: ControlProcess
    sequence: int
    sent_s: float
    run_id: int | None = None


class EstopLatch:
    """The stop's path and the latch's bookkeeping; `state.latched` is the latch."""

    def __init__(self, state: ConsoleState, host: ControlHost, queue: RunQueue,
                 store: Store) -> None:
        self.state = state
        self.host = host
        self.queue = queue
        self.store = store
        self.trips = Trips()
        self.receipts = StopReceipts()
        self._generation = 0  # bumped by every emergency stop
        self._generations = itertools.count(1)  # next() is atomic: stops from any thread
        # who sent the last emergency stop, and the run active when it was sent: the run
        # may end before the stop's bookkeeping takes the lock, and still names them
        self.stopped_by: str | None = None
        self._stopped_run_id: int | None = None
        self._cleared: Latched | None = None  # the latch a stop cleared the queue for

    # --- what the API reads --------------------------------------------------------------
    @property
    def queue_cleared(self) -> bool:
        """The latch holds and its stop has cleared the queue (no store write is owed)."""
        latched = self.state.latched
        return latched is not None and self._cleared is latched

    def status(self) -> dict[str, Any]:
        """Whether the latch holds, why, since when, whether a reset would be accepted now
        (the control process reports the rig in its safe state, and no run is active or
        being started) and, when not, why not (`reset_refusal`)."""
        with self.state.lock:
            latched = self.state.latched
            refusal = self._reset_refusal()
            return {"latched": latched is not None,
                    "reason": latched.reason if latched else None,
                    "since": latched.since if latched else None,
                    "run_id": latched.run_id if latched else None,
                    "resettable": latched is not None and refusal is None,
                    "reset_refusal": refusal}

    def _reset_refusal(self) -> str | None:
        """Why a reset would be refused now, in the words of its 409 (None: it would be
        accepted, or nothing is latched); with the lock held."""
        state = self.state
        if state.latched is None:
            return None
        run = state.running()
        if run is not None:
            return f"run {run} is still active: its safe stop comes first"
        if self.queue.clearing or self.receipts.unbooked():
            return "the queue is still being cleared: try again"
        if not self.host.alive():
            return "the control process is not running (it is being restarted)"
        if not state.safe:
            return f"not reset: {state.unsafe or 'the rig is not in its safe state'}"
        return None

    def interlock_state(self) -> dict[str, Any]:
        """The latch and the interlock trip it holds for: `trip` the first trip's run event
        since the last reset (`Trip.as_dict()` with its run_id and t_s; None when the latch
        came without one, e.g. the rig I/O fault of an idle rig), `tripped` the names of
        every interlock that tripped since then (the latch's own first), `interlock` the
        header's short text."""
        with self.state.lock:
            latched = self.state.latched
            trips = self.trips
            return {"latched": latched is not None,
                    "latch_reason": latched.reason if latched else None,
                    "trip": dict(trips.trip) if trips.trip is not None else None,
                    "tripped": trips.tripped(latched.reason if latched else None),
                    "interlock": trips.interlock}

    # --- the emergency stop -------------------------------------------------------------
    def stop_now(self, by: str | None = None) -> SentStop | None:
        """The emergency stop's first act, before anything else: the command to the control
        process (never blocks on the console: no lock, no store); `by`: who sent it (the
        console's own repeats name nobody). Which process it went to, and the stop's number
        in the receipts; None if none runs."""
        state = self.state
        stopping = state.running()
        if by is not None:
            self.stopped_by = by
            self._stopped_run_id = stopping
        # the console's view latches at once, without its lock (one assignment): nothing is
        # queued or offered from now on, whenever the bookkeeping (`emergency_stop`) comes
        if state.latched is None:
            state.latched = Latched(EMERGENCY_STOP, now(), stopping)
        self._generation = next(self._generations)  # a reset asked before: no release
        control = self.host.control
        receipt = self.receipts.sending(asked=by is not None)
        try:
            control.send(EmergencyStop(receipt["sequence"]))
        except RuntimeError:  # exited: its successor starts latched
            log.warning("emergency stop: the control process is not running")
            self.receipts.unsent(receipt["sequence"])
            return None
        return SentStop(control, receipt["sequence"], receipt["sent_s"], stopping)

    def _booked(self, sent: SentStop | None) -> None:
        if sent is not None:
            self.receipts.booked(sent.sequence)

    def emergency_stop(self, sent: SentStop | None = None, by: str | None = None,
                       wait: bool = True, record: bool = True) -> dict[str, Any] | None:
        """Always accepted: the control process stops first (`stop_now`, unless the caller
        did it already); then the console latches and, in the same critical section as it
        offers runs, clears every queued run it has not offered (a latch whose clearing is
        done already has nothing left to clear: no run is queued while it holds). What was
        stopped and cleared, and the stop's number and sending time (the receipts).

        `wait=False`: None rather than wait for the console's lock or the store (the event
        loop's fast path; the caller then asks again with `wait=True` in a thread).
        `record=False`: the console event is left to the caller (`record_stop`)."""
        made = sent is None
        if made:
            sent = self.stop_now(by)
        state = self.state
        if not state.lock.acquire(blocking=wait):
            if made:  # the caller asks again, with a stop of its own
                self._booked(sent)
            return None
        asked = sent
        try:
            cleared_already = self.queue_cleared
            if not wait and (not cleared_already or self.queue.clearing):
                if not made:
                    asked = None  # booked by the caller's second call, in a thread
                return None  # the queue must be cleared: a store write
            if sent is None or self.host.control is not sent.control:
                # replaced meanwhile: stop the one that runs
                sent = self.stop_now() or sent
            stopping = state.running()
            if stopping is None and by is not None:  # it ended already, stopped by this
                stopping = self._stopped_run_id
            if state.latched is None:
                state.latched = Latched(EMERGENCY_STOP, now(), stopping)
            self._generation = next(self._generations)  # nor a reset asked before
            if cleared_already:
                cleared = self.queue.clear_pending()
            else:
                cleared = self.queue.clear(QUEUE_CLEARED + (f" by {by}" if by else ""), by)
            if not self.queue.clearing:
                self._cleared = state.latched
            state.changed()
        finally:
            self._booked(asked)  # done, or failed: either way no reset waits for it
            state.lock.release()
        result = {"accepted": True, "latched": True, "stopping_run_id": stopping,
                  "cleared_runs": cleared, "complete": True,
                  "sequence": sent.sequence if sent else None,
                  "sent_s": sent.sent_s if sent else None}
        if record:
            self.record_stop(result, by)
        return result

    def stop_sent(self, sent: SentStop | None) -> dict[str, Any]:
        """The answer to a stop whose bookkeeping (`emergency_stop`) is still to come: the
        control process has it (and latches); the run it stops as the console knew it when
        the stop was sent (the run may have ended since: a fast rig's safe stop is quick)."""
        stopping = sent.run_id if sent is not None else self.state.running()
        return {"accepted": True, "latched": True, "stopping_run_id": stopping,
                "cleared_runs": [], "complete": False,
                "sequence": sent.sequence if sent else None,
                "sent_s": sent.sent_s if sent else None}

    def record_stop(self, result: dict[str, Any], by: str | None = None) -> None:
        """The console event of an emergency stop (`emergency_stop`'s result); a store that
        fails is logged: the stop happened."""
        stopping, cleared = result["stopping_run_id"], result["cleared_runs"]
        try:
            self.store.add_console_event(
                ConsoleEventKind.ESTOP, "emergency stop" + (f" by {by}" if by else "") + ": "
                + (f"run {stopping} stopped" if stopping is not None else "no run was active")
                + (f", {len(cleared)} queued runs cleared" if cleared else ""),
                run_id=stopping, data={"cleared_runs": len(cleared), "by": by})
        except Exception:
            log.exception("emergency stop: the console event was not stored")

    # --- the reset --------------------------------------------------------------------------
    def reset(self, by: str | None = None) -> dict[str, Any]:
        """Release the latch if the control process agrees (the rig in its safe state);
        409 with its reason otherwise. Starts nothing."""
        with self.state.lock:
            latched = self.state.latched
            if latched is None:
                raise ConflictError("the emergency stop is not latched")
            if self.queue.clearing or self.receipts.unbooked():
                raise ConflictError("the queue is still being cleared: try again")
            request = self.host.ask(lambda rid: ResetLatch(rid), payload=self._generation)
        check_answer(request.wait())
        self.store.add_console_event(ConsoleEventKind.ESTOP_RESET,
                                     f"{latched.reason} reset by {by or 'the operator'}")
        return self.status()

    def reset_answered(self, request: Request | None) -> None:
        """The control process released its latch: so does the console, unless a stop came
        after the reset was asked (the loop is then told to hold it again)."""
        if request is not None and request.payload == self._generation:
            self.state.latched = None
            self.trips.clear()
        else:
            self.stop_now()
        self.state.changed()

    # --- what the control process reports -------------------------------------------------
    def reported(self, msg: StateChanged) -> None:
        """The control process's latch: adopted if it latched by itself (an interlock trip,
        with its console event); told again if it lost the console's (a stop that missed a
        process being replaced, no reset on its way)."""
        state = self.state
        if msg.latch is not None and state.latched is None:  # latched by the loop itself
            state.latched = Latched(msg.latch, now(), msg.run_id)
            name = latch_interlock(msg.latch)
            if name is not None:
                self.trips.latched_idle(msg.latch)  # a trip without a run event
                trip = self.trips.trip
                with logged("the interlock trip's console event"):
                    self.store.add_console_event(
                        ConsoleEventKind.INTERLOCK, self.trips.interlock, run_id=msg.run_id,
                        data={"name": name, **({"trip": trip} if trip else {})})
        elif (msg.latch is None and state.latched is not None
              and not self.host.asking("ResetLatch")):
            self.stop_now()  # a second stop changes nothing

    def process_exited(self) -> None:
        """The control process exited: a trip the latch holds for stays shown until its
        reset; one without a latch is over."""
        if self.state.latched is None:
            self.trips.clear()
