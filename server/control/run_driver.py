"""The run the control loop drives: its engine stepped one period, the row into the ring,
what happened reported back to the server.

Each period: `engine.step()` on the rig backend, the row into the shared-memory ring, an
interlock trip latched (`Engine.trip`: the run failed into its safe stop, and the latch
reason names the interlock, as an emergency stop would latch), the engine's new events
forwarded, a run's end noticed and summarised, the state sent when it changed.

A run's end (`RunEnded`) carries the engine's summary with the loop's timing over the run
(`loop_timing`), the link's statistics where the backend has a link (`io`), and the
plant's hidden state where the backend declares it (`truth`, for tests).
"""

from __future__ import annotations

import time

from tribo.controller.engine import Engine
from tribo.controller.lifecycle import EngineState
from tribo.controller.model import RigModel
from tribo.controller.rig_backend import Capability
from tribo.server.control.framing import Outbox
from tribo.server.control.messages import (
    INTERLOCK_LATCH,
    Message,
    RefusalCause,
    Refused,
    RunEnded,
    RunEvent,
    StateChanged,
)
from tribo.server.control.rig_session import RigSession
from tribo.server.control.ring import IDLE_RUN_ID, SampleRing
from tribo.server.control.timing import RunTiming
from tribo.server.values.json_ready import json_ready

UNSAFE_REFRESH_S = 0.5
"""An unchanged state is sent again at most this often when only the numbers of why the rig
is not safe changed (chosen: a reason the operator reads, not a trace)."""


class RunDriver:
    """The engine on the session's backend, the run it executes, the latch; `factor` the
    pace's speed-up (None: unpaced), for the run's timing. Starts with an idle engine."""

    def __init__(self, ring: SampleRing, out: Outbox, session: RigSession,
                 factor: float | None, latch: str | None) -> None:
        self.ring = ring
        self.out = out
        self.session = session
        self.factor = factor
        self.engine = Engine(session.backend, RigModel.build(session.rig))
        self.run_id: int | None = None
        self.latch = latch
        self._latched_trip: object | None = None  # the engine's trip the latch was set for
        self._row_run_id = float(IDLE_RUN_ID)
        self._events_sent = 0
        self._state_key: tuple | None = None
        self._unsafe_sent: str | None = None
        self._state_sent_ns = 0
        self.periods = 0  # the loop's counters: periods stepped, deadlines missed, ...
        self.missed = 0
        self.skipped = 0  # ... periods given up on when too far behind
        self.run_timing: RunTiming | None = None  # the active run's

    # --- messages ----------------------------------------------------------------------
    def _send(self, msg: Message) -> None:
        self.out.put(msg)

    def _refuse(self, cmd: object, cause: RefusalCause, message: str, **extra) -> None:
        self._send(Refused(command=type(cmd).__name__, cause=cause, message=message,
                           request_id=getattr(cmd, "request_id", None), **extra))

    def _forward_events(self) -> None:
        events = self.engine.events
        if len(events) > self._events_sent and self.run_id is not None:
            for e in events[self._events_sent:]:
                self._send(RunEvent(self.run_id, e.t_s, e.kind, e.step, e.message,
                                    json_ready(e.data)))
        self._events_sent = len(events)

    def _unsafe(self) -> str | None:
        """Why a reset would be refused now (None: the rig is in its safe state), judged
        only on readings measured in the session (`RigBackend.unmeasured`)."""
        unsafe = self.engine.unsafe_reason()
        if unsafe is None:
            return self.session.backend.unmeasured
        return unsafe

    def _publish_state(self) -> None:
        engine = self.engine
        state = engine.state
        idle = state is EngineState.IDLE
        unsafe = self._unsafe()
        key = (state, self.run_id, None if idle else engine.step_index, self.latch,
               idle and unsafe is None)
        now = time.perf_counter_ns()
        if key != self._state_key or (
                unsafe != self._unsafe_sent
                and now - self._state_sent_ns >= UNSAFE_REFRESH_S * 1e9):
            self._state_key = key
            self._unsafe_sent = unsafe
            self._state_sent_ns = now
            self._send(StateChanged(*key, unsafe=unsafe))

    # --- engines -----------------------------------------------------------------------
    def _idle_engine(self, model: RigModel) -> None:
        """An idle engine on the session just opened, tuned from `model`."""
        self.engine = Engine(self.session.backend, model)
        self._events_sent = len(self.engine.events)

    def _begin_run(self, engine: Engine, run_id: int) -> None:
        """`engine`, started, is run `run_id`'s from this period on."""
        self.engine = engine
        self.run_id = run_id
        self._row_run_id = float(run_id)
        self._events_sent = 0
        # the wall-time period the loop paces (the rig's period at real time, T / f at f)
        self.run_timing = RunTiming(engine.period_s / (self.factor or 1.0),
                                    self.factor is not None, self.missed, self.skipped)

    # --- the period --------------------------------------------------------------------
    def _period(self) -> None:
        engine = self.engine
        row = engine.step()
        self.ring.write((self._row_run_id, *row))
        self.periods += 1
        if engine.trip is not self._latched_trip:  # an interlock tripped: latch, like a stop
            self._latched_trip = engine.trip
            if engine.trip is not None and self.latch is None:
                self.latch = INTERLOCK_LATCH.format(name=engine.trip.name)
        if self.run_id is not None:
            self._forward_events()
            if engine.state is EngineState.IDLE:
                self._end_run()
        self._publish_state()

    def _end_run(self) -> None:
        engine = self.engine
        ctx = engine.ctx
        backend = self.session.backend
        summary = engine.summary()
        if self.session.has_link:
            summary["io"] = backend.link_stats()
        if self.run_timing is not None:
            summary["loop_timing"] = self.run_timing.as_dict(self.missed, self.skipped)
            self.run_timing = None
        truth = backend.truth() if Capability.TRUTH in backend.capabilities else {}
        self._send(RunEnded(
            run_id=self.run_id, status=engine.status, reason=engine.reason,
            summary=json_ready(summary),
            profile=json_ready(ctx.profile.as_dict()) if ctx.profile is not None else None,
            stribeck=json_ready(ctx.stribeck[-1].as_dict()) if ctx.stribeck else None,
            truth=json_ready(truth),
        ))
        self.run_id = None
        self._row_run_id = float(IDLE_RUN_ID)
