"""The console's supervisor in the server process: run queue, recorder, live state.

One thread ties the control process, the sample ring and the store together: it drains
the ring into 1 s trace blocks (no sample dropped at 500 Hz: the ring holds two minutes),
turns the control process's messages into run status changes, events and results, and
starts the next queued run whenever the rig is idle. Runs execute one at a time, in order.

A control process that exits unasked (its heartbeat was lost, it crashed or was killed) has
left the rig in its safe state or died with it: at once, the run it had is ended (failed
if it sent no end) and the runs queued then are aborted as by the emergency stop; a new
control process is started on the same ring (at most once per RESTART_BACKOFF_S).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import threading
import time
from datetime import UTC, datetime
from typing import Any

import numpy as np

from controller.config import RigConfig
from controller.engine import TRACE_COLUMNS
from controller.recipe import Recipe, load_rig
from server.control_process import (
    CONTROL_CPU,
    Abort,
    ControlProcess,
    EmergencyStop,
    SetRig,
    StartRun,
)
from server.ring import SampleRing
from server.storage import Store

log = logging.getLogger("tribo.console")

BLOCK_ROWS = 500  # one trace block: 1 s at 2 ms
TICK_S = 0.02
RESTART_BACKOFF_S = 5.0  # a control process that keeps exiting is restarted this often


class ConflictError(RuntimeError):
    """The request conflicts with the console's state (HTTP 409)."""


def rig_key(rig: RigConfig) -> str:
    """Which rig a disk profile belongs to: a hash of its full configuration."""
    text = json.dumps(rig.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _leave_control_cpu() -> None:
    """Keep the server's threads (recorder, streaming, 3D view) off the control loop's CPU
    where the OS allows: they must never delay a period. Children inherit it."""
    try:
        cpus = os.sched_getaffinity(0) - {CONTROL_CPU}
        if cpus:
            os.sched_setaffinity(0, cpus)
    except (AttributeError, OSError):
        pass


@contextlib.contextmanager
def _thread_cpus(cpus: set[int] | None):
    """Run the block on `cpus` (this thread only, as Linux applies it): a process spawned
    inside inherits them, so a restarted control process may still claim CONTROL_CPU."""
    if not cpus:
        yield
        return
    try:
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, cpus)
    except (AttributeError, OSError):
        yield
        return
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def _now() -> str:
    return datetime.now(UTC).isoformat()


class _Recording:
    """The active run's trace rows on their way into 1 s blocks."""

    def __init__(self, run_id: int) -> None:
        self.run_id = run_id
        self.pending: list[np.ndarray] = []
        self.pending_rows = 0
        self.block_index = 0
        self.rows_written = 0

    def add(self, rows: np.ndarray, store: Store, flush: bool = False) -> None:
        if len(rows):
            self.pending.append(rows)
            self.pending_rows += len(rows)
        while self.pending_rows >= BLOCK_ROWS or (flush and self.pending_rows):
            data = np.concatenate(self.pending)
            block, rest = data[:BLOCK_ROWS], data[BLOCK_ROWS:]
            store.append_trace_block(self.run_id, self.block_index, float(block[0, 0]), block)
            self.block_index += 1
            self.rows_written += len(block)
            self.pending = [rest] if len(rest) else []
            self.pending_rows = len(rest)

    def flush(self, store: Store) -> None:
        """The rows still pending, as a last (shorter) block: the run has ended."""
        self.add(np.empty((0, len(TRACE_COLUMNS))), store, flush=True)


class Console:
    """Owns the control process and the ring; the web layer calls these methods."""

    def __init__(self, store: Store, rig: RigConfig, pace: str | float = "realtime") -> None:
        self.store = store
        self.rig = rig
        self.pace = pace
        self.ring: SampleRing | None = None
        self.control: ControlProcess | None = None
        self.active_run_id: int | None = None
        self.current_step: int | None = None
        self.timing: dict[str, Any] = {}
        self.control_state = "idle"
        self.interlock: str | None = None
        self.version = 0  # bumps on every run or step status change (for live clients)
        self._recording: _Recording | None = None
        self._seq = 0
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._starting = False
        self.control_restarts = 0
        self.last_control_exit: dict[str, Any] | None = None  # reason, exitcode, at
        self._exit_reason: str | None = None  # the control process's last word
        self._last_restart = -math.inf
        self._exit_handled: ControlProcess | None = None  # whose exit was booked
        self._cpus: set[int] | None = None  # the process's CPUs before leaving CONTROL_CPU

    # --- life cycle ---------------------------------------------------------------------
    def start(self) -> None:
        interrupted = self.store.mark_unfinished_interrupted()
        if interrupted:
            log.warning("runs %s were unfinished at start-up: marked interrupted", interrupted)
        self.ring = SampleRing()
        self.control = self._spawn_control()
        if not self._wait_ready(self.control):
            raise RuntimeError("the control process did not come up within 60 s")
        try:
            self._cpus = os.sched_getaffinity(0)
        except (AttributeError, OSError):
            self._cpus = None
        _leave_control_cpu()
        self._thread = threading.Thread(target=self._loop, name="tribo-supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:  # a restart in progress gives up within 0.5 s
            self._thread.join(timeout=15)
        if self.control is not None:
            self.control.stop()
        if self.ring is not None:
            self.ring.close()
            self.ring.unlink()

    # --- commands -----------------------------------------------------------------------
    def queue_run(self, recipe: Recipe, seed: int, recipe_id: int | None) -> dict[str, Any]:
        return self.store.create_run(recipe.model_dump(mode="json"),
                                     self.rig.model_dump(mode="json"), seed, recipe_id)

    def profile_available(self) -> bool:
        return self.store.latest_profile(rig_key(self.rig)) is not None

    def cancel(self, run_id: int) -> dict[str, Any]:
        with self._lock:
            run = self.store.get_run(run_id)
            if run is None:
                raise KeyError(run_id)
            if run["status"] != "queued":
                raise ConflictError(f"run {run_id} is {run['status']}, only a queued run can "
                                    "be cancelled")
            if self._starting and self._recording is not None and (
                    self._recording.run_id == run_id):
                raise ConflictError(f"run {run_id} is starting: abort it once it runs")
            self.version += 1
            return self.store.set_status(run_id, "aborted", reason="cancelled before it "
                                         "started", ended_at=_now(), queue_position=None)

    def abort(self, run_id: int) -> dict[str, Any]:
        with self._lock:
            run = self.store.get_run(run_id)
            if run is None:
                raise KeyError(run_id)
            if run_id != self.active_run_id:
                raise ConflictError(f"run {run_id} is {run['status']}, not the active run")
            try:
                self.control.send(Abort(run_id, "aborted by the operator"))
            except RuntimeError:
                raise ConflictError("the control process has exited: the run is being "
                                    "ended") from None
            return run

    def emergency_stop(self) -> list[int]:
        """Always accepted: clear the queue, abort the active run into the safe state."""
        with self._lock:
            try:
                self.control.send(EmergencyStop())
            except RuntimeError:  # exited: the rig is stopped, a new process starts idle
                log.warning("emergency stop: the control process is not running")
            cleared = self._clear_queue("queue cleared by the emergency stop")
            self.version += 1
            return cleared

    def set_rig(self, overrides: dict[str, Any]) -> RigConfig:
        rig = load_rig(overrides)
        with self._lock:
            if self.active_run_id is not None or self._starting:
                raise ConflictError(f"run {self.active_run_id} is active: the rig can only be "
                                    "changed while idle")
            if self.store.list_runs(status="queued"):
                raise ConflictError("runs are queued for the current rig: cancel them first")
            try:  # an exited process's pipe refuses it
                self.control.send(SetRig(rig.model_dump(mode="json")))
            except RuntimeError:
                raise ConflictError("the control process is not running (it is being "
                                    "restarted): try again in a few seconds") from None
            self.rig = rig
            return rig

    # --- the supervisor thread ----------------------------------------------------------
    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.tick()
                if not self.control.is_alive() and not self._stop.is_set():
                    self.restart_control()
            except Exception:  # keep supervising: a failed tick must not stop recording
                log.exception("supervisor tick failed")
            time.sleep(TICK_S)

    def tick(self) -> None:
        with self._lock:
            self._take_messages(self.control)
            if self.active_run_id is None and not self._starting and self.control.is_alive():
                self._start_next()

    def restart_control(self) -> bool:
        """Replace a control process that has exited (see the module docstring): its exit
        is booked at once, a new one is spawned at most once per RESTART_BACKOFF_S. Returns
        whether a new one runs."""
        old = self.control
        if self._exit_handled is not old:
            self._exit_handled = old
            self._book_exit(old)
        now = time.monotonic()
        if now - self._last_restart < RESTART_BACKOFF_S:
            return False
        self._last_restart = now
        old.stop(timeout=1.0)  # reaped, pipes closed
        new = self._spawn_control()
        ready = self._wait_ready(new)
        with self._lock:
            if not ready or self._stop.is_set():
                new.stop(timeout=1.0)  # dead: the loop tries again after the back-off
                if not self._stop.is_set():
                    log.error("the new control process did not come up: trying again")
                return False
            self.control = new
            self.control_restarts += 1
            self.version += 1
        return True

    def _book_exit(self, old: ControlProcess) -> None:
        """End what the exited process left: its run (failed, unless it ended it itself),
        the queue (cleared as by the emergency stop), the live state."""
        with self._lock:
            self._take_messages(old)  # its last words: run_ended, exiting
            code = old.exitcode
            reason = self._exit_reason or (f"killed by signal {-code}" if code is not None
                                           and code < 0 else f"exit code {code}")
            self.last_control_exit = {"reason": reason, "exitcode": code, "at": _now()}
            self._exit_reason = None
            log.error("the control process exited (%s): restarting it", reason)
            if self.active_run_id is not None:  # it died without ending the run
                self._flush_recording(self.active_run_id)
                self.store.set_status(self.active_run_id, "failed", ended_at=_now(),
                                      current_step=None, reason="the control process "
                                      f"exited during the run ({reason})")
            self._clear_queue(f"queue cleared: the control process exited ({reason})")
            self.control_state = "idle"
            self.timing = {}
            self.interlock = None
            self._idle()

    def _spawn_control(self) -> ControlProcess:
        """A control process on the ring, spawned on the CPUs the server had before it left
        CONTROL_CPU (a child inherits the spawning thread's), so it can claim that CPU."""
        control = ControlProcess(self.ring.name, self.rig.model_dump(mode="json"), self.pace)
        with _thread_cpus(self._cpus):
            control.start()
        return control

    def _wait_ready(self, control: ControlProcess, timeout_s: float = 60.0) -> bool:
        """Whether `control` runs its loop within `timeout_s`; gives up at a stop."""
        deadline = time.monotonic() + timeout_s
        while control.is_alive() and not self._stop.is_set() and time.monotonic() < deadline:
            if control.wait_ready(timeout=0.5):
                return True
        return False

    def _take_messages(self, control: ControlProcess) -> None:
        """Record the ring, then act on `control`'s messages: a run's rows are in the ring
        before the messages that follow them. One message that fails is logged, the rest
        are still taken."""
        messages = control.poll_messages()
        self._drain_ring()
        for msg in messages:
            try:
                self._handle(msg)
            except Exception:
                log.exception("control process message %r", msg.get("type"))

    def _clear_queue(self, reason: str) -> list[int]:
        """Abort every queued run with `reason`; their ids."""
        cleared = []
        for run in self.store.list_runs(status="queued"):
            self.store.set_status(run["id"], "aborted", reason=reason, ended_at=_now(),
                                  queue_position=None)
            cleared.append(run["id"])
        return cleared

    def _flush_recording(self, run_id: int) -> None:
        rec = self._recording
        if rec is not None and rec.run_id == run_id:
            rec.flush(self.store)

    def _idle(self) -> None:
        """No run active or starting any more."""
        self.active_run_id = None
        self.current_step = None
        self._recording = None
        self._starting = False
        self.version += 1

    def _drain_ring(self) -> None:
        rows, self._seq, dropped = self.ring.read_since(self._seq)
        if dropped:
            log.error("recorder fell behind: %d samples lost", dropped)
        rec = self._recording
        if rec is None or not len(rows):
            return
        mine = rows[rows[:, 1] == rec.run_id][:, 2:]
        rec.add(mine, self.store)

    def _start_next(self) -> None:
        run = self.store.next_queued_run()
        if run is None:
            return
        recipe = run["recipe_snapshot"]
        profile = None
        if recipe.get("controller", {}).get("feedforward"):
            stored = self.store.latest_profile(rig_key(self.rig))
            profile = stored["body"] if stored else None
        try:
            self.control.send(StartRun(run["id"], recipe, run["rig_snapshot"], run["seed"],
                                       profile))
        except RuntimeError:  # it has just exited: the run stays queued for the next one
            return
        self._starting = True
        self._recording = _Recording(run["id"])

    def _handle(self, msg: dict[str, Any]) -> None:
        kind = msg.get("type")
        if kind == "timing":
            self.timing = {k: v for k, v in msg.items() if k != "type"}
        elif kind == "state":
            self.control_state = msg.get("state", self.control_state)
        elif kind == "run_started":
            self._starting = False
            self.active_run_id = msg["run_id"]
            self.current_step = 0
            self.store.set_status(msg["run_id"], "running", started_at=_now(),
                                  tuning_snapshot=msg.get("tuning"), queue_position=None)
            self.version += 1
        elif kind == "event":
            self._event(msg)
        elif kind == "run_ended":
            self._run_ended(msg)
        elif kind == "exiting":
            self._exit_reason = msg.get("reason")
        elif kind == "error":
            log.warning("control process: %s", msg.get("message"))
            if self._starting and msg.get("command") == "StartRun":
                self._start_refused(msg)

    def _start_refused(self, msg: dict[str, Any]) -> None:
        """The control process would not start the run: it fails with the reason given,
        and the queue goes on; one refused only while another run was active stays queued
        (it is sent again at the next tick)."""
        run_id = msg.get("run_id")
        if run_id is None and self._recording is not None:
            run_id = self._recording.run_id  # the one being started
        self._starting = False
        self._recording = None
        if msg.get("busy") or run_id is None:
            return
        self.store.set_status(run_id, "failed", ended_at=_now(), reason=msg.get("message"),
                              queue_position=None)
        self.version += 1

    def _event(self, msg: dict[str, Any]) -> None:
        run_id = msg.get("run_id")
        event = {k: msg[k] for k in ("t_s", "kind", "step", "message") if k in msg}
        event["data"] = msg.get("data")
        if msg.get("kind") == "step_started":
            self.current_step = msg.get("step")
            self.version += 1
            if run_id is not None:
                self.store.update_run(run_id, current_step=self.current_step)
        if msg.get("kind") == "limit":
            self.interlock = msg.get("message")
        if run_id is not None and run_id >= 0:
            self.store.add_events(run_id, [event])

    def _run_ended(self, msg: dict[str, Any]) -> None:
        run_id = msg["run_id"]
        self._flush_recording(run_id)
        summary = msg.get("summary") or {}
        figures = [{"index": s["index"], "type": s["type"], "start_s": s["start_s"],
                    "end_s": s["end_s"], "figures": s["figures"], "error": s.get("error")}
                   for s in summary.get("steps", [])]
        stribeck = msg.get("stribeck")
        points = None
        fit = None
        if stribeck:
            points = {k: stribeck[k] for k in ("sliding_speed_m_s", "friction_coefficient")}
            fit = stribeck.get("fit")
        profile = msg.get("profile")
        self.store.set_results(run_id, figures, points, fit, profile)
        if profile:
            self.store.save_profile(rig_key(load_rig(self.store.get_run(run_id)["rig_snapshot"])),
                                    run_id, profile)
        status = msg.get("status") or "failed"
        self.store.set_status(run_id, status, ended_at=_now(), reason=msg.get("reason"),
                              summary=summary, current_step=None)
        self._idle()

    # --- live state ---------------------------------------------------------------------
    def latest_sample(self) -> dict[str, float] | None:
        row = self.ring.latest() if self.ring is not None else None
        if row is None:
            return None
        return dict(zip(("seq", "run_id", *TRACE_COLUMNS), row.tolist(), strict=True))
