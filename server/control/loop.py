"""The control process's side: `Engine.step()` every period, paced against absolute
deadlines, rows into the shared-memory ring, messages back to the server.

Each period: wait for the deadline, one period of the run (`run_driver`: `engine.step()`,
the row into the ring, new engine events forwarded, a run's end noticed), then take the
commands that came (`handlers`; so a command's work, e.g. building the engine of a new
run, uses the slack of the period it arrived in rather than delaying a step), flush the
outgoing messages and keep the period statistics (`timing`).

Watchdog: when no command (heartbeats included) arrived for HEARTBEAT_TIMEOUT_S (3 s: a
server that is alive but starved, e.g. by a browser on a 2-core machine, must not stop a
run), the command pipe hit end-of-file or the parent pid changed (a dead server: noticed
within ~0.1 s), the loop aborts the active run (failed, "server heartbeat lost"), steps
until the engine is idle (specimen lifted, disk stopped; unpaced, but paced for a rig
that moves in real time), sends what it can and exits. `Shutdown` and SIGTERM do the
same with status aborted. SIGINT is ignored: the parent decides.

Rig I/O: one rig backend for the life of the process (`--io`: "sim", the default, the
simulated rig in process; a bridge's "udp://HOST:PORT", `server.bridge`), opened for a
session by each run, rig change and recovery (`rig_session`: a run's session restarts a
rig that can reset with the run's seed, so that a run gives the numbers it gives in
process). The loop never asks which backend it holds: what differs is a capability the
backend declares (`controller.rig_backend`). An idle loop whose link is down tries a new
session every second (`rig_session.LINK_RETRY_S`).

Each run's summary keeps the loop's timing over it (`loop_timing`: deadlines missed,
periods skipped, its periods' p50, p99 and worst), so a run on a starved machine says so.

Pace: real time (period T, the rig's sampling period) or a factor f (period T / f), both
with SCHED_FIFO and CPU 1 where allowed, never waiting for anything but the deadline;
"fast" steps unpaced while a run is active (and waits only for the recorder, when the
ring is full: nothing real moves) and idles at real time between runs (an idle rig has
nothing to hurry, and a flat-out idle loop would burn a core and flood the ring).
"""

from __future__ import annotations

import gc
import math
import os
import select
import signal
import sys
import time
import traceback
from multiprocessing.connection import Connection

from tribo.controller import stribeck
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.rig_backend import Capability
from tribo.controller.sim.rig_file import load_rig
from tribo.server.control.backends import make_backend
from tribo.server.control.framing import Outbox
from tribo.server.control.handlers import CommandHandler
from tribo.server.control.messages import Exiting, RefusalCause, Timing
from tribo.server.control.pace import Pacer, parse_pace
from tribo.server.control.rig_session import RigSession
from tribo.server.control.ring import RING_COLUMNS, SampleRing
from tribo.server.control.timing import PeriodStats

HEARTBEAT_TIMEOUT_S = 3.0  # a hung (alive) server; a dead one is seen at once (pipe EOF)
HEARTBEAT_LOST = "server heartbeat lost"
SPIN_NS = 300_000  # sleep until this long before the deadline, then spin (at most)
SPIN_FRACTION = 0.15  # of a shorter period: a busy-wait must not eat a sped-up loop's CPU
TIMING_INTERVAL_NS = 1_000_000_000
CATCH_UP_PERIODS = 50  # further behind than this: re-anchor the deadlines (counted)
MAX_COMMANDS_PER_PERIOD = 32
RECORDER_WAIT_S = 0.0005  # fast pace, ring full: how long to wait before looking again
ANALYSIS_SWITCH_INTERVAL_S = 0.0002  # the GIL's hand-over while the analysis thread works
SAFE_STOP_GUARD_S = 300.0  # simulated seconds the final safe stop may take at most
EXIT_FLUSH_S = 0.5  # how long an exiting child tries to hand over its last messages
FIFO_PRIORITY = 10
CONTROL_CPU = 1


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


class ControlLoop(CommandHandler):
    """The child: the commanded run driver, paced, watched by the heartbeat, and its
    statistics."""

    def __init__(self, ring_name: str, rig: dict | None, pace: str | float, seed_base: int,
                 cmd_conn: Connection, msg_conn: Connection, parent_pid: int,
                 latch: str | None = None, io: str = "sim") -> None:
        factor = parse_pace(pace)
        ring = SampleRing.attach(ring_name)
        if ring.width != len(RING_COLUMNS):
            raise ValueError(f"ring {ring_name!r} has {ring.width} columns, the trace "
                             f"needs {len(RING_COLUMNS)}")
        rig_config = load_rig(rig)
        session = RigSession(make_backend(io, rig_config, seed_base), rig_config)
        super().__init__(ring, Outbox(msg_conn.fileno()), session, factor, latch, seed_base)
        self.pace = str(pace)
        self.cmd = cmd_conn
        self._cmd_poller = select.poll()
        self._cmd_poller.register(cmd_conn.fileno(), select.POLLIN | select.POLLHUP)
        self._msg_conn = msg_conn  # keeps the fd open
        self.parent_pid = parent_pid
        # who forked this process: the server itself ("spawn") or its forkserver, which exits
        # when the server does; either way a new parent means the server is gone (a dead
        # server is also seen as the command pipe's end)
        self.started_by = os.getppid()
        self.last_command_ns = time.perf_counter_ns()
        self.waited = 0
        self.stats = PeriodStats()
        self.work = PeriodStats()
        self.fifo = False
        self.cpu: int | None = None
        self._last_timing_ns = 0

    def _send_timing(self) -> None:
        p50, p99, mx = self.stats.figures()
        _, work_p99, work_max = self.work.figures()
        self.out.put(Timing(
            p50_ms=_ms(p50), p99_ms=_ms(p99), max_ms=_ms(mx), work_p99_ms=_ms(work_p99),
            work_max_ms=_ms(work_max), window=min(self.stats.n, self.stats.window),
            periods=self.periods, missed=self.missed, skipped=self.skipped,
            waited=self.waited, fifo=self.fifo, cpu=self.cpu, pace=self.pace,
            dropped_messages=self.out.dropped,
            # the rig I/O as the Rig tab shows it; `answering` False while the readings
            # repeat old ones (a link down, an io_timeout): the dashboard dims them then
            io=self.session.backend.link_stats()), droppable=True)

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

    def _retry_link(self, now_ns: int) -> None:
        """Idle with the link down: a new session now and then (`RigSession.retry`), on
        which an idle engine of its own (the old one's trip stays with it)."""
        if self.run_id is None and self.session.retry(now_ns):
            self._idle_engine(self.engine.rig)

    # --- watchdog ----------------------------------------------------------------------
    def _lost(self) -> None:
        if self.exit_request is None or self.exit_request[0] != HEARTBEAT_LOST:
            self.exit_request = (HEARTBEAT_LOST, RunStatus.FAILED)

    def _watchdog(self, now_ns: int) -> None:
        if (now_ns - self.last_command_ns > HEARTBEAT_TIMEOUT_S * 1e9
                or os.getppid() != self.started_by):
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
            self._retry_link(start)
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
        """Abort the active run, step to the safe state, hand over, exit."""
        engine = self.engine
        if self.run_id is not None and engine.state is EngineState.RUNNING:
            engine.abort(reason, status=status)
            self._forward_events()
        guard = int(SAFE_STOP_GUARD_S / engine.period_s)
        # a rig that moves in real time: its safe stop is paced (a simulation's is not)
        pacer = (Pacer(engine.period_s)
                 if Capability.REAL_TIME in self.session.backend.capabilities else None)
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
            loop.session.backend.close()
    sys.exit(code)
