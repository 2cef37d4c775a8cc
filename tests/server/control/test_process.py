"""The control process: runs, aborts and emergency stops end in the safe state with every
row of the run in the ring; the emergency stop latches until a reset the loop accepts; the
rig cannot change under a run; the loop paces itself in real time, and in fast pace waits
for a recorder a ring behind; a lost heartbeat or a killed parent leaves no orphan and no
rig in motion."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np
import pytest

from tests.simrun import run_recipe
from tests.waiting import wait_until
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.server.control.commands import (
    Abort,
    EmergencyStop,
    Heartbeat,
    ResetLatch,
    SetRig,
    Shutdown,
    StartRun,
)
from tribo.server.control.framing import Inbox, Outbox
from tribo.server.control.loop import HEARTBEAT_LOST, HEARTBEAT_TIMEOUT_S
from tribo.server.control.messages import (
    Exiting,
    RefusalCause,
    Refused,
    Reply,
    RunEnded,
    RunEvent,
    RunStarted,
    StateChanged,
    Timing,
)
from tribo.server.control.pace import parse_pace
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import RING_COLUMNS, SampleRing

ROOT = Path(__file__).resolve().parents[3]
COL = {name: i for i, name in enumerate(RING_COLUMNS)}
PERIOD_S = 0.002
RPM = 2.0 * math.pi / 60.0

SHORT = {"name": "short", "steps": [{"type": "touchdown", "force_n": 100},
                                    {"type": "disk_speed", "rpm": 33, "duration_s": 0.5}]}
LONG = {"name": "long", "steps": [{"type": "touchdown", "force_n": 100},
                                  {"type": "disk_speed", "rpm": 33, "duration_s": 3600}]}


class Session:
    """Drives a ControlProcess and keeps reading its messages and the ring rows of the
    runs (the fast loop writes idle rows at ~60 kHz: the ring must be drained meanwhile)."""

    def __init__(self, handle: ControlProcess, ring: SampleRing) -> None:
        self.handle, self.ring = handle, ring
        self.seq = ring.count
        self.messages: list = []
        self.cursor = 0
        self.rows: dict[int, list[np.ndarray]] = {}
        self.dropped = 0
        self.exit_code: int | None = None  # set by control_session once stopped

    def pump(self) -> None:
        rows, self.seq, lost = self.ring.read_since(self.seq)
        self.dropped += lost
        for run_id in np.unique(rows[:, COL["run_id"]]):
            if run_id >= 0:
                self.rows.setdefault(int(run_id), []).append(
                    rows[rows[:, COL["run_id"]] == run_id])
        self.messages.extend(self.handle.poll_messages())

    def wait(self, predicate, timeout: float = 20.0):
        """The first message after the last one waited for that satisfies `predicate`."""
        def found() -> tuple | None:
            self.pump()
            for i in range(self.cursor, len(self.messages)):
                if predicate(self.messages[i]):
                    self.cursor = i + 1
                    return (self.messages[i],)
            return None

        return wait_until(found, timeout, lambda: f"the message; the last: {self.messages[-5:]}",
                          interval_s=0.002)[0]

    def wait_type(self, kind: type, timeout: float = 20.0, **match):
        return self.wait(lambda m: isinstance(m, kind)
                         and all(getattr(m, k, None) == v for k, v in match.items()), timeout)

    def run_rows(self, run_id: int) -> np.ndarray:
        return np.concatenate(self.rows.get(run_id, [np.empty((0, len(COL)))]))

    def of(self, kind: type, run_id: int | None = None) -> list:
        return [m for m in self.messages if isinstance(m, kind)
                and (run_id is None or getattr(m, "run_id", None) == run_id)]

    def wait_step(self, run_id: int, step: int):
        return self.wait(lambda m: isinstance(m, StateChanged) and m.run_id == run_id
                         and m.step == step)


def _assert_safe(truth: dict) -> None:
    assert truth["in_contact"] is False
    assert truth["normal_force_n"] == 0.0
    assert abs(truth["disk_speed_rad_s"]) < 0.1 * RPM
    assert truth["vertical_speed_rad_s"] == 0.0


def _assert_contiguous(rows: np.ndarray, samples: int) -> None:
    assert len(rows) == samples
    np.testing.assert_allclose(rows[:, COL["t_s"]], np.arange(samples) * PERIOD_S,
                               rtol=0, atol=1e-9)
    seqs = rows[:, COL["seq"]]
    np.testing.assert_array_equal(seqs, np.arange(seqs[0], seqs[0] + samples))


@contextlib.contextmanager
def control_session(pace: str, capacity: int | None = None):
    """A ready control process of its own on a fresh ring; at the end it is stopped (its
    exit code then in `exit_code`) and what it sent meanwhile is read."""
    with SampleRing(**({"capacity": capacity} if capacity else {})) as ring:
        handle = ControlProcess(ring.name, {}, pace)
        handle.start()
        s = Session(handle, ring)
        try:
            assert handle.wait_ready(60)
            yield s
        finally:
            s.exit_code = handle.stop()
            s.pump()


@pytest.fixture(scope="module")
def fast():
    with control_session("fast") as s:
        yield s
    assert s.exit_code == 0


def test_pace_parsing():
    assert parse_pace("realtime") == 1.0 and parse_pace("fast") is None
    assert parse_pace(2) == 2.0 and parse_pace("0.5") == 0.5
    assert parse_pace(1000) == 1000.0
    for bad in ("slow", 0, -1.0, math.inf, True, 1001, "nan"):
        with pytest.raises(ValueError):
            parse_pace(bad)


def test_a_short_run_streams_every_row_and_reports_its_end(fast):
    s = fast
    s.handle.send(StartRun(1, SHORT, {}, 3, None))
    started = s.wait_type(RunStarted, run_id=1)
    assert started.tuning["t_ef_s"] == pytest.approx(0.064)
    ended = s.wait_type(RunEnded, run_id=1)
    s.pump()
    assert ended.status is RunStatus.COMPLETED and ended.reason is None
    summary = ended.summary
    json.dumps(dataclasses.asdict(ended), allow_nan=False)  # NaN figures came back as None
    assert 800 < summary["samples"] < 950  # touchdown ~1.1 s, disk_speed 0.5 s, safe stop
    assert [st["type"] for st in summary["steps"]] == ["touchdown", "disk_speed", "safe_stop"]
    assert ended.profile is None and ended.stribeck is None
    _assert_safe(ended.truth)

    rows = s.run_rows(1)
    assert s.dropped == 0
    _assert_contiguous(rows, summary["samples"])
    steps = rows[:, COL["step"]]
    assert steps.tolist() == sorted(steps.tolist())
    assert set(steps.tolist()) == {0.0, 1.0, 2.0}
    # each row is labelled with the step whose references it carries: the disk_speed
    # step's reference is 33 rpm on every one of its rows and on no other
    disk_ref = rows[:, COL["disk_speed_ref_rpm"]]
    assert np.all(disk_ref[steps == 1] == pytest.approx(33.0))
    assert np.all(disk_ref[steps != 1] == 0.0)
    assert np.all(rows[steps == 2, COL["normal_force_ref_n"]] == 0.0)
    assert np.all(rows[steps != 2, COL["normal_force_ref_n"]] == 100.0)
    # the same rig, recipe, seed and (nominal) model run headless give the same trace, bit
    # for bit
    headless = run_recipe(SHORT, seed=3, nominal=True)
    np.testing.assert_array_equal(rows[:, 2:], np.array(headless.rows, dtype=float))
    assert headless.summary["samples"] == summary["samples"]

    kinds = [m.kind for m in s.of(RunEvent, 1)]
    assert kinds[:2] == ["run_started", "step_started"]
    assert kinds[-1] == "run_ended" and "touchdown" in kinds
    assert kinds.count("step_started") == 3 and kinds.count("step_ended") == 3
    assert [e["kind"] for e in summary["events"]] == kinds  # none lost, none duplicated
    states = [(m.state, m.run_id, m.step) for m in s.of(StateChanged)]
    assert states[-4:] == [(EngineState.RUNNING, 1, 0), (EngineState.RUNNING, 1, 1),
                           (EngineState.STOPPING, 1, 2), (EngineState.IDLE, None, None)]
    # between runs the idle rig keeps streaming, run_id -1, step -1
    wait_until(lambda: s.ring.latest()[COL["seq"]] > rows[-1, COL["seq"]], 5,
               "the idle rig's rows after the run", interval_s=0.002)
    latest = s.ring.latest()
    assert latest[COL["run_id"]] == -1 and latest[COL["step"]] == -1
    assert latest[COL["seq"]] > rows[-1, COL["seq"]]


def test_abort_mid_run_ends_aborted_in_the_safe_state(fast):
    s = fast
    s.handle.send(StartRun(2, LONG, {}, 0, None))
    s.wait_step(2, 1)
    s.handle.send(Abort(2, "operator pressed abort"))
    ended = s.wait_type(RunEnded, run_id=2)
    s.pump()
    assert (ended.status, ended.reason) == (RunStatus.ABORTED, "operator pressed abort")
    assert ended.summary["steps"][-1]["type"] == "safe_stop"
    _assert_safe(ended.truth)
    assert "run_aborted" in [m.kind for m in s.of(RunEvent, 2)]
    assert s.dropped == 0
    _assert_contiguous(s.run_rows(2), ended.summary["samples"])


def test_refusals_during_a_run_and_the_emergency_stop_latch(fast):
    s = fast
    s.handle.send(StartRun(3, LONG, {}, 0, None))
    s.wait_step(3, 1)
    s.handle.send(Abort(99, "wrong run"))
    refused = s.wait_type(Refused, run_id=99)
    assert refused.cause is RefusalCause.INVALID and "not the active run" in refused.message
    s.handle.send(StartRun(4, SHORT, {}, 0, None))  # one run at a time
    refused = s.wait_type(Refused, run_id=4)
    assert refused.cause is RefusalCause.BUSY and "one run at a time" in refused.message
    s.handle.send(SetRig({"vertical": {"lift_height_mm": 3.0}}, 41))
    refused = s.wait_type(Refused, request_id=41)
    assert refused.cause is RefusalCause.BUSY and "cannot change" in refused.message
    assert not s.of(RunEnded, 3)  # the run went on
    s.handle.send(EmergencyStop())
    s.handle.send(ResetLatch(42))  # at once: the safe stop has only just begun
    assert s.wait(lambda m: isinstance(m, StateChanged) and m.latch is not None).latch == (
        "emergency stop")
    refused = s.wait_type(Refused, request_id=42)
    assert refused.cause is RefusalCause.UNSAFE and "safe stop" in refused.message
    ended = s.wait_type(RunEnded, run_id=3)
    s.pump()
    assert (ended.status, ended.reason) == (RunStatus.ABORTED, "emergency stop")
    _assert_safe(ended.truth)
    _assert_contiguous(s.run_rows(3), ended.summary["samples"])
    assert not s.of(RunStarted, 4)
    # latched: nothing starts until a reset the loop accepts, once the rig is safe
    s.handle.send(StartRun(5, SHORT, {}, 0, None))
    refused = s.wait_type(Refused, run_id=5)
    assert refused.cause is RefusalCause.LATCHED and "latched" in refused.message
    state = s.of(StateChanged)[-1]  # the latest: after the run's end, idle and safe
    assert (state.state, state.safe, state.latch) == (EngineState.IDLE, True, "emergency stop")
    s.handle.send(ResetLatch(43))
    assert s.wait_type(Reply, request_id=43).command == "ResetLatch"
    s.wait(lambda m: isinstance(m, StateChanged) and m.latch is None)
    s.handle.send(ResetLatch(44))  # nothing latched any more: safe, nothing to release
    assert s.wait_type(Reply, request_id=44).command == "ResetLatch"
    s.handle.send(StartRun(6, SHORT, {}, 0, None))
    assert s.wait_type(RunEnded, run_id=6).status is RunStatus.COMPLETED
    assert not s.of(RunStarted, 5)


def test_an_emergency_stop_while_idle_latches_too(fast):
    s = fast
    s.handle.send(EmergencyStop())
    s.wait(lambda m: isinstance(m, StateChanged) and m.latch == "emergency stop")
    s.handle.send(StartRun(20, SHORT, {}, 0, None))
    assert s.wait_type(Refused, run_id=20).cause is RefusalCause.LATCHED
    s.handle.send(ResetLatch(45))
    s.wait_type(Reply, request_id=45)
    s.wait(lambda m: isinstance(m, StateChanged) and m.latch is None)


def test_a_recorded_profile_and_stribeck_curve_come_back_and_the_profile_can_be_reused(fast):
    s = fast
    recipe = {"name": "profile", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "record_profile", "rpm": 6, "revolutions": 1},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
         "periods": 3, "stribeck": True},
        {"type": "lift_off"}]}
    s.handle.send(StartRun(10, recipe, {}, 1, None))
    ended = s.wait_type(RunEnded, run_id=10)
    assert ended.status is RunStatus.COMPLETED, ended.reason
    profile = ended.profile
    assert len(profile["disk_angle_deg"]) == len(profile["vertical_angle_rad"]) == 360
    curve = ended.stribeck
    assert len(curve["sliding_speed_m_s"]) == len(curve["friction_coefficient"]) > 10
    assert ended.summary["stribeck_fit"] == curve["fit"]
    assert "profile_recorded" in [m.kind for m in s.of(RunEvent, 10)]

    # the stored profile lets the feedforward run without a record_profile step
    reuse = {"name": "reuse", "controller": {"feedforward": True}, "steps": [
        {"type": "touchdown", "force_n": 100}, {"type": "disk_speed", "rpm": 33,
                                                "duration_s": 0.2}]}
    s.handle.send(StartRun(11, reuse, {}, 1, None))
    assert "feedforward" in s.wait_type(Refused, run_id=11).message
    s.handle.send(StartRun(12, reuse, {}, 1, profile))
    ended = s.wait_type(RunEnded, run_id=12)
    assert ended.status is RunStatus.COMPLETED, ended.reason
    assert ended.profile["vertical_angle_rad"] == profile["vertical_angle_rad"]


def test_refusals_while_idle(fast):
    s = fast
    s.handle.send(Abort(None, "nothing runs"))
    assert "no active run" in s.wait_type(Refused, command="Abort").message
    s.handle.send(StartRun(5, {"name": "bad", "steps": [{"type": "force", "force_n": 50,
                                                           "duration_s": 1}]}, {}, 0, None))
    refused = s.wait_type(Refused, run_id=5)
    assert refused.cause is RefusalCause.INVALID
    assert refused.errors[0]["loc"] == ["steps", 0]
    s.handle.send(SetRig({"vertical": {"lift_height_mm": 3.0}}, 51))
    assert s.wait_type(Reply, request_id=51).command == "SetRig"
    s.handle.send(SetRig({"no_such_section": 1}, 52))
    refused = s.wait_type(Refused, request_id=52)
    assert refused.cause is RefusalCause.INVALID and "no_such_section" in refused.message
    s.handle.send(Heartbeat())
    s.handle.send(SetRig({}, 53))
    s.wait_type(Reply, request_id=53)
    with pytest.raises(TypeError):
        s.handle.send("StartRun")


def test_realtime_pace_holds_the_period_and_stop_ends_the_run_safely():
    with control_session("realtime") as s:
        s.handle.send(StartRun(1, LONG, {}, 0))
        s.wait_type(RunStarted)
        count0, t0 = s.ring.count, time.monotonic()
        timing = s.wait_type(Timing, timeout=5.0)
        rate = (s.ring.count - count0) / (time.monotonic() - t0)
    assert s.exit_code == 0
    assert isinstance(timing.fifo, bool)
    # paced, not flat out (a fast loop writes 100 000 rows/s); how well it holds 2 ms on
    # this machine is the benchmark's to say, not a test's
    assert 0 < rate < 550 and timing.periods > 0
    assert timing.p50_ms >= 1.9  # never faster than the period
    assert 0 <= timing.missed <= timing.periods and timing.waited == 0  # never waits
    (ended,) = s.of(RunEnded, 1)
    assert (ended.status, ended.reason) == (RunStatus.ABORTED, "control process shut down")
    _assert_safe(ended.truth)
    _assert_contiguous(s.run_rows(1), ended.summary["samples"])


def test_fast_pace_waits_for_a_recorder_a_ring_behind():
    """The recorder holds the ring: a fast loop stops writing a ring ahead of it and goes
    on when it reads, so no row of the run is overwritten unread."""
    capacity = 4096
    with control_session("fast", capacity=capacity) as s:
        ring = s.ring
        held = ring.count
        ring.hold(held)  # a recorder that reads nothing yet
        s.handle.send(StartRun(30, LONG, {}, 0))
        s.wait_type(RunStarted, run_id=30)

        def ring_full() -> bool:
            s.messages.extend(s.handle.poll_messages())
            return ring.count - held >= capacity - 1

        wait_until(ring_full, 20, "the ring full up to the recorder's row", interval_s=0.01)
        stalled = ring.count
        time.sleep(0.3)  # a fast loop writes ~30000 rows in that time: it must not
        assert ring.count == stalled == held + capacity - 1
        rows, seq, dropped = ring.read_since(held)
        assert dropped == 0 and len(rows) == capacity - 1
        ring.hold(seq)  # read: the loop goes on
        wait_until(lambda: ring.count >= stalled + capacity // 2, 20,
                   "the loop going on once the rows were read", interval_s=0.01)
        s.seq = seq
        ring.hold(10**15)  # stop holding it back
        s.wait(lambda m: isinstance(m, Timing) and m.waited > 0, timeout=10)
        s.handle.send(Abort(30))
        ended = s.wait_type(RunEnded, run_id=30)
    assert ended.status is RunStatus.ABORTED


def test_the_message_outbox_never_blocks_and_loses_only_timing():
    """A parent that does not read: the child's writes never block, events wait in the
    outbox, timing messages are dropped meanwhile, and all the rest arrives in order."""
    read_fd, write_fd = os.pipe()
    out = Outbox(write_fd)
    inbox = Inbox(Connection(read_fd))
    big = list(range(20_000))  # ~60 kB pickled

    def timing(i: int) -> Timing:
        return Timing(None, None, None, None, None, 0, i, 0, 0, 0, False, None, "fast", 0)

    try:
        t0 = time.perf_counter()
        for i in range(40):  # well beyond any pipe buffer
            out.put(RunEvent(1, float(i), "big", 0, "", {"data": big}))
            out.flush()
            out.put(timing(i), droppable=True)
        assert time.perf_counter() - t0 < 1.0  # nothing blocked
        assert out.pending and out.dropped > 0
        got = []
        while out.pending:
            got += inbox.read()
            out.flush()
        got += inbox.read()
    finally:
        os.close(write_fd)
        inbox.conn.close()
    events = [m.t_s for m in got if isinstance(m, RunEvent)]
    assert events == list(range(40))
    assert len([m for m in got if isinstance(m, Timing)]) == 40 - out.dropped


def test_a_lost_heartbeat_puts_the_rig_safe_and_the_child_exits():
    with control_session("fast") as s:
        handle = s.handle
        handle.send(StartRun(7, LONG, {}, 0, None))
        s.wait_step(7, 1)
        handle.pause_heartbeat()
        t0 = time.monotonic()

        def gone() -> bool:
            s.pump()
            return not handle.is_alive()

        wait_until(gone, 30.0 + HEARTBEAT_TIMEOUT_S, "the child gone without heartbeats",
                   interval_s=0.002)
        gone_after = time.monotonic() - t0
        s.pump()
    print(f"child gone {gone_after:.3f} s after the last heartbeat")
    assert not handle.is_alive() and s.exit_code == 0
    # HEARTBEAT_TIMEOUT_S after the last heartbeat (a late heartbeat is not a dead server)
    assert HEARTBEAT_TIMEOUT_S - 0.3 < gone_after  # a late heartbeat is not a dead server
    (ended,) = s.of(RunEnded, 7)
    assert (ended.status, ended.reason) == (RunStatus.FAILED, HEARTBEAT_LOST)
    _assert_safe(ended.truth)
    assert s.messages[-1] == Exiting(HEARTBEAT_LOST)
    assert s.dropped == 0
    _assert_contiguous(s.run_rows(7), ended.summary["samples"])


PARENT = textwrap.dedent("""
    import sys, time
    from tribo.server.control.commands import StartRun
    from tribo.server.control.process import ControlProcess
    from tribo.server.control.ring import SampleRing
    ring = SampleRing()
    handle = ControlProcess(ring.name, {}, "fast")
    handle.start()
    assert handle.wait_ready(60)
    handle.send(StartRun(1, {"name": "long", "steps": [
        {"type": "touchdown", "force_n": 100},
        {"type": "disk_speed", "rpm": 33, "duration_s": 3600}]}, {}, 0))
    handle.wait_for(lambda m: getattr(m, "step", None) == 1, 30)
    with open(sys.argv[1], "w") as f:
        f.write(f"{handle.pid} {ring.name}")
    time.sleep(120)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # an exited child nobody reaped yet is a zombie: gone for our purpose
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_a_killed_parent_leaves_no_orphan(tmp_path):
    info = tmp_path / "child"
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(info)], cwd=ROOT,
                              stderr=subprocess.DEVNULL)
    try:

        def child_info() -> str:
            text = info.read_text() if info.exists() else ""
            assert text or parent.poll() is None, "the parent exited before its child started"
            return text

        wait_until(child_info, 60, "the child's pid and ring name", interval_s=0.02)
        pid_text, ring_name = info.read_text().split()
        child = int(pid_text)
        ring = SampleRing.attach(ring_name)
        assert _alive(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        t0 = time.monotonic()
        wait_until(lambda: not _alive(child), 30.0, "the child gone after its parent",
                   interval_s=0.01)
        gone_after = time.monotonic() - t0
        print(f"child gone {gone_after:.3f} s after its parent was killed")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    assert not _alive(child)  # it noticed its parent's death by itself
    last = ring.latest()  # the run's last row: the safe stop finished
    ring.close()
    assert last[COL["run_id"]] == 1 and last[COL["step"]] == 2
    assert abs(last[COL["disk_speed_rpm"]]) < 0.1
    assert last[COL["normal_force_ref_n"]] == 0.0 and abs(last[COL["normal_force_n"]]) < 5.0


def test_commands_are_small_frozen_values():
    cmd = StartRun(1, SHORT, {}, 0)
    assert cmd.profile is None and cmd == StartRun(1, SHORT, {}, 0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.run_id = 2
    assert Shutdown() == Shutdown() and Abort(None).reason == "aborted by the operator"
