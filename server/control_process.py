"""The control loop in its own process: `Engine.step()` every period, paced against
absolute deadlines, rows into the shared-memory ring, events back to the server.

Parent side: `ControlProcess(ring_name, rig, pace)` starts the child (multiprocessing
"spawn"), sends commands (small frozen dataclasses, pickled over a `multiprocessing.Pipe`),
sends a `Heartbeat` every 0.2 s from a daemon thread, and collects the child's messages
with `poll_messages()` (never blocks).

Child side: `control_main(...)`. Each period: wait for the deadline, `engine.step()`, write
the row to the ring, forward new engine events, notice a run's end, then poll the command
pipe and handle what came (so a command's work, e.g. building the engine of a new run,
uses the slack of the period it arrived in rather than delaying a step), flush the
outgoing messages and keep the period statistics.

Messages go back over a second pipe in length-prefixed pickle frames written with
non-blocking `os.write`: the child never blocks on a parent that does not read. What the
pipe does not take waits in the child's outbox; `timing` messages are dropped while
anything is waiting, every other message (events, run_ended) is kept until sent.

Watchdog: when no command (heartbeats included) arrived for HEARTBEAT_TIMEOUT_S (3 s: a
server that is alive but starved, e.g. by a browser on a 2-core machine, must not stop a
run), the command pipe hit end-of-file or the parent pid changed (a dead server: noticed
within ~0.1 s), the child aborts the active run
(status "failed", reason "server heartbeat lost"), steps unpaced until the engine is idle
(specimen lifted, disk stopped), sends what it can and exits. `Shutdown` and SIGTERM do the
same with status "aborted". SIGINT is ignored in the child: the parent decides.

Pace: "realtime" (period T = the rig's sampling period, 2 ms), a factor f (period T / f),
both with SCHED_FIFO and CPU 1 where allowed; "fast" steps unpaced while a run is active
(commands still polled every period) and idles at real time between runs (an idle rig has
nothing to hurry, and a flat-out idle loop would burn a core and flood the ring).

Messages (dicts; floats that are NaN come as None):
  {"type": "state", "state": "idle"|"running"|"stopping", "run_id": int|None,
   "step": int|None}                          on every change, and once when the loop starts
  {"type": "run_started", "run_id", "tuning": {...}}
  {"type": "event", "run_id", "t_s", "kind", "step", "message"[, "data"]}
  {"type": "run_ended", "run_id", "status", "reason", "summary": engine.summary(),
   "profile": DiskProfile dict|None, "stribeck": last StribeckCurve dict|None,
   "truth": the simulated plant's hidden state at the end (PlantTruth fields)}
  {"type": "timing", "p50_ms", "p99_ms", "max_ms", "missed", "periods", "fifo", "pace",
   "window", "work_p99_ms", "work_max_ms", "skipped", "cpu", "dropped_messages"}
                                              about once a second (may be dropped)
  {"type": "error", "message"[, "command", "run_id", "errors", "busy"]}   a refused command
                                              (busy: a StartRun refused only because a run
                                              is still active; it may be sent again)
  {"type": "rig_set"}                         SetRig took effect
  {"type": "exiting", "reason"}               the child's last message
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import pickle
import select
import signal
import struct
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from controller.recipe import load_rig
from server.json_ready import json_ready

__all__ = [
    "Abort",
    "COMMANDS",
    "ControlProcess",
    "EmergencyStop",
    "Heartbeat",
    "HEARTBEAT_INTERVAL_S",
    "HEARTBEAT_TIMEOUT_S",
    "SetRig",
    "Shutdown",
    "StartRun",
    "control_main",
    "parse_pace",
]

HEARTBEAT_INTERVAL_S = 0.2
HEARTBEAT_TIMEOUT_S = 3.0  # a hung (alive) server; a dead one is seen at once (pipe EOF)
HEARTBEAT_LOST = "server heartbeat lost"
SPIN_NS = 300_000  # sleep until this long before the deadline, then spin
STATS_WINDOW = 5000  # periods in the rolling statistics (10 s at 500 Hz)
TIMING_INTERVAL_NS = 1_000_000_000
CATCH_UP_PERIODS = 50  # further behind than this: re-anchor the deadlines (counted)
MAX_COMMANDS_PER_PERIOD = 32
SAFE_STOP_GUARD_S = 300.0  # simulated seconds the final safe stop may take at most
EXIT_FLUSH_S = 0.5  # how long an exiting child tries to hand over its last messages
FIFO_PRIORITY = 10
CONTROL_CPU = 1
PIPE_BYTES = 1 << 20  # asked for the message pipe (F_SETPIPE_SZ), best effort
_F_SETPIPE_SZ = 1031
_FRAME = struct.Struct("<I")


# --------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class StartRun:
    """Run `recipe` (a recipe dict) on `rig` (a rig dict) with noise `seed`; `profile` is a
    stored disk profile (`DiskProfile.as_dict()`) or None. run_id >= 0."""

    run_id: int
    recipe: dict
    rig: dict
    seed: int
    profile: dict | None = None


@dataclass(frozen=True)
class Abort:
    """Abort the active run (run_id None: whichever is active) into the safe stop."""

    run_id: int | None
    reason: str = "aborted by the operator"


@dataclass(frozen=True)
class EmergencyStop:
    """Abort the active run at once (status "aborted", reason "emergency stop")."""


@dataclass(frozen=True)
class SetRig:
    """Replace the idle rig (refused with an error message while a run is active)."""

    rig: dict


@dataclass(frozen=True)
class Heartbeat:
    """The server is alive (any command counts as one)."""


@dataclass(frozen=True)
class Shutdown:
    """Leave the safe state and exit."""


COMMANDS = (StartRun, Abort, EmergencyStop, SetRig, Heartbeat, Shutdown)


def parse_pace(pace: str | float) -> float | None:
    """Wall-clock speed-up of the loop: "realtime" -> 1.0, "fast" -> None (unpaced), a
    number or numeric string f > 0 -> f (the period lasts T / f of wall time)."""
    if isinstance(pace, str):
        if pace == "realtime":
            return 1.0
        if pace == "fast":
            return None
        try:
            factor = float(pace)
        except ValueError:
            raise ValueError(f"pace must be 'realtime', 'fast' or a factor, got {pace!r}") from None
    elif isinstance(pace, (int, float)) and not isinstance(pace, bool):
        factor = float(pace)
    else:
        raise ValueError(f"pace must be 'realtime', 'fast' or a factor, got {pace!r}")
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"a pace factor must be a positive number, got {pace!r}")
    return factor


# --------------------------------------------------------------------------- framing


def _encode(msg: dict) -> bytes:
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    return _FRAME.pack(len(data)) + data


def _grow_pipe(fd: int) -> None:
    """Ask for a 1 MiB pipe buffer (best effort: the default 64 KiB does too)."""
    try:
        import fcntl

        fcntl.fcntl(fd, _F_SETPIPE_SZ, PIPE_BYTES)
    except (ImportError, OSError):
        pass


class _Outbox:
    """Child side of the message pipe: frames wait here until the pipe takes them."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        os.set_blocking(fd, False)
        _grow_pipe(fd)
        self.pending = bytearray()
        self.dropped = 0
        self.broken = False

    def put(self, msg: dict, droppable: bool = False) -> None:
        if self.broken:
            return
        if droppable:
            self.flush()
            if self.pending:  # the pipe would block: drop rather than queue
                self.dropped += 1
                return
        self.pending += _encode(msg)

    def flush(self) -> None:
        if not self.pending or self.broken:
            return
        try:
            n = os.write(self.fd, self.pending)
        except BlockingIOError:
            return
        except OSError:  # the parent closed its end or is gone
            self.broken = True
            self.pending.clear()
            return
        del self.pending[:n]

    def drain(self, timeout_s: float) -> None:
        """Keep handing the waiting frames over for up to `timeout_s` (at exit)."""
        end = time.monotonic() + timeout_s
        while self.pending and not self.broken and time.monotonic() < end:
            self.flush()
            if self.pending:
                time.sleep(0.002)


class _Inbox:
    """Parent side of the message pipe: non-blocking reads, frames reassembled."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.fd = conn.fileno()
        os.set_blocking(self.fd, False)
        self.buf = bytearray()
        self.eof = False

    def read(self) -> list[dict]:
        while not self.eof:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            except OSError:
                self.eof = True
                break
            if not chunk:
                self.eof = True
                break
            self.buf += chunk
        out = []
        buf = self.buf
        pos = 0
        while len(buf) - pos >= _FRAME.size:
            (n,) = _FRAME.unpack_from(buf, pos)
            if len(buf) - pos - _FRAME.size < n:
                break
            start = pos + _FRAME.size
            out.append(pickle.loads(buf[start:start + n]))
            pos = start + n
        if pos:
            del buf[:pos]
        return out


# --------------------------------------------------------------------------- child


class _PeriodStats:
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


def _realtime_setup(paced: bool) -> tuple[bool, int | None]:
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


class _ControlLoop:
    def __init__(self, ring_name: str, rig: dict | None, pace: str | float, seed_base: int,
                 cmd_conn: Connection, msg_conn: Connection, parent_pid: int) -> None:
        from controller.engine import Engine
        from server.ring import IDLE_RUN_ID, RING_COLUMNS, SampleRing

        self._Engine = Engine
        self.idle_run_id = float(IDLE_RUN_ID)
        self.factor = parse_pace(pace)
        self.pace = pace
        self.seed_base = seed_base
        self.cmd = cmd_conn
        self._cmd_poller = select.poll()
        self._cmd_poller.register(cmd_conn.fileno(), select.POLLIN | select.POLLHUP)
        self.out = _Outbox(msg_conn.fileno())
        self._msg_conn = msg_conn  # keeps the fd open
        self.parent_pid = parent_pid
        self.ring = SampleRing.attach(ring_name)
        if self.ring.width != len(RING_COLUMNS):
            raise ValueError(f"ring {ring_name!r} has {self.ring.width} columns, the trace "
                             f"needs {len(RING_COLUMNS)}")
        self.engine = Engine(load_rig(rig), seed=seed_base)
        self.run_id: int | None = None
        self._row_run_id = self.idle_run_id
        self._events_sent = 0
        self._state_key: tuple | None = None
        self.exit_request: tuple[str, str] | None = None  # (reason, status)
        self.last_command_ns = time.perf_counter_ns()
        self.periods = 0
        self.missed = 0
        self.skipped = 0
        self.stats = _PeriodStats()
        self.work = _PeriodStats()
        self.fifo = False
        self.cpu: int | None = None
        self._last_timing_ns = 0

    # --- messages ----------------------------------------------------------------------
    def _error(self, message: str, **extra: Any) -> None:
        self.out.put({"type": "error", "message": message, **extra})

    def _forward_events(self) -> None:
        events = self.engine.events
        if len(events) > self._events_sent:
            for event in events[self._events_sent:]:
                self.out.put({"type": "event", "run_id": self.run_id,
                              **json_ready(event.as_dict())})
            self._events_sent = len(events)

    def _publish_state(self, force: bool = False) -> None:
        engine = self.engine
        state = engine.state
        key = (state, self.run_id, engine.step_index if state != "idle" else None)
        if force or key != self._state_key:
            self._state_key = key
            self.out.put({"type": "state", "state": key[0], "run_id": key[1], "step": key[2]})

    def _send_timing(self) -> None:
        p50, p99, mx = self.stats.figures()
        _, work_p99, work_max = self.work.figures()
        self.out.put(json_ready({
            "type": "timing", "p50_ms": p50, "p99_ms": p99, "max_ms": mx,
            "missed": self.missed, "periods": self.periods, "fifo": self.fifo,
            "pace": self.pace, "window": min(self.stats.n, self.stats.window),
            "work_p99_ms": work_p99, "work_max_ms": work_max, "skipped": self.skipped,
            "cpu": self.cpu, "dropped_messages": self.out.dropped,
        }), droppable=True)

    # --- the period --------------------------------------------------------------------
    def _period(self) -> None:
        engine = self.engine
        row = engine.step()
        self.ring.write((self._row_run_id, *row))
        self.periods += 1
        if self.run_id is not None:
            self._forward_events()
            if engine.state == "idle":
                self._end_run()
        self._publish_state()

    def _end_run(self) -> None:
        engine = self.engine
        ctx = engine.ctx
        truth = engine.plant.truth()
        self.out.put(json_ready({
            "type": "run_ended", "run_id": self.run_id, "status": engine.status,
            "reason": engine.reason, "summary": engine.summary(),
            "profile": ctx.profile.as_dict() if ctx.profile is not None else None,
            "stribeck": ctx.stribeck[-1].as_dict() if ctx.stribeck else None,
            "truth": dataclasses.asdict(truth),
        }))
        self.run_id = None
        self._row_run_id = self.idle_run_id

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
                self._error(f"{type(cmd).__name__} failed: {exc}",
                            command=type(cmd).__name__, run_id=getattr(cmd, "run_id", None))

    def _handle(self, cmd: object) -> None:
        if isinstance(cmd, Heartbeat):
            return
        if isinstance(cmd, StartRun):
            self._start_run(cmd)
        elif isinstance(cmd, Abort):
            if self.run_id is None:
                self._error("no active run to abort", command="Abort", run_id=cmd.run_id)
            elif cmd.run_id is not None and cmd.run_id != self.run_id:
                self._error(f"run {cmd.run_id} is not the active run ({self.run_id})",
                            command="Abort", run_id=cmd.run_id)
            else:
                self.engine.abort(cmd.reason or "aborted by the operator", status="aborted")
                self._forward_events()
        elif isinstance(cmd, EmergencyStop):
            if self.run_id is not None:
                self.engine.abort("emergency stop", status="aborted")
                self._forward_events()
        elif isinstance(cmd, SetRig):
            if self.run_id is not None or self.engine.state != "idle":
                self._error(f"the rig cannot change while run {self.run_id} is "
                            f"{self.engine.state}", command="SetRig")
                return
            rig = load_rig(cmd.rig)
            self.engine = self._Engine(rig, seed=self.seed_base)
            self._events_sent = len(self.engine.events)
            self.out.put({"type": "rig_set"})
        elif isinstance(cmd, Shutdown):
            self.exit_request = ("control process shut down", "aborted")
        else:
            self._error(f"unknown command {type(cmd).__name__}")
        self._publish_state()

    def _start_run(self, cmd: StartRun) -> None:
        from controller.feedforward import DiskProfile
        from controller.recipe import RecipeError, RigConfigError, validate_recipe

        if self.run_id is not None or self.engine.state != "idle":
            self._error(f"run {self.run_id} is {self.engine.state}; one run at a time",
                        command="StartRun", run_id=cmd.run_id, busy=True)
            return
        if not isinstance(cmd.run_id, int) or cmd.run_id < 0:
            self._error(f"run_id must be an integer >= 0, got {cmd.run_id!r}",
                        command="StartRun", run_id=cmd.run_id)
            return
        try:
            rig = load_rig(cmd.rig)
            profile = DiskProfile.from_dict(cmd.profile) if cmd.profile else None
            recipe = validate_recipe(cmd.recipe, rig, profile_available=profile is not None)
        except (RecipeError, RigConfigError) as exc:
            self._error(f"run {cmd.run_id} refused: {exc}", command="StartRun",
                        run_id=cmd.run_id, errors=exc.errors)
            return
        except (KeyError, TypeError, ValueError) as exc:
            self._error(f"run {cmd.run_id} refused: bad profile: {exc}", command="StartRun",
                        run_id=cmd.run_id)
            return
        engine = self._Engine(rig, seed=cmd.seed, profile=profile)
        engine.start(recipe)
        self.engine = engine
        self.run_id = cmd.run_id
        self._row_run_id = float(cmd.run_id)
        self._events_sent = 0
        self.out.put({"type": "run_started", "run_id": cmd.run_id,
                      "tuning": json_ready(engine.tuning.as_dict())})
        self._forward_events()

    # --- watchdog ----------------------------------------------------------------------
    def _lost(self) -> None:
        if self.exit_request is None or self.exit_request[0] != HEARTBEAT_LOST:
            self.exit_request = (HEARTBEAT_LOST, "failed")

    def _watchdog(self, now_ns: int) -> None:
        if (now_ns - self.last_command_ns > HEARTBEAT_TIMEOUT_S * 1e9
                or os.getppid() != self.parent_pid):
            self._lost()

    # --- main loop ---------------------------------------------------------------------
    def run(self) -> int:
        realtime = self.factor is not None
        speedup = self.factor if realtime else 1.0
        self.fifo, self.cpu = _realtime_setup(realtime)
        self.engine.step()  # warm-up: the numba kernels are loaded before the first deadline
        gc.collect()
        gc.freeze()  # modules and set-up objects out of the collector's scans
        self._publish_state(force=True)
        self.out.flush()
        perf = time.perf_counter_ns
        sleep = time.sleep
        t0 = perf()
        self.last_command_ns = t0
        self._last_timing_ns = t0
        k = 0
        grid_ns = 0  # the period of the deadline grid t0 + k * grid_ns; 0: unpaced
        prev_start = 0
        while self.exit_request is None:
            # "fast" runs unpaced while a run is active and idles at real time
            paced = realtime or self.run_id is None
            period_ns = round(self.engine.period_s * 1e9 / speedup) if paced else 0
            if period_ns != grid_ns:  # pacing (re)starts, or the rig's period changed
                grid_ns, t0, k = period_ns, perf(), 0
            if paced:
                deadline = t0 + k * period_ns
                remaining = deadline - perf()
                if remaining > SPIN_NS:
                    sleep((remaining - SPIN_NS) * 1e-9)
                while perf() < deadline:
                    pass
            start = perf()
            if prev_start:
                self.stats.add((start - prev_start) * 1e-6)
            prev_start = start
            self._period()
            self._poll_commands()
            self._watchdog(start)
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
        self._safe_exit(reason, status)
        return 0

    def _safe_exit(self, reason: str, status: str) -> None:
        """Abort the active run, step unpaced to the safe state, hand over, exit."""
        engine = self.engine
        if self.run_id is not None and engine.state == "running":
            engine.abort(reason, status=status)
            self._forward_events()
        guard = int(SAFE_STOP_GUARD_S / engine.period_s)
        while self.run_id is not None and guard > 0:
            self._period()
            self.out.flush()
            guard -= 1
        if self.run_id is not None:
            self._error(f"the safe stop of run {self.run_id} did not finish within "
                        f"{SAFE_STOP_GUARD_S:g} s")
        self._publish_state()
        self.out.put({"type": "exiting", "reason": reason})
        self.out.drain(EXIT_FLUSH_S)


def control_main(ring_name: str, rig: dict | None, pace: str | float, seed_base: int,
                 cmd_conn: Connection, msg_conn: Connection, parent_pid: int) -> None:
    """The control process's entry point (run by `ControlProcess.start`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    loop: _ControlLoop | None = None

    def on_sigterm(signum, frame) -> None:
        if loop is not None and loop.exit_request is None:
            loop.exit_request = ("control process terminated", "aborted")
        elif loop is None:
            sys.exit(0)

    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        loop = _ControlLoop(ring_name, rig, pace, seed_base, cmd_conn, msg_conn, parent_pid)
        code = loop.run()
    except Exception as exc:
        message = traceback.format_exc()
        try:
            out = loop.out if loop is not None else _Outbox(msg_conn.fileno())
            out.put({"type": "error", "message": f"control process failed:\n{message}"})
            if loop is not None:  # still try to leave the rig safe
                loop._safe_exit(f"control process failed: {exc}", "failed")
            out.drain(EXIT_FLUSH_S)
        except Exception:
            pass
        print(message, file=sys.stderr)
        code = 1
    finally:
        if loop is not None:
            loop.ring.close()
    sys.exit(code)


# --------------------------------------------------------------------------- parent


class ControlProcess:
    """Parent-side handle of the control process.

    `ring_name`: a `SampleRing` the caller created; `rig`: rig dict for the idle rig
    (None: default rig); `pace`: "realtime", "fast" or a speed-up factor; `seed_base`: the
    idle engine's noise seed (each run brings its own)."""

    def __init__(self, ring_name: str, rig: dict | None = None,
                 pace: str | float = "realtime", seed_base: int = 0) -> None:
        load_rig(rig)  # refuse a bad rig here, not in the child
        parse_pace(pace)
        self.ring_name = ring_name
        self.rig = rig
        self.pace = pace
        self.seed_base = seed_base
        self._proc = None
        self._cmd: Connection | None = None
        self._inbox: _Inbox | None = None
        self._pending: list[dict] = []
        self._lock = threading.Lock()
        self._hb_stop = threading.Event()
        self._hb_paused = threading.Event()
        self._hb_thread: threading.Thread | None = None
        self._ready = False

    # --- lifetime ----------------------------------------------------------------------
    def start(self) -> None:
        """Spawn the control process and start the heartbeat (returns at once; see
        `wait_ready`)."""
        if self._proc is not None:
            raise RuntimeError("the control process was already started")
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        cmd_r, cmd_w = ctx.Pipe(duplex=False)
        msg_r, msg_w = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=control_main, name="tribo-control", daemon=True,
            args=(self.ring_name, self.rig, self.pace, self.seed_base, cmd_r, msg_w,
                  os.getpid()),
        )
        self._proc.start()
        cmd_r.close()
        msg_w.close()
        _grow_pipe(cmd_w.fileno())  # a StartRun with a stored profile is ~30 kB
        self._cmd = cmd_w
        self._inbox = _Inbox(msg_r)
        self._hb_thread = threading.Thread(target=self._heartbeat, name="tribo-heartbeat",
                                           daemon=True)
        self._hb_thread.start()

    def wait_ready(self, timeout: float = 30.0) -> bool:
        """Wait until the child runs its loop (its first state message); messages read
        meanwhile stay for `poll_messages`."""
        end = time.monotonic() + timeout
        while not self._ready:
            self._read()
            if self._ready:
                break
            if time.monotonic() > end or not self.is_alive():
                return self._ready
            time.sleep(0.01)
        return True

    def stop(self, timeout: float = 5.0) -> int | None:
        """Shut the child down cleanly (safe state first); terminate/kill it if it does not
        exit within `timeout`. Messages read meanwhile stay for `poll_messages`. Returns the
        exit code."""
        proc = self._proc
        if proc is None:
            return None
        self._hb_stop.set()
        try:
            self._send(Shutdown())
        except OSError:
            pass
        end = time.monotonic() + timeout
        while proc.is_alive() and time.monotonic() < end:
            self._read()
            proc.join(0.01)
        self._read()
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
        self._read()
        if self._hb_thread is not None:
            self._hb_thread.join(1.0)
        with self._lock:
            if self._cmd is not None:
                self._cmd.close()
                self._cmd = None
        if self._inbox is not None:
            self._inbox.conn.close()
            self._inbox.eof = True
        return proc.exitcode

    def is_alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    @property
    def exitcode(self) -> int | None:
        return self._proc.exitcode if self._proc is not None else None

    # --- commands and messages ---------------------------------------------------------
    def send(self, cmd: object) -> None:
        """Send one command (one of COMMANDS). Raises RuntimeError when the control process
        is not running."""
        if not isinstance(cmd, COMMANDS):
            raise TypeError(f"not a control command: {cmd!r}")
        if self._proc is None:
            raise RuntimeError("the control process was not started")
        try:
            self._send(cmd)
        except OSError as exc:
            raise RuntimeError(f"the control process is not running ({exc})") from None

    def poll_messages(self) -> list[dict]:
        """The child's messages received since the last call, oldest first (never
        blocks)."""
        self._read()
        out, self._pending = self._pending, []
        return out

    def wait_for(self, predicate: Callable[[dict], bool], timeout: float) -> dict | None:
        """Poll until a message satisfies `predicate`; it and the messages before it are
        consumed, the rest stay. None on timeout."""
        end = time.monotonic() + timeout
        while True:
            self._read()
            for i, msg in enumerate(self._pending):
                if predicate(msg):
                    del self._pending[:i + 1]
                    return msg
            if time.monotonic() > end:
                return None
            time.sleep(0.005)

    def pause_heartbeat(self) -> None:
        """Stop sending heartbeats (tests: the child must then safe-stop and exit)."""
        self._hb_paused.set()

    def resume_heartbeat(self) -> None:
        self._hb_paused.clear()

    # --- internals ---------------------------------------------------------------------
    def _send(self, cmd: object) -> None:
        with self._lock:
            if self._cmd is None:
                raise BrokenPipeError("the command pipe is closed")
            self._cmd.send(cmd)

    def _read(self) -> None:
        if self._inbox is None:
            return
        msgs = self._inbox.read()
        if msgs:
            if not self._ready and any(m.get("type") == "state" for m in msgs):
                self._ready = True
            self._pending.extend(msgs)

    def _heartbeat(self) -> None:
        while not self._hb_stop.wait(HEARTBEAT_INTERVAL_S):
            if self._hb_paused.is_set():
                continue
            try:
                self._send(Heartbeat())
            except OSError:
                return
