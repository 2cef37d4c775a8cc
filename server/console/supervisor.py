"""The console's supervisor: one owner for the queue, a faithful record of what ran.

Who decides what (controller.lifecycle): the console decides what happens before a run
reaches the control process (queued, cancelled, cleared) and which queued run is offered
next; the control process decides whether it starts it, how it ends, and whether the
emergency-stop latch holds. The console records what the control process reports, in the
order it reports it, and never marks a run that the control process may already be
running: a run it has offered (`starting_run_id`) is left to the control process's answer.

One thread (`_loop`) takes the control process's messages as they come (a reply is acted
on within milliseconds), records the ring through the `Recorder`, and offers the next
queued run whenever the rig is idle and the latch released. The API's threads call the
command methods; a lock guards the in-memory state they share with it.

Emergency stop: the command goes to the control process first, whatever else is going on;
then the console latches (no run is offered, none can be queued), and clears every queued
run it has not offered, in one statement. The latch is released only by a reset that the
control process accepts (rig in its safe state); the reset starts nothing. An interlock
trip latches in the control process itself (the run failed into its safe stop): the console
adopts that latch as it is reported, and keeps the trip the run's interlock event described
(`interlock_state`) until the reset releases the latch.

A control process that exits unasked (its heartbeat was lost, it crashed or was killed) has
left the rig in its safe state or died with it: at once, the run it had is ended (failed
if it sent no end) and the runs queued then are cleared; a new control process is started
on the same ring (at most once per RESTART_BACKOFF_S), latched if the console was.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import math
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from tribo.controller.identification import (
    COMMISSIONING_STEP_TYPES,
    IDENTIFICATION_STEP_TYPES,
    measured_from_steps,
)
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.recipe import Recipe, estimate_duration_s
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.console.cpus import leave_control_cpu, thread_cpus
from tribo.server.console.recorder import Recorder
from tribo.server.console.rig_model import (
    ActiveModel,
    active_model,
    rig_key,
    tuning_refusal,
    version_on,
)
from tribo.server.control.commands import (
    Abort,
    EmergencyStop,
    RecoverSim,
    ResetLatch,
    SetRig,
    SimFaults,
    StartRun,
)
from tribo.server.control.messages import (
    EMERGENCY_STOP,
    INTERLOCK_LATCH,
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
from tribo.server.control.pace import parse_pace
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import IDLE_RUN_ID, SampleRing
from tribo.server.results.series import kept_series
from tribo.server.storage import InvalidTransition, Store

log = logging.getLogger("tribo.console")

TICK_S = 0.02  # the supervisor looks at least this often
CHECKPOINT_S = 5.0  # how often the supervisor checkpoints the database's log
MIN_TICK_S = 0.002  # and at most this often (a busy fast run sends many messages)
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
QUEUE_CLEARED = "queue cleared by the emergency stop"
STOP_RECEIPTS = 256
"""How many stops' receipts are kept (`stop_receipts`): more than a benchmark's presses
in one go, a few kB."""
_LATCH_PREFIX, _LATCH_SUFFIX = INTERLOCK_LATCH.split("{name}")


class ConflictError(RuntimeError):
    """The request conflicts with the console's state (HTTP 409)."""


class FaultRefused(ValueError):
    """The control process refused a simulated fault (HTTP 422)."""


def latch_interlock(reason: str | None) -> str | None:
    """The interlock a latch reason names (`INTERLOCK_LATCH`), None for another latch."""
    if reason and reason.startswith(_LATCH_PREFIX) and reason.endswith(_LATCH_SUFFIX):
        return reason[len(_LATCH_PREFIX):len(reason) - len(_LATCH_SUFFIX)] or None
    return None


def _now() -> str:
    return datetime.now(UTC).isoformat()


@contextlib.contextmanager
def _logged(what: str) -> Iterator[None]:
    """Log (not raise) a store write that failed: the record's other parts still go in."""
    try:
        yield
    except Exception:
        log.exception("%s could not be stored", what)


@dataclass(frozen=True)
class SentStop:
    """An emergency stop sent: to which control process, its number, when (monotonic s),
    and the run it stopped as the console knew it then (None: none active)."""

    control: ControlProcess
    sequence: int
    sent_s: float
    run_id: int | None = None


@dataclass(frozen=True)
class Latch:
    """The emergency-stop latch as the console knows it."""

    reason: str
    since: str
    run_id: int | None  # the run that was active or being started when it latched


class _Request:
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

    def wait(self, timeout_s: float) -> Reply | Refused | None:
        self._done.wait(timeout_s)
        return self.answer


class Console:
    """Owns the control process and the ring; the web layer calls these methods."""

    def __init__(self, store: Store, rig: RigConfig, pace: str | float = "realtime",
                 io: str = "sim") -> None:
        self.store = store
        self.io = io  # the control process's rig I/O: "sim" or a bridge's udp:// URL
        self.rig = rig
        self.active = ActiveModel.of(rig, None)  # the store's choice once started
        self.pace = pace
        self.ring: SampleRing | None = None
        self.control: ControlProcess | None = None
        self.recorder: Recorder | None = None
        self.active_run_id: int | None = None
        self.starting_run_id: int | None = None  # offered to the control process, no answer yet
        self.current_step: int | None = None
        self.control_state = EngineState.IDLE
        self.safe = False  # the control process says the rig is in its safe state
        self.unsafe: str | None = "the control process has not reported yet"  # why not
        self.latch: Latch | None = None
        self.interlock: str | None = None  # the header's short text: the trip's reason
        self.trip: dict[str, Any] | None = None  # the first trip since the last reset
        self._tripped: list[str] = []  # every interlock that tripped since then
        self.timing: dict[str, Any] = {}
        self.version = 0  # bumps on every change a live client shows
        self.control_restarts = 0
        self.last_control_exit: dict[str, Any] | None = None  # reason, exitcode, at
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._requests: dict[int, _Request] = {}
        self._rig_request: _Request | None = None
        self._latch_generation = 0  # bumped by every emergency stop
        self._generations = itertools.count(1)  # next() is atomic: stops from any thread
        self._pending_clear: str | None = None  # a queue clearing the store still owes
        self._cleared_by: str | None = None  # who asked for it (an emergency stop's)
        self._abort_by: dict[int, str] = {}  # who asked to abort a run, until it ends
        # who sent the last emergency stop, and the run active when it was sent: the run
        # may end before the stop's bookkeeping takes the lock, and still names them
        self._estop_by: str | None = None
        self._estop_run_id: int | None = None
        self._cleared_latch: Latch | None = None  # the latch a stop cleared the queue for
        self._stop_sequence = itertools.count(1)  # next() is atomic: stops from any thread
        self._receipts: dict[int, dict[str, Any]] = {}  # by sequence, oldest first
        self._receipts_lock = threading.Lock()  # never held while waiting for anything
        self._unbooked: set[int] = set()  # asked stops whose bookkeeping is to come
        self._exit_reason: str | None = None  # the control process's last word
        self._last_restart = -math.inf
        self._exit_handled: ControlProcess | None = None  # whose exit was booked
        self._cpus: set[int] | None = None  # the process's CPUs before leaving CONTROL_CPU
        # an ended run's trace decimated for comparisons, made off the supervisor's thread
        # (an hour's run takes a fraction of a second that the recorder must not wait)
        self._series = ThreadPoolExecutor(1, thread_name_prefix="tribo-series")

    # --- life cycle ---------------------------------------------------------------------
    def start(self) -> None:
        interrupted = self.store.mark_unfinished_interrupted()
        if interrupted:
            log.warning("runs %s were unfinished at start-up: marked interrupted", interrupted)
        self.active = active_model(self.store, self.rig)
        self.ring = SampleRing()
        self.recorder = Recorder(self.ring, self.store)
        self.control = self._spawn_control()
        if not self._wait_ready(self.control, FIRST_START_TIMEOUT_S):
            raise RuntimeError("the control process did not come up within "
                               f"{FIRST_START_TIMEOUT_S:g} s")
        if parse_pace(self.pace) is not None:  # paced: the loop has a CPU of its own
            self._cpus = leave_control_cpu()
        self._thread = threading.Thread(target=self._loop, name="tribo-supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:  # a restart in progress gives up within 0.5 s
            self._thread.join(timeout=15)
        self._series.shutdown(wait=True, cancel_futures=True)
        if self.control is not None:
            self.control.stop()
        if self.ring is not None:
            self.ring.close()
            self.ring.unlink()

    # --- what the API reads --------------------------------------------------------------
    def latch_state(self) -> dict[str, Any]:
        """The emergency-stop latch: whether it holds, why, since when, whether a reset
        would be accepted now (the control process reports the rig in its safe state, and
        no run is active or being started) and, when not, why not (`reset_refusal`)."""
        with self._lock:
            latch = self.latch
            refusal = self._reset_refusal()
            return {"latched": latch is not None,
                    "reason": latch.reason if latch else None,
                    "since": latch.since if latch else None,
                    "run_id": latch.run_id if latch else None,
                    "resettable": latch is not None and refusal is None,
                    "reset_refusal": refusal}

    def _reset_refusal(self) -> str | None:
        """Why a reset would be refused now, in the words of its 409 (None: it would be
        accepted, or nothing is latched); with the lock held."""
        if self.latch is None:
            return None
        run = self.active_run_id if self.active_run_id is not None else self.starting_run_id
        if run is not None:
            return f"run {run} is still active: its safe stop comes first"
        if self._pending_clear is not None or self.stops_unbooked():
            return "the queue is still being cleared: try again"
        if self.control is None or not self.control.is_alive():
            return "the control process is not running (it is being restarted)"
        if not self.safe:
            return f"not reset: {self.unsafe or 'the rig is not in its safe state'}"
        return None

    def interlock_state(self) -> dict[str, Any]:
        """The latch and the interlock trip it holds for: `trip` the first trip's run event
        since the last reset (`Trip.as_dict()` with its run_id and t_s; None when the latch
        came without one, e.g. the rig I/O fault of an idle rig), `tripped` the names of
        every interlock that tripped since then (the latch's own first), `interlock` the
        header's short text."""
        with self._lock:
            latch = self.latch
            tripped = list(self._tripped)
            named = latch_interlock(latch.reason) if latch is not None else None
            if named is not None and named not in tripped:
                tripped.insert(0, named)
            return {"latched": latch is not None,
                    "latch_reason": latch.reason if latch else None,
                    "trip": dict(self.trip) if self.trip is not None else None,
                    "tripped": tripped, "interlock": self.interlock}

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

    def profile_available(self) -> bool:
        """Whether a disk profile recorded on the current rig is stored (for the
        feedforward)."""
        return self.store.latest_profile(rig_key(self.rig)) is not None

    # --- commands -----------------------------------------------------------------------
    def queue_run(self, recipe: Recipe, seed: int, recipe_id: int | None,
                  validated_on: ActiveModel, by: str | None = None,
                  test: dict[str, Any] | None = None) -> dict[str, Any]:
        """Put a recipe validated on `validated_on` (the rig and its active model, as
        `self.active` was then) at the back of the queue: it will be tuned by that model
        version (409 while latched, or when the rig or its model changed since). `by`:
        who queued it; `test`: its test section (`TestMetadata.stored()`)."""
        with self._lock:
            if self.latch is not None:
                raise ConflictError(f"the {self.latch.reason} is latched: reset it "
                                    "(POST /api/estop/reset) before queueing runs")
            if self._rig_request is not None or validated_on is not self.active:
                raise ConflictError("the rig or its model is being changed: queue the run "
                                    "once it is done")
            rig = self.rig
            run = self.store.create_run(recipe.model_dump(mode="json"),
                                        rig.model_dump(mode="json"), seed, recipe_id,
                                        estimated_duration_s=estimate_duration_s(recipe, rig),
                                        model_version_id=self.active.version_id,
                                        queued_by=by, test=test)
            self.version += 1
            return run

    def cancel(self, run_id: int, by: str | None = None) -> dict[str, Any]:
        with self._lock:
            run = self.store.get_run(run_id)
            if run is None:
                raise KeyError(run_id)
            if run["status"] != RunStatus.QUEUED:
                raise ConflictError(f"run {run_id} is {run['status']}, only a queued run can "
                                    "be cancelled")
            if run_id == self.starting_run_id:
                raise ConflictError(f"run {run_id} is being started: abort it instead")
            self.version += 1
            return self.store.set_status(run_id, RunStatus.ABORTED, stopped_by=by,
                                         reason="cancelled before it started"
                                         + (f" by {by}" if by else ""))

    def abort(self, run_id: int, by: str | None = None) -> dict[str, Any]:
        """Ask the control process to abort `run_id` (active, or being started); `by`:
        who asked."""
        with self._lock:
            run = self.store.get_run(run_id)
            if run is None:
                raise KeyError(run_id)
            if run_id not in (self.active_run_id, self.starting_run_id):
                raise ConflictError(f"run {run_id} is {run['status']}, not the active run")
            try:
                self.control.send(Abort(run_id, f"aborted by {by or 'the operator'}"))
            except RuntimeError:
                raise ConflictError("the control process has exited: the run is being "
                                    "ended") from None
            if by is not None:  # recorded if the run ends aborted (it may complete first)
                self._abort_by[run_id] = by
            return run

    def stop_now(self, by: str | None = None) -> SentStop | None:
        """The emergency stop's first act, before anything else: the command to the control
        process (never blocks on the console: no lock, no store); `by`: who sent it (the
        console's own repeats name nobody). Which process it went to, and the stop's number
        in `stop_receipts`; None if none runs."""
        stopping = (self.active_run_id if self.active_run_id is not None
                    else self.starting_run_id)
        if by is not None:
            self._estop_by = by
            self._estop_run_id = stopping
        # the console's view latches at once, without its lock (one assignment): nothing is
        # queued or offered from now on, whenever the bookkeeping (`emergency_stop`) comes
        if self.latch is None:
            self.latch = Latch(EMERGENCY_STOP, _now(), stopping)
        self._latch_generation = next(self._generations)  # a reset asked before: no release
        control = self.control
        sequence = next(self._stop_sequence)
        receipt = {"sequence": sequence, "sent_s": time.monotonic(), "received_s": None}
        with self._receipts_lock:  # before the send: the loop's receipt may come at once
            self._receipts[sequence] = receipt
            if by is not None:  # an asked stop: its bookkeeping (`emergency_stop`) follows
                self._unbooked.add(sequence)
            while len(self._receipts) > STOP_RECEIPTS:
                self._receipts.pop(next(iter(self._receipts)))
        try:
            control.send(EmergencyStop(sequence))
        except RuntimeError:  # exited: its successor starts latched
            log.warning("emergency stop: the control process is not running")
            with self._receipts_lock:
                self._receipts.pop(sequence, None)
                self._unbooked.discard(sequence)
            return None
        return SentStop(control, sequence, receipt["sent_s"], stopping)

    def _booked(self, sent: SentStop | None) -> None:
        if sent is not None:
            with self._receipts_lock:
                self._unbooked.discard(sent.sequence)

    def stops_unbooked(self) -> bool:
        """An asked stop's bookkeeping is still to come: no reset until it is done (it would
        latch again behind the reset)."""
        with self._receipts_lock:
            return bool(self._unbooked)

    def stop_receipts(self) -> list[dict[str, Any]]:
        """The last STOP_RECEIPTS stops sent, oldest first: when each was sent and when the
        control loop took it (`received_s`, None until it reports it), on CLOCK_MONOTONIC."""
        with self._receipts_lock:
            return [dict(r) for r in self._receipts.values()]

    def _stop_received(self, msg: StopReceived) -> None:
        with self._receipts_lock:
            receipt = self._receipts.get(msg.sequence)
            if receipt is not None:
                receipt["received_s"] = msg.received_s

    def emergency_stop(self, sent: SentStop | None = None, by: str | None = None,
                       wait: bool = True, record: bool = True) -> dict[str, Any] | None:
        """Always accepted: the control process stops first (`stop_now`, unless the caller
        did it already); then the console latches and, in the same critical section as it
        offers runs, clears every queued run it has not offered (a latch whose clearing is
        done already has nothing left to clear: no run is queued while it holds). What was
        stopped and cleared, and the stop's number and sending time (`stop_receipts`).

        `wait=False`: None rather than wait for the console's lock or the store (the event
        loop's fast path; the caller then asks again with `wait=True` in a thread).
        `record=False`: the console event is left to the caller (`record_stop`)."""
        made = sent is None
        if made:
            sent = self.stop_now(by)
        if not self._lock.acquire(blocking=wait):
            if made:  # the caller asks again, with a stop of its own
                self._booked(sent)
            return None
        asked = sent
        try:
            cleared_already = self.latch is not None and self._cleared_latch is self.latch
            if not wait and (not cleared_already or self._pending_clear is not None):
                if not made:
                    asked = None  # booked by the caller's second call, in a thread
                return None  # the queue must be cleared: a store write
            if sent is None or self.control is not sent.control:
                # replaced meanwhile: stop the one that runs
                sent = self.stop_now() or sent
            stopping = self.active_run_id if self.active_run_id is not None else (
                self.starting_run_id)
            if stopping is None and by is not None:  # it ended already, stopped by this
                stopping = self._estop_run_id
            if self.latch is None:
                self.latch = Latch(EMERGENCY_STOP, _now(), stopping)
            if not cleared_already:
                self._pending_clear = QUEUE_CLEARED + (f" by {by}" if by else "")
                self._cleared_by = by
            self._latch_generation = next(self._generations)  # nor a reset asked before
            cleared = self._clear_pending()
            if self._pending_clear is None:
                self._cleared_latch = self.latch
            self.version += 1
        finally:
            self._booked(asked)  # done, or failed: either way no reset waits for it
            self._lock.release()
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
        stopping = sent.run_id if sent is not None else (
            self.active_run_id if self.active_run_id is not None else self.starting_run_id)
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
                "estop", "emergency stop" + (f" by {by}" if by else "") + ": "
                + (f"run {stopping} stopped" if stopping is not None else "no run was active")
                + (f", {len(cleared)} queued runs cleared" if cleared else ""),
                run_id=stopping, data={"cleared_runs": len(cleared), "by": by})
        except Exception:
            log.exception("emergency stop: the console event was not stored")

    def _clear_pending(self) -> list[int]:
        """Clear the queue as an emergency stop or an exited process asked (with the lock
        held): every queued run but the one offered. A store that fails now is asked again
        at the next tick; until then nothing is offered and no reset accepted."""
        if self._pending_clear is None:
            return []
        try:
            cleared = self.store.clear_queue(self._pending_clear, keep=self.starting_run_id,
                                             stopped_by=self._cleared_by)
        except Exception:
            log.exception("the queue could not be cleared: trying again")
            return []
        self._pending_clear = None
        return cleared

    def reset_latch(self, by: str | None = None) -> dict[str, Any]:
        """Release the latch if the control process agrees (the rig in its safe state);
        409 with its reason otherwise. Starts nothing."""
        with self._lock:
            if self.latch is None:
                raise ConflictError("the emergency stop is not latched")
            if self._pending_clear is not None or self.stops_unbooked():
                raise ConflictError("the queue is still being cleared: try again")
            reason = self.latch.reason
            request = self._send_request(lambda rid: ResetLatch(rid),
                                         payload=self._latch_generation)
        answer = request.wait(REPLY_TIMEOUT_S)
        self._check_answer(request, answer)
        self.store.add_console_event("estop_reset",
                                     f"{reason} reset by {by or 'the operator'}")
        return self.latch_state()

    def set_rig(self, rig: RigConfig) -> RigConfig:
        """Replace the rig (validated, tuning included) once the control process took it."""
        with self._lock:
            if self.active_run_id is not None or self.starting_run_id is not None:
                run = self.active_run_id or self.starting_run_id
                raise ConflictError(f"run {run} is active: the rig can only be changed while "
                                    "idle")
            if self._rig_request is not None:
                raise ConflictError("another rig change is in progress")
            if self.latch is not None:
                raise ConflictError(f"the {self.latch.reason} is latched: reset it before "
                                    "changing the rig")
            if self.store.count_runs(RunStatus.QUEUED):
                raise ConflictError("runs are queued for the current rig: cancel them first")
            request = self._send_request(lambda rid: SetRig(rig.model_dump(mode="json"), rid),
                                         payload=active_model(self.store, rig))
            self._rig_request = request
        try:
            answer = request.wait(REPLY_TIMEOUT_S)
        finally:
            with self._lock:
                self._rig_request = None
        self._check_answer(request, answer)
        return rig

    def activate_model(self, version_id: int) -> ActiveModel:
        """Make a stored rig-model version the one that tunes the runs queued from now on
        (KeyError: no such version; 409 during a run or a rig change, for a version of
        another rig, or one the controllers cannot be tuned from). Runs already queued keep
        the version they were validated against."""
        with self._lock:
            version = self.store.get_model_version(version_id)
            if version is None:
                raise KeyError(version_id)
            if self.active_run_id is not None or self.starting_run_id is not None:
                run = self.active_run_id or self.starting_run_id
                raise ConflictError(f"run {run} is active: a rig model can only be "
                                    "activated between runs")
            if self._rig_request is not None:
                raise ConflictError("the rig is being changed: activate the model once it "
                                    "is done")
            try:
                candidate = version_on(self.rig, version)
            except ValueError as exc:
                raise ConflictError(str(exc)) from None
            refusal = tuning_refusal(candidate.model)
            if refusal is not None:
                raise ConflictError(f"rig-model version {version_id} is not activated: "
                                    f"{refusal}")
            stored = self.store.activate_model_version(version_id)
            self.active = ActiveModel.of(self.rig, stored)
            self.version += 1
        self.store.add_console_event("model_activated", f"rig-model version {version_id} "
                                     "activated", run_id=version["run_id"],
                                     data={"version_id": version_id})
        return self.active

    def sim_faults(self, add: tuple[dict[str, Any], ...] = (), clear: bool = False
                   ) -> dict[str, Any]:
        """Simulation only: clear the simulated rig's faults if `clear`, then add `add`
        (validated fault dicts); the faults with their states and the rig's run time, as
        the control process answers. 409 on a bridge (the control process refuses it), or
        when it does not answer; FaultRefused when it refuses a fault."""
        with self._lock:
            request = self._send_request(lambda rid: SimFaults(rid, tuple(add), clear))
        answer = request.wait(REPLY_TIMEOUT_S)
        if answer is None:
            raise ConflictError("the control process did not answer in "
                                f"{REPLY_TIMEOUT_S:g} s (it may be restarting); the change may "
                                "still take effect: see GET /api/sim/faults")
        if isinstance(answer, Refused):
            if answer.cause is RefusalCause.INVALID and self.io == "sim":
                raise FaultRefused(answer.message)
            raise ConflictError(answer.message)
        return answer.data or {"t_s": 0.0, "faults": []}

    def recover_sim(self, by: str | None = None) -> dict[str, Any]:
        """Simulation only, no run active: get a simulated console out of a latched state
        it cannot reset (a fault that outlived its run, a rig left pressed by a drive an
        interlock switched off). The control process ends every simulated fault and
        replaces the idle rig by a new simulated rig of the same rig file (specimen lifted,
        disk at rest); then the latch, if one holds, is reset as `reset_latch` does (the
        same check, on the new rig). A console event (`sim_recover`) says who did it and
        what it cleared. 409 on a bridge, during a run, or when the control process does
        not answer."""
        if self.io != "sim":
            raise ConflictError("the recovery restarts the in-process simulated rig; this "
                                "console's rig I/O is a bridge: bring the rig to its safe "
                                "state and reset the latch")
        with self._lock:
            run = self.active_run_id if self.active_run_id is not None else (
                self.starting_run_id)
            if run is not None:
                raise ConflictError(f"run {run} is active: abort it (or wait for its safe "
                                    "stop) before the recovery")
            held = self.latch.reason if self.latch is not None else None
            request = self._send_request(lambda rid: RecoverSim(rid))
        answer = request.wait(REPLY_TIMEOUT_S)
        self._check_answer(request, answer)
        data = answer.data or {}
        cleared = data.get("faults_cleared", [])
        released, refusal = False, None
        if held is not None and self.latch is not None:
            try:
                self.reset_latch(by)
                released = True
            except ConflictError as exc:
                refusal = str(exc)
        text = (f"simulated rig recovered by {by or 'the operator'}: {len(cleared)} faults "
                "cleared, the idle rig restarted (specimen lifted, disk at rest)"
                + (f"; the {held} reset" if released else "")
                + (f"; the {held} still latched: {refusal}" if refusal else ""))
        with _logged("the recovery's console event"):
            self.store.add_console_event("sim_recover", text, data={
                "by": by, "faults_cleared": cleared, "latch": held,
                "latch_released": released})
        with self._lock:
            self.version += 1
        return {"faults_cleared": cleared, "latch": held, "latch_released": released,
                "refusal": refusal, "estop": self.latch_state()}

    def _send_request(self, make, payload: Any = None) -> _Request:
        """Send a command that is answered; with the lock held."""
        control = self.control
        request_id = control.next_request_id()
        cmd = make(request_id)
        request = _Request(request_id, type(cmd).__name__, payload)
        self._requests[request.id] = request
        try:
            control.send(cmd)
        except RuntimeError:
            del self._requests[request.id]
            raise ConflictError("the control process is not running (it is being "
                                "restarted): try again in a few seconds") from None
        return request

    def _check_answer(self, request: _Request, answer: Reply | Refused | None) -> None:
        """Raise the refusal, or the silence, as a 409. A request not answered in time stays
        registered: a late answer still takes effect (a rig change is then applied)."""
        if answer is None:
            raise ConflictError("the control process did not answer in "
                                f"{REPLY_TIMEOUT_S:g} s (it may be restarting); the change may "
                                "still take effect: see GET /api/rig")
        if isinstance(answer, Refused):
            raise ConflictError(answer.message)

    # --- the supervisor thread ----------------------------------------------------------
    def _loop(self) -> None:
        last = 0.0
        checkpointed = time.monotonic()
        while not self._stop.is_set():
            try:
                self.control.wait_readable(TICK_S)
                wait = MIN_TICK_S - (time.monotonic() - last)
                if wait > 0:
                    time.sleep(wait)
                last = time.monotonic()
                self.tick()
                if last - checkpointed >= CHECKPOINT_S:
                    checkpointed = last
                    self.store.checkpoint()
                if not self.control.is_alive() and not self._stop.is_set():
                    self.restart_control()
            except Exception:  # keep supervising: a failed tick must not stop recording
                log.exception("supervisor tick failed")
                time.sleep(TICK_S)

    def tick(self) -> None:
        """Take the control process's messages, record the ring, offer the next run."""
        self._take_messages(self.control)
        with self._lock:
            self._start_next()

    def _take_messages(self, control: ControlProcess) -> None:
        """Record the ring, then act on `control`'s messages: a run's rows are in the ring
        before the messages that follow them. One message that fails is logged, the rest
        are still taken."""
        messages = control.poll_messages()
        try:
            self.recorder.drain()
        except Exception:  # the rows stay pending and are stored at the next drain
            log.exception("the recorder could not store the trace: trying again")
        events: list[RunEvent] = []  # consecutive events of a run: stored in one go
        for i, msg in enumerate(messages):
            if isinstance(msg, RunEvent):
                events.append(msg)
                following = messages[i + 1] if i + 1 < len(messages) else None
                if isinstance(following, RunEvent) and following.run_id == msg.run_id:
                    continue
            with self._lock:
                try:
                    if events:
                        self._run_events(events)
                    else:
                        self._handle(msg)
                except Exception:
                    log.exception("control process message %s", type(msg).__name__)
            events = []

    def _start_next(self) -> None:
        self._clear_pending()
        if (self.latch is not None or self._pending_clear is not None
                or self.active_run_id is not None
                or self.starting_run_id is not None or self._rig_request is not None
                or not self.control.is_alive()):
            return
        run = self.store.next_queued_run()
        if run is None:
            return
        recipe = run["recipe_snapshot"]
        profile = None
        if recipe.get("controller", {}).get("feedforward"):
            stored = self.store.latest_profile(rig_key(load_rig(run["rig_snapshot"])))
            profile = stored["body"] if stored else None
        model = None
        if run["model_version_id"] is not None:
            version = self.store.get_model_version(run["model_version_id"])
            if version is None:  # versions are never deleted: a store that lost one
                self.store.set_status(run["id"], RunStatus.FAILED, reason="not started: its "
                                      f"rig-model version {run['model_version_id']} is gone")
                self.version += 1
                return
            model = version["body"]
        try:
            self.control.send(StartRun(run["id"], recipe, run["rig_snapshot"], run["seed"],
                                       profile, model))
        except RuntimeError:  # it has just exited: the run stays queued for the next one
            return
        self.starting_run_id = run["id"]
        self.recorder.begin(run["id"])

    # --- messages -----------------------------------------------------------------------
    def _handle(self, msg: Message) -> None:
        match msg:
            case Timing():
                self.timing = dataclasses.asdict(msg)
            case StateChanged():
                self._state_changed(msg)
            case RunStarted():
                self._run_started(msg)
            case RunEvent():
                self._run_events([msg])
            case RunEnded():
                self._run_ended(msg)
            case Refused():
                self._refused(msg)
            case Reply():
                self._replied(msg)
            case StopReceived():
                self._stop_received(msg)
            case Exiting():
                self._exit_reason = msg.reason
            case _:
                log.warning("unknown control process message %r", msg)

    def _state_changed(self, msg: StateChanged) -> None:
        self.control_state = msg.state
        self.safe = msg.safe
        self.unsafe = msg.unsafe
        if msg.latch is not None and self.latch is None:  # latched by the loop itself
            self.latch = Latch(msg.latch, _now(), msg.run_id)
            name = latch_interlock(msg.latch)
            if name is not None:
                if self.interlock is None:  # a trip without a run event: the idle rig's
                    self.interlock = msg.latch
                with _logged("the interlock trip's console event"):
                    self.store.add_console_event(
                        "interlock", self.interlock, run_id=msg.run_id,
                        data={"name": name, **({"trip": self.trip} if self.trip else {})})
        elif msg.latch is None and self.latch is not None and not any(
                r.command == "ResetLatch" for r in self._requests.values()):
            # latched here, not there (a stop that missed a process being replaced), and
            # no reset on its way: the loop is told again; a second stop changes nothing
            self.stop_now()
        self.version += 1

    def _run_started(self, msg: RunStarted) -> None:
        if msg.run_id != self.starting_run_id:
            log.error("the control process started run %s, offered was %s", msg.run_id,
                      self.starting_run_id)
        self.starting_run_id = None
        self.active_run_id = msg.run_id
        self.current_step = 0
        self.recorder.begin(msg.run_id)
        self.version += 1
        self.store.set_status(msg.run_id, RunStatus.RUNNING, tuning_snapshot=msg.tuning)
        # (should this write fail, the run's end records the start: _record_end)

    def _run_events(self, events: list[RunEvent]) -> None:
        """Events of one run, in order: stored together, the step and interlock noted."""
        step = None
        for msg in events:
            if msg.kind == "step_started":
                step = msg.step
            elif msg.kind == "interlock":
                self._tripped_by(msg)
            self.version += 1
        run_id = events[0].run_id
        if step is not None:
            self.current_step = step
            self.store.update_run(run_id, current_step=step)
        self.store.add_events(run_id, [msg.as_dict() for msg in events])

    def _tripped_by(self, msg: RunEvent) -> None:
        """An interlock's run event: the first since the last reset is the trip (the one
        the latch names); later ones (what the safe stop met) are counted as tripped."""
        name = (msg.data or {}).get("name")
        if self.trip is None:
            self.trip = {**(msg.data or {}), "run_id": msg.run_id, "t_s": msg.t_s}
            self.interlock = msg.message
        if isinstance(name, str) and name not in self._tripped:
            self._tripped.append(name)

    def _clear_trip(self) -> None:
        self.trip = None
        self._tripped = []
        self.interlock = None

    def _run_ended(self, msg: RunEnded) -> None:
        """Record the run's end; the console goes idle whatever the store does."""
        try:
            self._record_end(msg)
        finally:
            self._idle()
        with contextlib.suppress(RuntimeError):  # stopping: made when first compared
            self._series.submit(self._keep_series, msg.run_id)

    def _keep_series(self, run_id: int) -> None:
        """Keep the ended run's comparison series (`server.results.series`)."""
        with _logged(f"run {run_id}: its comparison series"):
            kept_series(self.store, run_id, ended=True)

    def _record_end(self, msg: RunEnded) -> None:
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
            points = {k: msg.stribeck[k] for k in ("sliding_speed_m_s", "friction_coefficient")}
            fit = msg.stribeck.get("fit")
        with _logged(f"run {run_id}: its results"):
            self.store.set_results(run_id, figures, points, fit, msg.profile)
        if msg.profile:
            with _logged(f"run {run_id}: its disk profile"):
                rig = load_rig(self.store.get_run(run_id)["rig_snapshot"])
                self.store.save_profile(rig_key(rig), run_id, msg.profile)
        if lost:
            text = f"{lost} of {samples} samples were not stored (the recorder fell behind)"
            log.error("run %d: %s", run_id, text)
            with _logged(f"run {run_id}: its samples_lost event"):
                self.store.add_events(run_id, [{"t_s": summary.get("duration_s") or 0.0,
                                                "kind": "samples_lost", "step": None,
                                                "message": text,
                                                "data": {"samples_lost": lost}}])
        if msg.status is RunStatus.COMPLETED:
            with _logged(f"run {run_id}: its rig-model version"):
                self._record_model_version(run_id, figures)
        if self.store.get_run(run_id)["status"] == RunStatus.QUEUED:  # its start went unrecorded
            self.store.set_status(run_id, RunStatus.RUNNING)
        by = self._abort_by.pop(run_id, None)
        if by is None and (msg.reason or "").startswith(EMERGENCY_STOP):
            by = self._estop_by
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
            self.store.add_console_event("model_refused", f"run {run_id} measured no usable "
                                         f"rig model: {exc}", run_id=run_id)
            return
        if measured is None:
            return
        figures = {f"{s['index']}:{s['type']}": s["figures"] for s in steps
                   if s["type"] in IDENTIFICATION_STEP_TYPES}
        created = self.store.create_model_version(rig_key(rig), run_id,
                                                  measured.model_dump(mode="json"), figures)
        self.version += 1
        self.store.add_console_event("model_created", f"run {run_id} identified rig-model "
                                     f"version {created['id']} (not active until activated)",
                                     run_id=run_id, data={"version_id": created["id"]})

    def _refused(self, msg: Refused) -> None:
        log.warning("control process refused %s: %s", msg.command, msg.message)
        if msg.request_id is not None:
            request = self._requests.pop(msg.request_id, None)
            if request is not None:
                request.resolve(msg)
            return
        if msg.command != "StartRun":
            return
        run_id = msg.run_id if msg.run_id is not None else self.starting_run_id
        if run_id == self.starting_run_id:
            self.starting_run_id = None
        self.version += 1
        if run_id is None or msg.cause is RefusalCause.BUSY:
            return  # still queued: offered again at the next tick
        if msg.cause is RefusalCause.LATCHED:  # the stop reached the loop before the run
            latch = self.latch.reason if self.latch is not None else EMERGENCY_STOP
            self.store.set_status(run_id, RunStatus.ABORTED,
                                  reason=f"not started: the {latch} is latched")
        else:
            self.store.set_status(run_id, RunStatus.FAILED, reason=msg.message)

    def _replied(self, msg: Reply) -> None:
        request = self._requests.pop(msg.request_id, None)
        if msg.command == "ResetLatch":
            if request is not None and request.payload == self._latch_generation:
                self.latch = None
                self._clear_trip()
            else:  # a stop came after the reset was asked: the loop holds it again
                self.stop_now()
            self.version += 1
        elif msg.command == "SetRig" and request is not None:
            self.active = request.payload
            self.rig = self.active.rig
            self.version += 1
        if request is not None:
            request.resolve(msg)

    def _idle(self) -> None:
        """No run active or starting any more."""
        self.active_run_id = None
        self.starting_run_id = None
        self.current_step = None
        self.version += 1

    # --- a control process that exited -----------------------------------------------
    def restart_control(self) -> bool:
        """Replace a control process that has exited (see the module docstring): its exit
        is booked at once, a new one is spawned at most once per RESTART_BACKOFF_S. Returns
        whether a new one runs."""
        old = self.control
        if self._exit_handled is not old:
            self._book_exit(old)  # raises before it counts: tried again at the next tick
            self._exit_handled = old
        now = time.monotonic()
        if now - self._last_restart < RESTART_BACKOFF_S:
            return False
        self._last_restart = now
        old.stop(timeout=1.0)  # reaped, pipes closed
        new = self._spawn_control()
        ready = self._wait_ready(new, RESTART_TIMEOUT_S)
        with self._lock:
            if not ready or self._stop.is_set():
                new.stop(timeout=1.0)  # dead: the loop tries again after the back-off
                if not self._stop.is_set():
                    log.error("the new control process did not come up: trying again")
                return False
            self.control = new
            self.control_restarts += 1
            self.version += 1
            if self.latch is not None and new.latch is None:  # latched while it started
                new.send(EmergencyStop())
        self.store.add_console_event("control_restart", f"control process restarted (pid "
                                     f"{new.pid})", data={"restarts": self.control_restarts})
        return True

    def _book_exit(self, old: ControlProcess) -> None:
        """End what the exited process left: its run (failed, unless it ended it itself),
        the run it was offered (failed if it has rows, else cleared), the queue (cleared),
        the requests waiting for an answer, the live state."""
        self._take_messages(old)  # its last words: run_ended, exiting
        with self._lock:
            code = old.exitcode
            reason = self._exit_reason or (f"killed by signal {-code}" if code is not None
                                           and code < 0 else f"exit code {code}")
            self.last_control_exit = {"reason": reason, "exitcode": code, "at": _now()}
            self._exit_reason = None
            log.error("the control process exited (%s): restarting it", reason)
            ended = f"the control process exited during the run ({reason})"
            if self.active_run_id is not None:  # it died without ending the run
                self._end_lost_run(self.active_run_id, ended)
            elif self.starting_run_id is not None:
                run_id = self.starting_run_id
                if self.recorder.rows_seen:  # it ran: its rows are in the ring
                    self.store.set_status(run_id, RunStatus.RUNNING)
                    self._end_lost_run(run_id, ended)
                else:
                    self.store.set_status(run_id, RunStatus.ABORTED, reason="not started: "
                                          f"the control process exited ({reason})")
            for request in self._requests.values():
                request.resolve(None)
            self._requests.clear()
            self.control_state = EngineState.IDLE
            self.safe = False
            self.unsafe = "the control process exited: a new one is being started"
            self.timing = {}
            if self.latch is None:  # a trip the latch holds for stays shown until its reset
                self._clear_trip()
            self._idle()
            self._pending_clear = f"queue cleared: the control process exited ({reason})"
            self._cleared_by = None
            cleared = self._clear_pending()
        self.store.add_console_event("control_exit", f"the control process exited ({reason})",
                                     data={"exitcode": code, "cleared_runs": len(cleared)})

    def _end_lost_run(self, run_id: int, reason: str) -> None:
        lost = self.recorder.end(run_id, None)
        try:
            self.store.set_status(run_id, RunStatus.FAILED, current_step=None, reason=reason,
                                  samples_lost=lost)
        except InvalidTransition:
            log.exception("run %d could not be ended", run_id)

    def _spawn_control(self) -> ControlProcess:
        """A control process on the ring, spawned on the CPUs the server had before it left
        CONTROL_CPU (a child inherits the spawning thread's), so it can claim that CPU."""
        control = ControlProcess(self.ring.name, self.rig.model_dump(mode="json"), self.pace,
                                 latch=self.latch.reason if self.latch else None, io=self.io)
        with thread_cpus(self._cpus):
            control.start()
        return control

    def _wait_ready(self, control: ControlProcess, timeout_s: float) -> bool:
        """Whether `control` runs its loop within `timeout_s`; gives up at a stop."""
        deadline = time.monotonic() + timeout_s
        while control.is_alive() and not self._stop.is_set() and time.monotonic() < deadline:
            if control.wait_ready(timeout=0.5):
                return True
        return False
