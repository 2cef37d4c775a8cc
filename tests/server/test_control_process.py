"""The control process: runs, aborts and emergency stops end in the safe state with every
row of the run in the ring; the rig cannot change under a run; the loop paces itself in
real time; a lost heartbeat or a killed parent leaves no orphan and no rig in motion."""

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

from server.control_process import (
    HEARTBEAT_LOST,
    HEARTBEAT_TIMEOUT_S,
    Abort,
    ControlProcess,
    EmergencyStop,
    Heartbeat,
    SetRig,
    Shutdown,
    StartRun,
    _Inbox,
    _Outbox,
    parse_pace,
)
from server.ring import RING_COLUMNS, SampleRing
from tests.simrun import run_recipe

ROOT = Path(__file__).resolve().parents[2]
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
        self.messages: list[dict] = []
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

    def wait(self, predicate, timeout: float = 20.0) -> dict:
        """The first message after the last one waited for that satisfies `predicate`."""
        end = time.monotonic() + timeout
        while True:
            self.pump()
            for i in range(self.cursor, len(self.messages)):
                if predicate(self.messages[i]):
                    self.cursor = i + 1
                    return self.messages[i]
            assert time.monotonic() < end, f"timed out; messages: {self.messages[-5:]}"
            time.sleep(0.002)

    def wait_type(self, kind: str, timeout: float = 20.0, **match) -> dict:
        return self.wait(lambda m: m["type"] == kind
                         and all(m.get(k) == v for k, v in match.items()), timeout)

    def run_rows(self, run_id: int) -> np.ndarray:
        return np.concatenate(self.rows.get(run_id, [np.empty((0, len(COL)))]))

    def of(self, kind: str, run_id: int | None = None) -> list[dict]:
        return [m for m in self.messages if m["type"] == kind
                and (run_id is None or m.get("run_id") == run_id)]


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
def control_session(pace: str):
    """A ready control process of its own on a fresh ring; at the end it is stopped (its
    exit code then in `exit_code`) and what it sent meanwhile is read."""
    with SampleRing() as ring:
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
    for bad in ("slow", 0, -1.0, math.inf, True):
        with pytest.raises(ValueError):
            parse_pace(bad)


def test_a_short_run_streams_every_row_and_reports_its_end(fast):
    s = fast
    s.handle.send(StartRun(1, SHORT, {}, 3, None))
    started = s.wait_type("run_started", run_id=1)
    assert started["tuning"]["t_ef_s"] == pytest.approx(0.064)
    ended = s.wait_type("run_ended", run_id=1)
    s.pump()
    assert ended["status"] == "completed" and ended["reason"] is None
    summary = ended["summary"]
    json.dumps(ended, allow_nan=False)  # NaN figures came back as None
    assert summary["samples"] == 887  # touchdown 1.130 s + disk_speed 0.502 s + safe stop
    assert [st["type"] for st in summary["steps"]] == ["touchdown", "disk_speed", "safe_stop"]
    assert ended["profile"] is None and ended["stribeck"] is None
    _assert_safe(ended["truth"])

    rows = s.run_rows(1)
    assert s.dropped == 0
    _assert_contiguous(rows, summary["samples"])
    assert rows[:, COL["step"]].tolist() == sorted(rows[:, COL["step"]].tolist())
    assert set(rows[:, COL["step"]].tolist()) == {0.0, 1.0, 2.0}
    in_disk_step = rows[rows[:, COL["step"]] == 1]
    assert in_disk_step[:, COL["disk_speed_ref_rpm"]].max() == pytest.approx(33.0)
    # the same rig, recipe and seed run headless give the same trace, bit for bit
    headless = run_recipe(SHORT, seed=3)
    np.testing.assert_array_equal(rows[:, 2:], np.array(headless.rows, dtype=float))
    assert headless.summary["samples"] == summary["samples"]

    kinds = [m["kind"] for m in s.of("event", 1)]
    assert kinds[:2] == ["run_started", "step_started"]
    assert kinds[-1] == "run_ended" and "touchdown" in kinds
    assert kinds.count("step_started") == 3 and kinds.count("step_ended") == 3
    assert [e["kind"] for e in summary["events"]] == kinds  # none lost, none duplicated
    states = [(m["state"], m["run_id"], m["step"]) for m in s.of("state")]
    assert states[-4:] == [("running", 1, 0), ("running", 1, 1), ("stopping", 1, 2),
                           ("idle", None, None)]
    # between runs the idle rig keeps streaming, run_id -1
    time.sleep(0.05)
    latest = s.ring.latest()
    assert latest[COL["run_id"]] == -1 and latest[COL["seq"]] > rows[-1, COL["seq"]]


def test_abort_mid_run_ends_aborted_in_the_safe_state(fast):
    s = fast
    s.handle.send(StartRun(2, LONG, {}, 0, None))
    s.wait(lambda m: m["type"] == "state" and m["run_id"] == 2 and m["step"] == 1)
    s.handle.send(Abort(2, "operator pressed abort"))
    ended = s.wait_type("run_ended", run_id=2)
    s.pump()
    assert (ended["status"], ended["reason"]) == ("aborted", "operator pressed abort")
    assert ended["summary"]["steps"][-1]["type"] == "safe_stop"
    _assert_safe(ended["truth"])
    assert "run_aborted" in [m["kind"] for m in s.of("event", 2)]
    assert s.dropped == 0
    _assert_contiguous(s.run_rows(2), ended["summary"]["samples"])


def test_an_abort_of_another_run_is_refused_and_an_emergency_stop_is_not(fast):
    s = fast
    s.handle.send(StartRun(3, LONG, {}, 0, None))
    s.wait(lambda m: m["type"] == "state" and m["run_id"] == 3 and m["step"] == 1)
    s.handle.send(Abort(99, "wrong run"))
    error = s.wait_type("error", run_id=99)
    assert "not the active run" in error["message"]
    s.handle.send(StartRun(4, SHORT, {}, 0, None))  # one run at a time
    error = s.wait_type("error", run_id=4)
    assert "one run at a time" in error["message"]
    s.handle.send(SetRig({"vertical": {"lift_height_mm": 3.0}}))
    error = s.wait_type("error", command="SetRig")
    assert "cannot change" in error["message"]
    assert not s.of("run_ended", 3)  # the run went on
    s.handle.send(EmergencyStop())
    ended = s.wait_type("run_ended", run_id=3)
    s.pump()
    assert (ended["status"], ended["reason"]) == ("aborted", "emergency stop")
    _assert_safe(ended["truth"])
    _assert_contiguous(s.run_rows(3), ended["summary"]["samples"])
    assert not s.of("run_started", 4)


def test_a_recorded_profile_and_stribeck_curve_come_back_and_the_profile_can_be_reused(fast):
    s = fast
    recipe = {"name": "profile", "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "record_profile", "rpm": 6, "revolutions": 1},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 1.0,
         "periods": 3, "stribeck": True},
        {"type": "lift_off"}]}
    s.handle.send(StartRun(10, recipe, {}, 1, None))
    ended = s.wait_type("run_ended", run_id=10)
    assert ended["status"] == "completed", ended["reason"]
    profile = ended["profile"]
    assert len(profile["disk_angle_deg"]) == len(profile["vertical_angle_rad"]) == 360
    curve = ended["stribeck"]
    assert len(curve["sliding_speed_m_s"]) == len(curve["friction_coefficient"]) > 10
    assert ended["summary"]["stribeck_fit"] == curve["fit"]
    assert "profile_recorded" in [m["kind"] for m in s.of("event", 10)]

    # the stored profile lets the feedforward run without a record_profile step
    reuse = {"name": "reuse", "controller": {"feedforward": True}, "steps": [
        {"type": "touchdown", "force_n": 100}, {"type": "disk_speed", "rpm": 33,
                                                "duration_s": 0.2}]}
    s.handle.send(StartRun(11, reuse, {}, 1, None))
    assert "feedforward" in s.wait_type("error", run_id=11)["message"]
    s.handle.send(StartRun(12, reuse, {}, 1, profile))
    ended = s.wait_type("run_ended", run_id=12)
    assert ended["status"] == "completed", ended["reason"]
    assert ended["profile"]["vertical_angle_rad"] == profile["vertical_angle_rad"]


def test_refusals_while_idle(fast):
    s = fast
    s.handle.send(Abort(None, "nothing runs"))
    assert "no active run" in s.wait_type("error", command="Abort")["message"]
    s.handle.send(StartRun(5, {"name": "bad", "steps": [{"type": "force", "force_n": 50,
                                                           "duration_s": 1}]}, {}, 0, None))
    error = s.wait_type("error", run_id=5)
    assert error["errors"][0]["loc"] == ["steps", 0]
    s.handle.send(SetRig({"vertical": {"lift_height_mm": 3.0}}))
    s.wait_type("rig_set")
    s.handle.send(SetRig({"no_such_section": 1}))
    assert "failed" in s.wait_type("error", command="SetRig")["message"]
    s.handle.send(Heartbeat())
    assert not s.of("run_started", 5)
    with pytest.raises(TypeError):
        s.handle.send("StartRun")


def test_realtime_pace_holds_the_period_and_stop_ends_the_run_safely():
    with control_session("realtime") as s:
        s.handle.send(StartRun(1, LONG, {}, 0))
        s.wait_type("run_started")
        count0, t0 = s.ring.count, time.monotonic()
        timing = s.wait_type("timing", timeout=5.0)
        rate = (s.ring.count - count0) / (time.monotonic() - t0)
    assert s.exit_code == 0
    assert set(timing) >= {"p50_ms", "p99_ms", "max_ms", "missed", "periods", "fifo"}
    assert isinstance(timing["fifo"], bool)
    assert 400 <= timing["periods"] <= 600  # about one second of 2 ms periods
    assert timing["p50_ms"] == pytest.approx(2.0, abs=0.05)
    assert timing["p99_ms"] < 5.0  # sane, not a timing target (see the benchmark)
    assert timing["missed"] < 10
    assert 400 < rate < 600
    (ended,) = s.of("run_ended", 1)
    assert (ended["status"], ended["reason"]) == ("aborted", "control process shut down")
    _assert_safe(ended["truth"])
    _assert_contiguous(s.run_rows(1), ended["summary"]["samples"])


def test_the_message_outbox_never_blocks_and_loses_only_timing():
    """A parent that does not read: the child's writes never block, events wait in the
    outbox, timing messages are dropped meanwhile, and all the rest arrives in order."""
    read_fd, write_fd = os.pipe()
    out = _Outbox(write_fd)
    inbox = _Inbox(Connection(read_fd))
    try:
        t0 = time.perf_counter()
        big = {"type": "event", "data": list(range(20_000))}  # ~60 kB pickled
        for i in range(40):  # well beyond any pipe buffer
            out.put({**big, "i": i})
            out.flush()
            out.put({"type": "timing", "i": i}, droppable=True)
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
    events = [m["i"] for m in got if m["type"] == "event"]
    assert events == list(range(40))
    assert len([m for m in got if m["type"] == "timing"]) == 40 - out.dropped


def test_a_lost_heartbeat_puts_the_rig_safe_and_the_child_exits():
    with control_session("fast") as s:
        handle = s.handle
        handle.send(StartRun(7, LONG, {}, 0, None))
        s.wait(lambda m: m["type"] == "state" and m["run_id"] == 7 and m["step"] == 1)
        handle.pause_heartbeat()
        t0 = time.monotonic()
        while handle.is_alive() and time.monotonic() - t0 < 5.0 + HEARTBEAT_TIMEOUT_S:
            s.pump()
            time.sleep(0.002)
        gone_after = time.monotonic() - t0
        s.pump()
    print(f"child gone {gone_after:.3f} s after the last heartbeat")
    assert not handle.is_alive() and s.exit_code == 0
    # HEARTBEAT_TIMEOUT_S after the last heartbeat (a late heartbeat is not a dead server)
    assert HEARTBEAT_TIMEOUT_S - 0.3 < gone_after < HEARTBEAT_TIMEOUT_S + 1.0
    (ended,) = s.of("run_ended", 7)
    assert (ended["status"], ended["reason"]) == ("failed", HEARTBEAT_LOST)
    _assert_safe(ended["truth"])
    assert s.messages[-1] == {"type": "exiting", "reason": HEARTBEAT_LOST}
    assert s.dropped == 0
    _assert_contiguous(s.run_rows(7), ended["summary"]["samples"])


PARENT = textwrap.dedent("""
    import sys, time
    from server.control_process import ControlProcess, StartRun
    from server.ring import SampleRing
    ring = SampleRing()
    handle = ControlProcess(ring.name, {}, "fast")
    handle.start()
    assert handle.wait_ready(60)
    handle.send(StartRun(1, {"name": "long", "steps": [
        {"type": "touchdown", "force_n": 100},
        {"type": "disk_speed", "rpm": 33, "duration_s": 3600}]}, {}, 0))
    handle.wait_for(lambda m: m["type"] == "state" and m["step"] == 1, 30)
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
        end = time.monotonic() + 60
        while not info.exists() or not info.read_text():
            assert parent.poll() is None and time.monotonic() < end
            time.sleep(0.02)
        pid_text, ring_name = info.read_text().split()
        child = int(pid_text)
        ring = SampleRing.attach(ring_name)
        assert _alive(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        t0 = time.monotonic()
        while _alive(child) and time.monotonic() - t0 < 3.0:
            time.sleep(0.01)
        gone_after = time.monotonic() - t0
        print(f"child gone {gone_after:.3f} s after its parent was killed")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    assert not _alive(child)
    assert gone_after < 2.0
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
