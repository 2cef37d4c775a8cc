"""The control host: the control process and its ring, as the console hosts them.

It spawns the control process (on the CPUs the server had before it left CONTROL_CPU, so
that the child may claim it), waits for it to run its loop, and replaces one that exited
unasked (its heartbeat was lost, it crashed or was killed) at most once per
RESTART_BACKOFF_S, latched if the console was; the exit itself is booked once, by the
caller's `book_exit` (what the process left: its run, the queue) and here (why it exited,
the requests it will never answer). Commands that are answered (`ask`) wait for the
control process's `Reply` or `Refused`, matched by their request id.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from tribo.controller.lifecycle import ConsoleEventKind
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.console.cpus import leave_control_cpu, thread_cpus
from tribo.server.console.errors import ConflictError
from tribo.server.console.state import ConsoleState, now
from tribo.server.control.commands import Command, EmergencyStop
from tribo.server.control.messages import Refused, Reply
from tribo.server.control.pace import parse_pace
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import IDLE_RUN_ID, SampleRing
from tribo.server.storage import Store

log = logging.getLogger("tribo.console")

RESTART_BACKOFF_S = 5.0  # a control process that keeps exiting is restarted this often
REPLY_TIMEOUT_S = 5.0  # how long a caller waits for the control process's answer
FIRST_START_TIMEOUT_S = 300.0
"""How long the console's start waits for its first control process to run its loop: a
fresh install compiles the numba kernels then (about half a minute on an idle 2-core
machine, minutes on a loaded one; later starts load them from the cache). A child that
dies is seen at once, whatever the timeout."""
RESTART_TIMEOUT_S = 60.0
"""How long a replacement control process has to come up (the kernels are compiled by
then); the supervisor tries again after the back-off."""


class Request:
    """A command waiting for the control process's `Reply` or `Refused`; `payload` is what
    the answer applies (the new rig, the latch generation a reset was asked in)."""

    def __init__(self, request_id: int, command: str, payload: Any = None) -> None:
        self.id = request_id
        self.command = command
        self.payload = payload
        self.answer: Reply | Refused | None = None
        self._done = threading.Event()

    def resolve(self, answer: Reply | Refused | None) -> None:
        self.answer = answer
        self._done.set()

    def wait(self) -> Reply | Refused | None:
        """The answer, or None after REPLY_TIMEOUT_S (or an exit) without one."""
        self._done.wait(REPLY_TIMEOUT_S)
        return self.answer


def unanswered(see: str) -> ConflictError:
    """The 409 of a request the control process did not answer in time; `see`: where the
    caller finds out whether it took effect after all."""
    return ConflictError(f"the control process did not answer in {REPLY_TIMEOUT_S:g} s (it "
                         f"may be restarting); the change may still take effect: see {see}")


def check_answer(answer: Reply | Refused | None) -> Reply:
    """The reply; the refusal, or the silence, as a 409. A request not answered in time
    stays registered: a late answer still takes effect (a rig change is then applied)."""
    if answer is None:
        raise unanswered("GET /api/rig")
    if isinstance(answer, Refused):
        raise ConflictError(answer.message)
    return answer


class ControlHost:
    """Owns the control process and the ring; `rig` says which rig a new process runs."""

    def __init__(self, state: ConsoleState, store: Store, pace: str | float, io: str,
                 rig: Callable[[], RigConfig], stopping: threading.Event) -> None:
        self.state = state
        self.store = store
        self.pace = pace
        self.io = io  # the control process's rig I/O: "sim" or a bridge's udp:// URL
        self._rig = rig
        self._stopping = stopping  # the console is stopping: a restart gives up
        self.ring: SampleRing | None = None
        self.control: ControlProcess | None = None
        self.restarts = 0
        self.last_exit: dict[str, Any] | None = None  # reason, exitcode, at
        self.exit_reason: str | None = None  # the control process's last word (Exiting)
        self._requests: dict[int, Request] = {}
        self._last_restart = -math.inf
        self._exit_handled: ControlProcess | None = None  # whose exit was booked
        self._cpus: set[int] | None = None  # the process's CPUs before leaving CONTROL_CPU

    # --- life cycle ---------------------------------------------------------------------
    def open_ring(self) -> SampleRing:
        self.ring = SampleRing()
        return self.ring

    def start(self) -> None:
        """The first control process, on the ring (`open_ring`), running its loop; the
        server's threads then leave its CPU (paced: the loop has a CPU of its own)."""
        self.control = self._spawn()
        if not self._wait_ready(self.control, FIRST_START_TIMEOUT_S):
            raise RuntimeError("the control process did not come up within "
                               f"{FIRST_START_TIMEOUT_S:g} s")
        if parse_pace(self.pace) is not None:
            self._cpus = leave_control_cpu()

    def stop(self) -> None:
        if self.control is not None:
            self.control.stop()
        if self.ring is not None:
            self.ring.close()
            self.ring.unlink()

    def alive(self) -> bool:
        control = self.control
        return control is not None and control.is_alive()

    def latest_sample(self) -> dict[str, Any] | None:
        """The newest ring row: seq and run_id as integers (run_id None while idle)."""
        row = self.ring.latest() if self.ring is not None else None
        if row is None:
            return None
        values = row.tolist()
        run_id = int(values[1])
        sample: dict[str, Any] = {"seq": int(values[0]),
                                  "run_id": None if run_id == IDLE_RUN_ID else run_id}
        sample.update(zip(TRACE_COLUMNS, values[2:], strict=True))
        sample["step"] = int(sample["step"])
        return sample

    # --- requests and replies ------------------------------------------------------------
    def ask(self, make: Callable[[int], Command], payload: Any = None) -> Request:
        """Send a command that is answered, made by `make` from its request id; with the
        console's lock held. 409 if the control process is not running."""
        control = self.control
        request_id = control.next_request_id()
        cmd = make(request_id)
        request = Request(request_id, type(cmd).__name__, payload)
        self._requests[request.id] = request
        try:
            control.send(cmd)
        except RuntimeError:
            del self._requests[request.id]
            raise ConflictError("the control process is not running (it is being "
                                "restarted): try again in a few seconds") from None
        return request

    def answered(self, request_id: int | None) -> Request | None:
        """The request an answer is for, no longer waiting (None: unknown, or given up)."""
        return self._requests.pop(request_id, None)

    def asking(self, command: str) -> bool:
        """Whether a `command` (its class name) waits for its answer."""
        return any(r.command == command for r in self._requests.values())

    # --- a control process that exited -----------------------------------------------
    def restart(self, book_exit: Callable[[ControlProcess], None]) -> bool:
        """Replace a control process that has exited: its exit is booked at once
        (`book_exit`, once per process), a new one is spawned at most once per
        RESTART_BACKOFF_S. Returns whether a new one runs."""
        old = self.control
        if self._exit_handled is not old:
            book_exit(old)  # raises before it counts: tried again at the next tick
            self._exit_handled = old
        moment = time.monotonic()
        if moment - self._last_restart < RESTART_BACKOFF_S:
            return False
        self._last_restart = moment
        old.stop(timeout=1.0)  # reaped, pipes closed
        new = self._spawn()
        ready = self._wait_ready(new, RESTART_TIMEOUT_S)
        with self.state.lock:
            if not ready or self._stopping.is_set():
                new.stop(timeout=1.0)  # dead: the loop tries again after the back-off
                if not self._stopping.is_set():
                    log.error("the new control process did not come up: trying again")
                return False
            self.control = new
            self.restarts += 1
            self.state.changed()
            if self.state.latched is not None and new.latch is None:  # latched meanwhile
                new.send(EmergencyStop())
        self.store.add_console_event(ConsoleEventKind.CONTROL_RESTART,
                                     f"control process restarted (pid {new.pid})",
                                     data={"restarts": self.restarts})
        return True

    def exited(self, old: ControlProcess) -> str:
        """Book `old`'s exit (with the console's lock held): why it exited, and the
        requests it will never answer (their callers get None at once). The reason."""
        code = old.exitcode
        reason = self.exit_reason or (f"killed by signal {-code}" if code is not None
                                      and code < 0 else f"exit code {code}")
        self.last_exit = {"reason": reason, "exitcode": code, "at": now()}
        self.exit_reason = None
        log.error("the control process exited (%s): restarting it", reason)
        for request in self._requests.values():
            request.resolve(None)
        self._requests.clear()
        return reason

    def _spawn(self) -> ControlProcess:
        """A control process on the ring, spawned on the CPUs the server had before it left
        CONTROL_CPU (a child inherits the spawning thread's), so it can claim that CPU."""
        latched = self.state.latched
        control = ControlProcess(self.ring.name, self._rig().model_dump(mode="json"),
                                 self.pace, latch=latched.reason if latched else None,
                                 io=self.io)
        with thread_cpus(self._cpus):
            control.start()
        return control

    def _wait_ready(self, control: ControlProcess, timeout_s: float) -> bool:
        """Whether `control` runs its loop within `timeout_s`; gives up at a stop."""
        deadline = time.monotonic() + timeout_s
        while (control.is_alive() and not self._stopping.is_set()
               and time.monotonic() < deadline):
            if control.wait_ready(timeout=0.5):
                return True
        return False
