"""The control process's messages, each to the part of the console that records it, in
the order the control process sent them; and its exit, booked where each part keeps what
the exit ended.

A run's rows are in the ring before the messages that follow them: the recorder reads the
ring first. Consecutive events of one run are stored in one go. One message that fails is
logged, the rest are still taken.
"""

from __future__ import annotations

import dataclasses
import logging

from tribo.controller.lifecycle import ConsoleEventKind, EventKind
from tribo.server.console.host import ControlHost
from tribo.server.console.latch import EstopLatch
from tribo.server.console.queue import RunQueue
from tribo.server.console.rig_setup import RigSetup
from tribo.server.console.runs import RunRecords
from tribo.server.console.state import ConsoleState
from tribo.server.control.messages import (
    Exiting,
    Message,
    Refused,
    Reply,
    RunEnded,
    RunEvent,
    RunStarted,
    StateChanged,
    StopReceived,
    Timing,
)
from tribo.server.control.process import ControlProcess
from tribo.server.storage import Store

log = logging.getLogger("tribo.console")


class Dispatcher:
    """Routes what the control process says; only the supervisor thread calls it."""

    def __init__(self, state: ConsoleState, host: ControlHost, rig_setup: RigSetup,
                 runs: RunRecords, queue: RunQueue, latch: EstopLatch, store: Store) -> None:
        self.state = state
        self.host = host
        self.rig_setup = rig_setup
        self.runs = runs
        self.queue = queue
        self.latch = latch
        self.store = store

    def take(self, control: ControlProcess) -> None:
        """Record the ring, then act on `control`'s messages, each with the lock held."""
        messages = control.poll_messages()
        self.runs.drain()
        events: list[RunEvent] = []  # consecutive events of a run: stored in one go
        for i, msg in enumerate(messages):
            if isinstance(msg, RunEvent):
                events.append(msg)
                following = messages[i + 1] if i + 1 < len(messages) else None
                if isinstance(following, RunEvent) and following.run_id == msg.run_id:
                    continue
            with self.state.lock:
                try:
                    if events:
                        self._events(events)
                    else:
                        self.handle(msg)
                except Exception:
                    log.exception("control process message %s", type(msg).__name__)
            events = []

    def handle(self, msg: Message) -> None:
        """One message, to its part (with the lock held)."""
        match msg:
            case Timing():
                self.state.timing = dataclasses.asdict(msg)
            case StateChanged():
                self.state.reported(msg)
                self.latch.reported(msg)
                self.state.changed()
            case RunStarted():
                self.runs.started(msg)
            case RunEvent():
                self._events([msg])
            case RunEnded():
                self.runs.ended(msg, estop_by=self.latch.stopped_by)
            case Refused():
                self._refused(msg)
            case Reply():
                self._replied(msg)
            case StopReceived():
                self.latch.receipts.received(msg)
            case Exiting():
                self.host.exit_reason = msg.reason
            case _:
                log.warning("unknown control process message %r", msg)

    def _events(self, events: list[RunEvent]) -> None:
        """Events of one run: an interlock's is a trip the latch holds for; all are the
        run's record."""
        for msg in events:
            if msg.kind == EventKind.INTERLOCK:
                self.latch.trips.tripped_by(msg)
        self.runs.events(events)

    def _refused(self, msg: Refused) -> None:
        log.warning("control process refused %s: %s", msg.command, msg.message)
        if msg.request_id is not None:
            request = self.host.answered(msg.request_id)
            if request is not None:
                request.resolve(msg)
            return
        if msg.command == "StartRun":
            self.queue.refused(msg)

    def _replied(self, msg: Reply) -> None:
        request = self.host.answered(msg.request_id)
        if msg.command == "ResetLatch":
            self.latch.reset_answered(request)
        elif msg.command == "SetRig" and request is not None:
            self.rig_setup.applied(request.payload)
        if request is not None:
            request.resolve(msg)

    def exited(self, old: ControlProcess) -> None:
        """Book what the exited control process left (its last words taken first): the run
        it had, the run it was offered, the requests waiting for it, its live state, the
        queue (cleared), and a console event saying why it exited."""
        self.take(old)  # its last words: run_ended, exiting
        with self.state.lock:
            reason = self.host.exited(old)
            self.runs.process_exited(reason)
            self.state.control_lost()
            self.latch.process_exited()
            self.state.idle()
            cleared = self.queue.clear(f"queue cleared: the control process exited ({reason})")
        self.store.add_console_event(ConsoleEventKind.CONTROL_EXIT,
                                     f"the control process exited ({reason})",
                                     data={"exitcode": old.exitcode,
                                           "cleared_runs": len(cleared)})
