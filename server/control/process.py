"""The server's handle of the control process: start it, send commands, read messages.

`ControlProcess(ring_name, rig, pace)` starts the child (forked by a forkserver that loaded
its modules once; "spawn" where there is none), sends
commands (pickled over a `multiprocessing.Pipe`), sends a `Heartbeat` every 0.2 s from a
daemon thread, and collects the child's messages with `poll_messages()` (never blocks) or
`wait_readable()` (blocks until a message may be there, for a supervisor that wants to act
on a reply at once).
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection

from tribo.controller.sim.rig_file import load_rig
from tribo.server.bridge.address import parse_io
from tribo.server.control.commands import COMMANDS, Command, Heartbeat, Shutdown
from tribo.server.control.framing import Inbox, grow_pipe
from tribo.server.control.loop import control_main
from tribo.server.control.messages import Message, StateChanged
from tribo.server.control.pace import parse_pace

HEARTBEAT_INTERVAL_S = 0.2
PRELOAD = "tribo.server.control.preload"
"""What the forkserver imports (and runs) once before it forks any control process."""


def _context():
    """Where control processes come from: a forkserver that loaded the loop's modules and
    kernels once (`server.control.preload`), so a replaced control process, or each test's
    console, starts in milliseconds; it forks from a clean single-threaded process, never
    from the server's threads. "spawn" where there is no forkserver (Windows)."""
    # lazy: multiprocessing's machinery only once a control process is started
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # taken when the forkserver starts (once); "__main__": the program's main module (the
    # `tribo` script), which a forked child would otherwise import again each time
    ctx.set_forkserver_preload(["__main__", PRELOAD])
    return ctx


class ControlProcess:
    """Parent-side handle of the control process.

    `ring_name`: a `SampleRing` the caller created; `rig`: rig dict for the idle rig
    (None: default rig); `pace`: "realtime", "fast" or a speed-up factor; `seed_base`: the
    idle engine's noise seed (each run brings its own); `latch`: start with the
    emergency-stop latch held for this reason (a replaced process keeps its predecessor's
    latch); `io`: the rig I/O, "sim" (a simulated rig per run) or a bridge's
    "udp://HOST:PORT[?max_missed=N]" (`server.bridge`): the rig backend the child holds
    for its life (`server.control.backends`)."""

    def __init__(self, ring_name: str, rig: dict | None = None,
                 pace: str | float = "realtime", seed_base: int = 0,
                 latch: str | None = None, io: str = "sim") -> None:
        load_rig(rig)  # refuse a bad rig here, not in the child
        parse_pace(pace)
        parse_io(io)
        self.ring_name = ring_name
        self.rig = rig
        self.pace = pace
        self.seed_base = seed_base
        self.latch = latch
        self.io = io
        self._proc = None
        self._cmd: Connection | None = None
        self._inbox: Inbox | None = None
        self._pending: list[Message] = []
        self._lock = threading.Lock()
        self._request_ids = itertools.count(1)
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
        ctx = _context()
        cmd_r, cmd_w = ctx.Pipe(duplex=False)
        msg_r, msg_w = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=control_main, name="tribo-control", daemon=True,
            args=(self.ring_name, self.rig, self.pace, self.seed_base, cmd_r, msg_w,
                  os.getpid(), self.latch),
            kwargs={"io": self.io},
        )
        self._proc.start()
        cmd_r.close()
        msg_w.close()
        grow_pipe(cmd_w.fileno())  # a StartRun with a stored profile is ~30 kB
        self._cmd = cmd_w
        self._inbox = Inbox(msg_r)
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
            self.wait_readable(0.01)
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
    def next_request_id(self) -> int:
        """A fresh id for a command that is answered (`ResetLatch`, `SetRig`)."""
        return next(self._request_ids)

    def send(self, cmd: Command) -> None:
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

    def poll_messages(self) -> list[Message]:
        """The child's messages received since the last call, oldest first (never
        blocks)."""
        self._read()
        out, self._pending = self._pending, []
        return out

    def wait_readable(self, timeout_s: float) -> bool:
        """Block until the child may have sent something (or `timeout_s` passed)."""
        return bool(self._pending) or self._wait(timeout_s)

    def wait_for(self, predicate: Callable[[Message], bool], timeout: float) -> Message | None:
        """Poll until a message satisfies `predicate`; it and the messages before it are
        consumed, the rest stay. None on timeout."""
        end = time.monotonic() + timeout
        while True:
            self._read()
            for i, msg in enumerate(self._pending):
                if predicate(msg):
                    del self._pending[:i + 1]
                    return msg
            remaining = end - time.monotonic()
            if remaining <= 0:
                return None
            self._wait(min(0.05, remaining))

    def pause_heartbeat(self) -> None:
        """Stop sending heartbeats (tests: the child must then safe-stop and exit)."""
        self._hb_paused.set()

    # --- internals ---------------------------------------------------------------------
    def _send(self, cmd: Command) -> None:
        with self._lock:
            if self._cmd is None:
                raise BrokenPipeError("the command pipe is closed")
            self._cmd.send(cmd)

    def _wait(self, timeout_s: float) -> bool:
        if self._inbox is None:
            time.sleep(timeout_s)
            return False
        return self._inbox.wait(timeout_s)

    def _read(self) -> None:
        if self._inbox is None:
            return
        msgs = self._inbox.read()
        if msgs:
            if not self._ready and any(isinstance(m, StateChanged) for m in msgs):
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
