"""The control process's side: `Engine.step()` every period, paced against absolute
deadlines, rows into the shared-memory ring, messages back to the server.

Each period: wait for the deadline, `engine.step()`, write the row to the ring, forward new
engine events, notice a run's end, then take the commands that came (so a command's work,
e.g. building the engine of a new run, uses the slack of the period it arrived in rather
than delaying a step), flush the outgoing messages and keep the period statistics.

The loop owns the latch: `EmergencyStop` aborts the active run and latches, and so does an
interlock trip (`Engine.trip`: the run failed into its safe stop, the latch reason names the
interlock); while latched no run starts; `ResetLatch` releases it only once the rig is in
its safe state (the run's safe stop over, the specimen lifted, the disk stopped).

Watchdog: when no command (heartbeats included) arrived for HEARTBEAT_TIMEOUT_S (3 s: a
server that is alive but starved, e.g. by a browser on a 2-core machine, must not stop a
run), the command pipe hit end-of-file or the parent pid changed (a dead server: noticed
within ~0.1 s), the loop aborts the active run (failed, "server heartbeat lost"), steps
unpaced until the engine is idle (specimen lifted, disk stopped), sends what it can and
exits. `Shutdown` and SIGTERM do the same with status aborted. SIGINT is ignored: the
parent decides.

Rig I/O: "sim" (the default) gives each run a simulated rig of its own, seeded by the
run; a bridge ("udp://HOST:PORT", `server.bridge`) is one `UdpRigIO` for the life of the
process, connected once. Each run starts a new session with it (restarting a simulated
bridge's rig with the run's seed, so that a run gives the numbers it gives in process),
and a bridge that does not answer then refuses the run (invalid, with the reason). A
lost link trips the engine (`Engine._rig_fault`): drives off, the run failed with the
reason; an idle loop whose link is down tries a new session every BRIDGE_RETRY_S (so the
latch's `resettable` follows a rig that is back: a restarted bridge refuses every cycle of
an old session), and a latch reset first tries to reach the bridge again.

Each run's summary keeps the loop's timing over it (`loop_timing`: deadlines missed,
periods skipped, its periods' p50, p99 and worst), so a run on a starved machine says so.

Pace: real time (period T, the rig's sampling period) or a factor f (period T / f), both
with SCHED_FIFO and CPU 1 where allowed, never waiting for anything but the deadline;
"fast" steps unpaced while a run is active (and waits only for the recorder, when the
ring is full: nothing real moves) and idles at real time between runs (an idle rig has
nothing to hurry, and a flat-out idle loop would burn a core and flood the ring).
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import select
import signal
import sys
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from multiprocessing.connection import Connection

import numpy as np
from pydantic import ValidationError

from tribo.controller import stribeck
from tribo.controller.engine import Engine
from tribo.controller.faults import MAX_FAULTS, Fault
from tribo.controller.feedforward import DiskProfile
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import MeasuredParameters, RigModel
from tribo.controller.recipe import RecipeError, RigConfigError, validate_recipe
from tribo.controller.rig_io import RigIO
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.fault_injection import validated
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.server.bridge.rig_io import HELLO_TIMEOUT_S, BridgeError, UdpRigIO, parse_io
from tribo.server.control.commands import (
    Abort,
    EmergencyStop,
    Heartbeat,
    RecoverSim,
    ResetLatch,
    SetRig,
    Shutdown,
    SimFaults,
    StartRun,
)
from tribo.server.control.framing import Outbox
from tribo.server.control.messages import (
    Exiting,
    Message,
    RefusalCause,
    Refused,
    Reply,
    RunEnded,
    RunEvent,
    RunStarted,
    StateChanged,
    StopReceived,
    Timing,
)
from tribo.server.control.pace import Pacer, parse_pace
from tribo.server.control.ring import IDLE_RUN_ID, RING_COLUMNS, SampleRing
from tribo.server.json_ready import json_ready

HEARTBEAT_TIMEOUT_S = 3.0  # a hung (alive) server; a dead one is seen at once (pipe EOF)
HEARTBEAT_LOST = "server heartbeat lost"
EMERGENCY_STOP = "emergency stop"
INTERLOCK_LATCH = "interlock trip ({name})"
"""The latch reason of an interlock trip (its values are in the run's interlock event)."""
SPIN_NS = 300_000  # sleep until this long before the deadline, then spin (at most)
SPIN_FRACTION = 0.15  # of a shorter period: a busy-wait must not eat a sped-up loop's CPU
STATS_WINDOW = 5000  # periods in the rolling statistics (10 s at 500 Hz)
TIMING_INTERVAL_NS = 1_000_000_000
CATCH_UP_PERIODS = 50  # further behind than this: re-anchor the deadlines (counted)
MAX_COMMANDS_PER_PERIOD = 32
RECORDER_WAIT_S = 0.0005  # fast pace, ring full: how long to wait before looking again
BRIDGE_HELLO_TIMEOUT_S = 0.5  # a run's handshake: the loop waits, so not long (LAN: < 1 ms)
BRIDGE_RETRY_S = 1.0
"""How often an idle loop whose bridge link is down tries a new session (chosen: the latch's
`resettable` follows a rig that is back within a second, and a bridge that is still down
costs the idle loop one short wait a second)."""
BRIDGE_PROBE_TIMEOUT_S = 0.005
"""How long such a try waits for the bridge's welcome (chosen: 2.5 periods at 2 ms, five
times a LAN round trip; a welcome that comes later is discarded and the next try is a
second later)."""
UNSAFE_REFRESH_S = 0.5
"""An unchanged state is sent again at most this often when only the numbers of why the rig
is not safe changed (chosen: a reason the operator reads, not a trace)."""
RUN_TIMING_BIN_MS = 0.01
RUN_TIMING_MAX_MS = 1000.0
"""A run's period lengths are counted in bins of RUN_TIMING_BIN_MS up to RUN_TIMING_MAX_MS
(the p99 to 0.01 ms; a longer period counts in the last bin, the worst is kept exactly)."""
ANALYSIS_SWITCH_INTERVAL_S = 0.0002  # the GIL's hand-over while the analysis thread works
SAFE_STOP_GUARD_S = 300.0  # simulated seconds the final safe stop may take at most
EXIT_FLUSH_S = 0.5  # how long an exiting child tries to hand over its last messages
FIFO_PRIORITY = 10
CONTROL_CPU = 1


class PeriodStats:
    """Rolling window of period lengths (ms)."""

    def __init__(self, window: int = STATS_WINDOW) -> None:
        self.values = np.zeros(window)
        self.window = window
        self.n = 0

    def add(self, ms: float) -> None:
        self.values[self.n % self.window] = ms
        self.n += 1

    def figures(self) -> tuple[float, float, float]:
        v = self.values[:min(self.n, self.window)]
        if v.size == 0:
            return (math.nan, math.nan, math.nan)
        p50, p99 = np.percentile(v, (50.0, 99.0))
        return float(p50), float(p99), float(v.max())


class RunTiming:
    """The loop's timing over one run, from its first period to its end (kept in the run's
    summary as `loop_timing`, so a run on a starved machine says so): the deadlines missed
    and the periods skipped while it ran, and its period lengths' p50, p99 and worst, from
    a histogram (an hour's run is 1.8 million periods)."""

    def __init__(self, period_s: float, paced: bool, missed: int, skipped: int) -> None:
        """`period_s`: the wall-time period paced; `missed`, `skipped`: the loop's counters
        at the run's start."""
        self.period_ms = period_s * 1e3
        self.paced = paced
        self._missed0, self._skipped0 = missed, skipped
        self.counts = np.zeros(int(RUN_TIMING_MAX_MS / RUN_TIMING_BIN_MS) + 1, dtype=np.int64)
        self.n = 0
        self.worst_ms = 0.0
        self._last = len(self.counts) - 1

    def add(self, ms: float) -> None:
        i = int(ms * (1.0 / RUN_TIMING_BIN_MS))
        self.counts[i if i < self._last else self._last] += 1
        self.n += 1
        if ms > self.worst_ms:
            self.worst_ms = ms

    def _percentile(self, q: float) -> float | None:
        if not self.n:
            return None
        i = int(np.searchsorted(np.cumsum(self.counts), math.ceil(q * self.n - 1e-9)))
        return min(round((i + 1) * RUN_TIMING_BIN_MS, 6), self.worst_ms)  # its upper edge

    def as_dict(self, missed: int, skipped: int) -> dict[str, object]:
        """JSON-ready; `missed`, `skipped`: the loop's counters now."""
        return {"paced": self.paced, "period_ms": self.period_ms, "periods_timed": self.n,
                "missed_deadlines": missed - self._missed0,
                "skipped_periods": skipped - self._skipped0,
                "p50_period_ms": self._percentile(0.5), "p99_period_ms": self._percentile(0.99),
                "worst_period_ms": self.worst_ms if self.n else None}


def realtime_setup(paced: bool) -> tuple[bool, int | None]:
    """SCHED_FIFO and a CPU of its own where allowed (paced loops only): (fifo, cpu)."""
    if not paced:
        return False, None
    cpu = None
    try:
        if CONTROL_CPU in os.sched_getaffinity(0) and (os.cpu_count() or 1) > 1:
            os.sched_setaffinity(0, {CONTROL_CPU})
            cpu = CONTROL_CPU
    except (AttributeError, OSError):
        pass
    fifo = False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        fifo = os.sched_getscheduler(0) == os.SCHED_FIFO
    except (AttributeError, OSError):
        pass
    return fifo, cpu


def _ms(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _first_error(exc: ValidationError) -> str:
    """A refusal's first problem in a line: 'where: what' (the dotted field, if any)."""
    error = exc.errors()[0]
    where = ".".join(str(p) for p in error["loc"])
    return f"{where}: {error['msg']}" if where else error["msg"]


class _ModelRefused(ValueError):
    """StartRun's measured parameters are not a valid model."""


class ControlLoop:
    """The child's state: the engine, the run it executes, the latch, the statistics."""

    def __init__(self, ring_name: str, rig: dict | None, pace: str | float, seed_base: int,
                 cmd_conn: Connection, msg_conn: Connection, parent_pid: int,
                 latch: str | None = None, io: str = "sim") -> None:
        self.factor = parse_pace(pace)
        self.pace = str(pace)
        self.seed_base = seed_base
        self.cmd = cmd_conn
        self._cmd_poller = select.poll()
        self._cmd_poller.register(cmd_conn.fileno(), select.POLLIN | select.POLLHUP)
        self.out = Outbox(msg_conn.fileno())
        self._msg_conn = msg_conn  # keeps the fd open
        self.parent_pid = parent_pid
        self.ring = SampleRing.attach(ring_name)
        if self.ring.width != len(RING_COLUMNS):
            raise ValueError(f"ring {ring_name!r} has {self.ring.width} columns, the trace "
                             f"needs {len(RING_COLUMNS)}")
        rig_config = load_rig(rig)
        # one worker thread for the steps' analyses (a Stribeck fit takes ~20 ms, ten
        # periods): the loop hands them over and reads their results at the run's end
        self.analysis = ThreadPoolExecutor(max_workers=1, thread_name_prefix="analysis")
        self.bridge = self._open_bridge(io, rig_config)
        self.engine = self._engine(rig_config, seed_base, io=self.bridge, faults=None)
        self.next_faults: list[Fault] = []  # injected while idle: the next run's
        self.run_id: int | None = None
        self.latch = latch
        self._latched_trip: object | None = None  # the engine's trip the latch was set for
        self._row_run_id = float(IDLE_RUN_ID)
        self._events_sent = 0
        self._state_key: tuple | None = None
        self._unsafe_sent: str | None = None
        self.exit_request: tuple[str, RunStatus] | None = None
        self.last_command_ns = time.perf_counter_ns()
        self.periods = 0
        self.missed = 0
        self.skipped = 0
        self.waited = 0
        self.stats = PeriodStats()
        self.work = PeriodStats()
        self.run_timing: RunTiming | None = None  # the active run's
        self._state_sent_ns = 0
        self._bridge_tried_ns = 0
        self.fifo = False
        self.cpu: int | None = None
        self._last_timing_ns = 0

    @staticmethod
    def _engine(rig: RigConfig, seed: int, profile: DiskProfile | None = None,
                model: RigModel | None = None, io: RigIO | None = None,
                faults: tuple[Fault, ...] | None = ()) -> Engine:
        """An engine on `io` (None: a simulated rig of `rig` of its own, seeded by `seed`,
        with the rig's faults and `faults` added; None: no faults at all, the idle rig's:
        a rig file's faults are a run's, timed from its start), tuned from `model` (None:
        the rig's nominal model)."""
        if io is None:
            added = [] if faults is None else [*rig.faults, *faults]
            io = SimulatedRigIO(rig.model_copy(update={"faults": added}), seed)
        return Engine(io, model or RigModel.build(rig), profile=profile)

    @staticmethod
    def _open_bridge(io: str, rig: RigConfig) -> UdpRigIO | None:
        """The bridge of `io` (None for "sim"), connected if it answers; if not, its link
        is down (`faults()`) and runs are refused until a handshake succeeds."""
        address = parse_io(io)
        if address is None:
            return None
        bridge = UdpRigIO(address.host, address.port, rig, connect=False, **address.options())
        try:
            bridge.handshake(None, HELLO_TIMEOUT_S)
        except BridgeError:
            pass
        return bridge

    def _new_session(self, seed: int | None, rig: RigConfig | None = None,
                     enable: bool = False) -> str | None:
        """A new session with the bridge for what comes next (a run, a rig, a latch
        reset): its simulated rig restarted with `seed` (None: as it is) if it can be,
        checked against `rig`, the drives enabled again if `enable`. Why it failed, or
        None."""
        try:
            self.bridge.handshake(seed, BRIDGE_HELLO_TIMEOUT_S, rig=rig, require_reset=False)
        except BridgeError as exc:
            return str(exc)
        if enable:
            self.bridge.enable()
        return None

    @staticmethod
    def _model(rig: RigConfig, measured: dict | None) -> RigModel:
        """The rig model of `rig` with the measured parameters `measured` (None: nominal)."""
        if measured is None:
            return RigModel.build(rig)
        try:
            return RigModel.build(rig, MeasuredParameters.model_validate(measured))
        except ValidationError as exc:
            raise _ModelRefused(_first_error(exc)) from None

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
        """Why a reset would be refused now (None: the rig is in its safe state). Over a
        bridge, only on a reading of a cycle of the session: a new session's welcome
        gives speeds of 0 (no count difference yet)."""
        unsafe = self.engine.unsafe_reason()
        if unsafe is None and self.bridge is not None and not self.bridge.replies:
            return "the bridge has not yet answered a cycle of its new session"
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

    def _send_timing(self) -> None:
        p50, p99, mx = self.stats.figures()
        _, work_p99, work_max = self.work.figures()
        self.out.put(Timing(
            p50_ms=_ms(p50), p99_ms=_ms(p99), max_ms=_ms(mx), work_p99_ms=_ms(work_p99),
            work_max_ms=_ms(work_max), window=min(self.stats.n, self.stats.window),
            periods=self.periods, missed=self.missed, skipped=self.skipped,
            waited=self.waited, fifo=self.fifo, cpu=self.cpu, pace=self.pace,
            dropped_messages=self.out.dropped,
            io=self._io_state()), droppable=True)

    def _io_state(self) -> dict[str, object]:
        """The rig I/O as the Rig tab shows it: a bridge's link, or the simulated rig's;
        `answering` False while the readings repeat old ones (a link down, an io_timeout):
        the dashboard dims the latest values then."""
        if self.bridge is not None:
            return self.bridge.link_stats()
        io = self.engine.io
        return {"backend": "sim", "answering": bool(getattr(io, "answering", True)),
                "faults": list(io.faults())}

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
        summary = engine.summary()
        if self.bridge is not None:
            summary["io"] = self.bridge.link_stats()
        if self.run_timing is not None:
            summary["loop_timing"] = self.run_timing.as_dict(self.missed, self.skipped)
            self.run_timing = None
        truth = getattr(engine.io, "truth", None)  # a simulated rig's only
        self._send(RunEnded(
            run_id=self.run_id, status=engine.status, reason=engine.reason,
            summary=json_ready(summary),
            profile=json_ready(ctx.profile.as_dict()) if ctx.profile is not None else None,
            stribeck=json_ready(ctx.stribeck[-1].as_dict()) if ctx.stribeck else None,
            truth=json_ready(dataclasses.asdict(truth())) if truth is not None else {},
        ))
        self.run_id = None
        self._row_run_id = float(IDLE_RUN_ID)

    # --- commands ----------------------------------------------------------------------
    def _poll_commands(self) -> None:
        cmd_conn = self.cmd
        for _ in range(MAX_COMMANDS_PER_PERIOD):
            if not self._cmd_poller.poll(0):  # 1 us; Connection.poll builds a selector
                return
            try:
                cmd = cmd_conn.recv()
            except (EOFError, OSError):
                self._lost()
                return
            self.last_command_ns = time.perf_counter_ns()
            try:
                self._handle(cmd)
            except Exception as exc:  # a bad command must not stop the loop
                self._refuse(cmd, RefusalCause.FAILED, f"{type(cmd).__name__} failed: {exc}",
                             run_id=getattr(cmd, "run_id", None))
            self._publish_state()

    def _handle(self, cmd: object) -> None:
        if isinstance(cmd, Heartbeat):
            return
        if isinstance(cmd, StartRun):
            self._start_run(cmd)
        elif isinstance(cmd, Abort):
            if self.run_id is None:
                self._refuse(cmd, RefusalCause.INVALID, "no active run to abort",
                             run_id=cmd.run_id)
            elif cmd.run_id is not None and cmd.run_id != self.run_id:
                self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} is not the "
                             f"active run ({self.run_id})", run_id=cmd.run_id)
            else:
                self.engine.abort(cmd.reason or "aborted by the operator")
                self._forward_events()
        elif isinstance(cmd, EmergencyStop):
            received_s = time.monotonic()
            self.latch = EMERGENCY_STOP
            if self.run_id is not None:
                self.engine.abort(EMERGENCY_STOP)
                self._forward_events()
            self._send(StopReceived(cmd.sequence, received_s))
        elif isinstance(cmd, ResetLatch):
            self._reset_latch(cmd)
        elif isinstance(cmd, SetRig):
            self._set_rig(cmd)
        elif isinstance(cmd, SimFaults):
            self._sim_faults(cmd)
        elif isinstance(cmd, RecoverSim):
            self._recover_sim(cmd)
        elif isinstance(cmd, Shutdown):
            self.exit_request = ("control process shut down", RunStatus.ABORTED)
        else:
            self._refuse(cmd, RefusalCause.INVALID, f"unknown command {type(cmd).__name__}")

    def _reset_latch(self, cmd: ResetLatch) -> None:
        """Release the latch once the rig is safe. Not latched here (the console latched
        while this process was being started): the same check, and nothing to release. A
        bridge whose link is down is first asked for a new session: the rig as it is now,
        its drives still off until a run."""
        if self.bridge is not None and self.bridge.faults() and self.run_id is None:
            if self._new_session(None) is None:
                self._session_engine()
                # the welcome's speeds are 0 by construction (no count difference yet):
                # the rig is judged on a reading measured over a period of the new
                # session (the first period sends its cycle, the second reads the reply)
                self._period()
                self._period()
                if not self.bridge.replies:
                    self._refuse(cmd, RefusalCause.UNSAFE, "not reset: the bridge answered "
                                 "the handshake but not the cycle after it: the rig's speeds "
                                 "are not known")
                    return
        unsafe = self.engine.unsafe_reason()
        if unsafe is not None:
            self._refuse(cmd, RefusalCause.UNSAFE, f"not reset: {unsafe}")
            return
        self.latch = None
        self._send(Reply("ResetLatch", cmd.request_id))

    def _session_engine(self) -> None:
        """An idle engine on the bridge's new session: the old one's rig fault (drives off,
        tripped once) stays with it, a link lost again trips the new one; the drives stay
        off until a run enables them."""
        self.engine = Engine(self.bridge, self.engine.rig)
        self._events_sent = len(self.engine.events)

    def _retry_bridge(self, now_ns: int) -> None:
        """Idle with the bridge's link down: a new session once every BRIDGE_RETRY_S, so
        that the latch's `resettable` follows a rig that is back (its cycles are refused
        until a hello: a restarted bridge knows no session) without a reset being asked."""
        bridge = self.bridge
        if (bridge is None or self.run_id is not None or not bridge.faults()
                or now_ns - self._bridge_tried_ns < BRIDGE_RETRY_S * 1e9):
            return
        self._bridge_tried_ns = now_ns
        try:
            bridge.handshake(None, BRIDGE_PROBE_TIMEOUT_S, require_reset=False)
        except BridgeError:
            return
        self._session_engine()

    def _sim_rig(self) -> SimulatedRigIO | None:
        """The in-process simulated rig the loop steps (None on a bridge)."""
        io = self.engine.io
        return io if self.bridge is None and isinstance(io, SimulatedRigIO) else None

    def _fault_list(self) -> dict[str, object]:
        """The simulated rig's faults, each with its `scope`: "run" (the active run's rig),
        "idle_rig" (no run active: the rig the idle loop steps, the last run's, whose faults
        go on acting until they end or are cleared) or "next_run" (the next run's, from its
        start); `t_s` the active run's time (0 while idle)."""
        io = self._sim_rig()
        states = io.fault_states() if io is not None else []
        if self.run_id is not None:
            return {"t_s": io.t_s if io is not None else 0.0,
                    "faults": [f | {"scope": "run"} for f in states]}
        return {"t_s": 0.0, "faults": [f | {"scope": "idle_rig"} for f in states] + [
            f.model_dump(mode="json") | {"state": "pending", "scope": "next_run"}
            for f in self.next_faults]}

    def _recover_sim(self, cmd: RecoverSim) -> None:
        """Simulation only, idle: every fault ended and the idle rig replaced by a new
        simulated rig of the same rig file (specimen lifted, disk at rest)."""
        if self._sim_rig() is None:
            self._refuse(cmd, RefusalCause.INVALID, "the recovery restarts the in-process "
                         "simulated rig; this console's rig I/O is a bridge: bring the rig "
                         "to its safe state and reset the latch")
            return
        if self.run_id is not None or self.engine.state is not EngineState.IDLE:
            self._refuse(cmd, RefusalCause.BUSY, f"run {self.run_id} is {self.engine.state}: "
                         "abort it (or wait for its safe stop) before the recovery")
            return
        cleared = [f for f in self._fault_list()["faults"] if f["state"] != "ended"]
        self.next_faults = []
        self.engine = self._engine(self.engine.io.rig, self.seed_base, faults=None)
        self._events_sent = len(self.engine.events)
        self._send(Reply("RecoverSim", cmd.request_id, json_ready(
            {"faults_cleared": cleared, "unsafe": self.engine.unsafe_reason()})))

    def _sim_faults(self, cmd: SimFaults) -> None:
        """Simulation only: change the faults of the simulated rig of the active run, or
        (no run active) those the next run's rig starts with."""
        io = self.engine.io
        if self.bridge is not None or not isinstance(io, SimulatedRigIO):
            self._refuse(cmd, RefusalCause.INVALID, "fault injection needs the in-process "
                         "simulated rig; this console's rig I/O is a bridge (give a bridge's "
                         "simulated rig its faults in its rig file)")
            return
        try:
            faults = [validated(f) for f in cmd.add]
        except ValidationError as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"fault refused: {_first_error(exc)}")
            return
        idle = self.run_id is None
        if idle:
            live = 0 if cmd.clear else len(self.next_faults)
        else:
            live = 0 if cmd.clear else sum(f["state"] != "ended" for f in io.fault_states())
        if live + len(faults) > MAX_FAULTS:
            self._refuse(cmd, RefusalCause.BUSY, f"fault refused: the simulated rig has "
                         f"{live} faults pending or active, at most {MAX_FAULTS}")
            return
        if cmd.clear:  # the rig as it is (an idle one too: the last run's) and the next run's
            io.clear_faults()
            self.next_faults = []
        if idle:  # the next run's, from its start
            self.next_faults += faults
        else:
            for fault in faults:
                io.inject(fault)
        self._send(Reply("SimFaults", cmd.request_id, json_ready(self._fault_list())))

    def _set_rig(self, cmd: SetRig) -> None:
        if self.run_id is not None or self.engine.state is not EngineState.IDLE:
            self._refuse(cmd, RefusalCause.BUSY, f"the rig cannot change while run "
                         f"{self.run_id} is {self.engine.state}")
            return
        unsafe = self.engine.unsafe_reason()
        if unsafe is not None:  # a new engine would hide it: the rig must be safe first
            self._refuse(cmd, RefusalCause.UNSAFE, f"the rig cannot change: {unsafe}")
            return
        try:
            rig = load_rig(cmd.rig)
        except RigConfigError as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"rig refused: {exc}", errors=exc.errors)
            return
        if self.bridge is not None:
            error = self._new_session(None, rig)
            if error is not None:
                self._refuse(cmd, RefusalCause.INVALID, f"rig refused: {error}")
                return
        self.engine = self._engine(rig, self.seed_base, io=self.bridge, faults=None)
        self._events_sent = len(self.engine.events)
        self._send(Reply("SetRig", cmd.request_id))

    def _start_run(self, cmd: StartRun) -> None:
        if self.latch is not None:
            self._refuse(cmd, RefusalCause.LATCHED, f"run {cmd.run_id} not started: the "
                         f"{self.latch} is latched", run_id=cmd.run_id)
            return
        if self.run_id is not None or self.engine.state is not EngineState.IDLE:
            self._refuse(cmd, RefusalCause.BUSY, f"run {self.run_id} is {self.engine.state}; "
                         "one run at a time", run_id=cmd.run_id)
            return
        if isinstance(cmd.run_id, bool) or not isinstance(cmd.run_id, int) or cmd.run_id < 0:
            self._refuse(cmd, RefusalCause.INVALID, f"run_id must be an integer >= 0, got "
                         f"{cmd.run_id!r}", run_id=None)
            return
        try:
            rig = load_rig(cmd.rig)
            model = self._model(rig, cmd.model)
            profile = DiskProfile.from_dict(cmd.profile) if cmd.profile else None
            recipe = validate_recipe(cmd.recipe, rig, profile_available=profile is not None,
                                     model=model)
        except _ModelRefused as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} refused: bad rig "
                         f"model: {exc}", run_id=cmd.run_id)
            return
        except (RecipeError, RigConfigError) as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} refused: {exc}",
                         run_id=cmd.run_id, errors=exc.errors)
            return
        except (KeyError, TypeError, ValueError) as exc:
            self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} refused: bad profile: "
                         f"{exc}", run_id=cmd.run_id)
            return
        if self.bridge is not None:
            error = self._new_session(cmd.seed, rig, enable=True)
            if error is not None:
                self._refuse(cmd, RefusalCause.INVALID, f"run {cmd.run_id} not started: "
                             f"{error}", run_id=cmd.run_id)
                return
        engine = self._engine(rig, cmd.seed, profile, model, io=self.bridge,
                              faults=tuple(self.next_faults))
        self.next_faults = []
        engine.analysis = self.analysis  # a step's end-of-step analysis: off the period
        engine.start(recipe)
        self.engine = engine
        self.run_id = cmd.run_id
        self._row_run_id = float(cmd.run_id)
        self._events_sent = 0
        # the wall-time period the loop paces (the rig's period at real time, T / f at f)
        self.run_timing = RunTiming(engine.period_s / (self.factor or 1.0),
                                    self.factor is not None, self.missed, self.skipped)
        self._send(RunStarted(cmd.run_id, json_ready(engine.tuning.as_dict())))
        self._forward_events()

    # --- watchdog ----------------------------------------------------------------------
    def _lost(self) -> None:
        if self.exit_request is None or self.exit_request[0] != HEARTBEAT_LOST:
            self.exit_request = (HEARTBEAT_LOST, RunStatus.FAILED)

    def _watchdog(self, now_ns: int) -> None:
        if (now_ns - self.last_command_ns > HEARTBEAT_TIMEOUT_S * 1e9
                or os.getppid() != self.parent_pid):
            self._lost()

    # --- main loop ---------------------------------------------------------------------
    def run(self) -> int:
        realtime = self.factor is not None
        speedup = self.factor if realtime else 1.0
        self.fifo, self.cpu = realtime_setup(realtime)
        self.engine.step()  # warm-up: the numba kernels are loaded before the first deadline
        stribeck.warm_up()  # and the Stribeck analysis's scipy code, run at a step's end
        # the analysis thread gives the interpreter back within 0.2 ms, not Python's 5 ms:
        # the loop thread never waits a period for it
        sys.setswitchinterval(ANALYSIS_SWITCH_INTERVAL_S)
        gc.collect()
        gc.freeze()  # modules and set-up objects out of the collector's scans
        self._publish_state()
        self.out.flush()
        perf = time.perf_counter_ns
        sleep = time.sleep
        ring = self.ring
        t0 = perf()
        self.last_command_ns = t0
        self._last_timing_ns = t0
        k = 0
        grid_ns = 0  # the period of the deadline grid t0 + k * grid_ns; 0: unpaced
        spin_ns = SPIN_NS
        prev_start = 0
        while self.exit_request is None:
            # "fast" runs unpaced while a run is active and idles at real time
            paced = realtime or self.run_id is None
            period_ns = round(self.engine.period_s * 1e9 / speedup) if paced else 0
            if period_ns != grid_ns:  # pacing (re)starts, or the rig's period changed
                grid_ns, t0, k = period_ns, perf(), 0
                spin_ns = min(SPIN_NS, int(SPIN_FRACTION * period_ns))
            if paced:
                deadline = t0 + k * period_ns
                remaining = deadline - perf()
                if remaining > spin_ns:
                    sleep((remaining - spin_ns) * 1e-9)
                while perf() < deadline:
                    pass
            elif ring.room() <= 0:  # fast pace: the recorder is a ring behind; wait for it
                self.waited += 1
                sleep(RECORDER_WAIT_S)
                self._poll_commands()
                self._watchdog(perf())
                self.out.flush()
                continue
            start = perf()
            if prev_start:
                ms = (start - prev_start) * 1e-6
                self.stats.add(ms)
                if self.run_timing is not None:
                    self.run_timing.add(ms)
            prev_start = start
            self._period()
            self._poll_commands()
            self._watchdog(start)
            self._retry_bridge(start)
            self.out.flush()
            if start - self._last_timing_ns >= TIMING_INTERVAL_NS:
                self._last_timing_ns = start
                self._send_timing()
            end = perf()
            self.work.add((end - start) * 1e-6)
            k += 1
            if paced:
                late = end - (t0 + k * period_ns)
                if late > 0:  # this period's work ended after the next deadline
                    self.missed += 1
                    behind = late // period_ns
                    if behind >= CATCH_UP_PERIODS:  # give up catching up, count the lost
                        self.skipped += behind
                        t0 = end - k * period_ns
        reason, status = self.exit_request
        self.safe_exit(reason, status)
        return 0

    def safe_exit(self, reason: str, status: RunStatus) -> None:
        """Abort the active run, step unpaced to the safe state, hand over, exit."""
        engine = self.engine
        if self.run_id is not None and engine.state is EngineState.RUNNING:
            engine.abort(reason, status=status)
            self._forward_events()
        guard = int(SAFE_STOP_GUARD_S / engine.period_s)
        # a bridge's rig moves in real time: its safe stop is paced (a simulation's is not)
        pacer = Pacer(engine.period_s) if self.bridge is not None else None
        while self.run_id is not None and guard > 0:
            if pacer is not None:
                pacer.wait()
            self._period()
            self.out.flush()
            guard -= 1
        self._publish_state()
        if self.run_id is not None:
            reason = (f"{reason}; the safe stop of run {self.run_id} did not finish within "
                      f"{SAFE_STOP_GUARD_S:g} s")
        self._send(Exiting(reason))
        self.out.drain(EXIT_FLUSH_S)


def control_main(ring_name: str, rig: dict | None, pace: str | float, seed_base: int,
                 cmd_conn: Connection, msg_conn: Connection, parent_pid: int,
                 latch: str | None = None, io: str = "sim") -> None:
    """The control process's entry point (run by `ControlProcess.start`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    loop: ControlLoop | None = None

    def on_sigterm(signum, frame) -> None:
        if loop is not None and loop.exit_request is None:
            loop.exit_request = ("control process terminated", RunStatus.ABORTED)
        elif loop is None:
            sys.exit(0)

    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        loop = ControlLoop(ring_name, rig, pace, seed_base, cmd_conn, msg_conn, parent_pid,
                           latch, io)
        code = loop.run()
    except Exception as exc:
        message = traceback.format_exc()
        print(message, file=sys.stderr)
        try:
            if loop is not None:  # still try to leave the rig safe
                loop.safe_exit(f"control process failed: {exc}", RunStatus.FAILED)
            else:
                out = Outbox(msg_conn.fileno())
                out.put(Exiting(f"control process failed: {exc}"))
                out.drain(EXIT_FLUSH_S)
        except Exception:
            pass
        code = 1
    finally:
        if loop is not None:
            loop.ring.close()
            if loop.bridge is not None:
                loop.bridge.close()
    sys.exit(code)
