"""The console side (server.bridge.rig_io.UdpRigIO) against a bridge the test answers by
hand: readings as the in-process rig gives them, misses, late replies, the link reported
lost after N misses in a row and back with the next reply, refusals, the handshake's
refusals (a version-1 bridge's among them), the thermocouples passed through (NaN too) and
a temperature no thermocouple reads discarded, the io URL; and the engine tripping into its
safe state on a rig I/O fault."""

from __future__ import annotations

import dataclasses
import math
import socket
import struct

import pytest

from tribo.controller.engine import Engine
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.rig_io import Measurement
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.controller.units import TWO_PI
from tribo.server.bridge import (
    BridgeAddress,
    BridgeError,
    UdpRigIO,
    connect,
    parse_io,
    parse_udp_url,
)
from tribo.server.bridge.protocol import (
    BOTH_DRIVES,
    MAGIC,
    WELCOME,
    Readings,
    Refused,
    Welcome,
    decode,
)
from tribo.server.bridge.rig_io import MAX_MISSED_PERIODS

LONG_TIMEOUT_S = 30.0  # a reply the test already sent is taken at once; this never expires

TORQUES = slice(TRACE_COLUMNS.index("vertical_torque_ref_nm"),
                TRACE_COLUMNS.index("disk_torque_ref_nm") + 1)
"""The trace row's two torque commands."""


def _fields(m: Measurement) -> tuple[float, ...]:
    return (m.normal_force_n, m.tangential_force_n, m.vertical_angle_rad,
            m.vertical_speed_rad_s, m.disk_motor_angle_rad, m.disk_motor_speed_rad_s,
            m.disk_angle_rad, m.disk_speed_rad_s)


def _temps(m: Measurement) -> tuple[float, float, float]:
    return (m.specimen_temp_c, m.disk_temp_c, m.load_cell_temp_c)


def _period(hand, io: UdpRigIO, v: float = 1.0, d: float = 0.2, answer: bool = True) -> bytes:
    """One period's request; answered (before the console reads) unless `answer` is False."""
    io.write(v, d)
    request = hand.request()
    if answer:
        hand.answer(request)
    return request


def test_readings_are_those_of_the_in_process_rig(hand_bridge):
    io = hand_bridge.connect(reply_timeout_s=LONG_TIMEOUT_S)
    sim = SimulatedRigIO(hand_bridge.rig, 0)
    first = io.read()
    assert _fields(first) == _fields(sim.read())
    assert _temps(first) == _temps(sim.read())  # the welcome's thermocouples
    assert all(math.isfinite(t) for t in _temps(first))
    for k in range(200):
        v, d = (3.0, 0.4) if k < 150 else (-2.0, 0.0)
        _period(hand_bridge, io, v, d)
        sim.write(v, d)
        got, want = io.read(), sim.read()
        assert _fields(got) == _fields(want)
        assert _temps(got) == _temps(want)
    assert io.replies == 200 and io.missed_replies == 0 and io.faults() == ()
    assert io.drive_status == BOTH_DRIVES
    stats = io.link_stats()
    assert stats["backend"] == "udp" and stats["replies"] == 200
    assert stats["rtt_window"] == 200 and stats["rtt_p99_ms"] is not None
    io.close()


def test_misses_late_replies_and_the_link_lost_after_n_in_a_row(hand_bridge):
    n = 5
    io = hand_bridge.connect(reply_timeout_s=LONG_TIMEOUT_S, max_missed_periods=n)
    _period(hand_bridge, io)
    good = _fields(io.read())
    before = hand_bridge.bridge.io.sensors.counts[0]
    io.reply_timeout_s = 0.0  # what is not there when read is missed
    withheld = _period(hand_bridge, io, answer=False)
    assert _fields(io.read()) == good  # a miss repeats the last good readings
    assert (io.missed_replies, io.consecutive_missed_replies) == (1, 1)
    # the reply turns up late, after the next request: discarded, the next one is taken
    io.reply_timeout_s = LONG_TIMEOUT_S
    io.write(1.0, 0.2)
    request = hand_bridge.request()
    hand_bridge.answer(withheld)
    hand_bridge.answer(request)
    io.read()
    assert io.late_replies == 1 and io.consecutive_missed_replies == 0
    # the speed after the gap is the count difference over the two periods the bridge
    # stepped, not over one
    rig = hand_bridge.rig
    after = hand_bridge.bridge.io.sensors.counts[0]
    assert after != before
    assert io.read().vertical_speed_rad_s == pytest.approx(
        (after - before) * TWO_PI / rig.vertical.encoder_counts_per_rev
        / (2 * rig.sampling.period_s), rel=1e-12)
    io.reply_timeout_s = 0.0
    for k in range(1, n + 1):
        assert io.faults() == ()
        _period(hand_bridge, io, answer=False)
        io.read()
        assert io.consecutive_missed_replies == k
    address = f"127.0.0.1:{hand_bridge.port}"
    assert io.faults() == (f"bridge {address}: no reply for {n} periods",)
    assert io.link_stats()["max_consecutive_missed"] == n
    io.reply_timeout_s = LONG_TIMEOUT_S
    _period(hand_bridge, io)
    io.read()
    assert io.faults() == ()  # the link is back with the next reply
    io.close()


def test_a_refusal_and_a_bridges_fault_bits_are_faults(hand_bridge):
    io = hand_bridge.connect(reply_timeout_s=0.05)
    request = _period(hand_bridge, io, answer=False)
    hand_bridge.send(Refused(decode(request).sequence, 1, 1, "torque limit exceeded").pack())
    io.read()
    assert io.faults() == (f"bridge 127.0.0.1:{hand_bridge.port} refused a request: "
                           "torque limit exceeded",)
    io.reply_timeout_s = LONG_TIMEOUT_S
    request = _period(hand_bridge, io, answer=False)
    r = decode(hand_bridge.bridge.handle(request))
    faulty = dataclasses.replace(r.readings, faults=0b0010)
    hand_bridge.send(Readings(r.sequence, r.session, faulty).pack())
    io.read()
    assert io.faults() == (f"bridge 127.0.0.1:{hand_bridge.port}: disk drive fault",)
    io.close()


def test_a_thermocouple_not_fitted_reads_nan_and_a_miss_repeats_the_temperatures(hand_bridge):
    io = hand_bridge.connect(reply_timeout_s=LONG_TIMEOUT_S)
    request = _period(hand_bridge, io, answer=False)
    r = decode(hand_bridge.bridge.handle(request))
    no_disk = dataclasses.replace(r.readings, specimen_temp_c=31.5, disk_temp_c=math.nan,
                                  load_cell_temp_c=24.25)
    hand_bridge.send(Readings(r.sequence, r.session, no_disk).pack())
    m = io.read()
    assert (m.specimen_temp_c, m.load_cell_temp_c) == (31.5, 24.25)
    assert math.isnan(m.disk_temp_c)
    io.reply_timeout_s = 0.0
    _period(hand_bridge, io, answer=False)
    m = io.read()  # missed: the last good readings again, temperatures included
    assert io.missed_replies == 1
    assert (m.specimen_temp_c, m.load_cell_temp_c) == (31.5, 24.25)
    assert math.isnan(m.disk_temp_c)
    io.close()


@pytest.mark.parametrize("bad", [math.inf, -300.0, 2500.0])
def test_a_temperature_no_thermocouple_reads_is_a_malformed_reply(hand_bridge, bad):
    """Treated as any malformed reply: discarded and counted, its period a miss (the last
    good readings again), the link lost after max_missed in a row, with the reason."""
    n = 3
    io = hand_bridge.connect(reply_timeout_s=LONG_TIMEOUT_S, max_missed_periods=n)
    _period(hand_bridge, io)
    good = io.read()
    good_fields, good_temps = _fields(good), _temps(good)
    io.reply_timeout_s = 0.05  # a bad reply is waited past: it is no reply
    for k in range(1, n + 1):
        request = _period(hand_bridge, io, answer=False)
        r = decode(hand_bridge.bridge.handle(request))
        broken = dataclasses.replace(r.readings, disk_temp_c=bad)
        hand_bridge.send(Readings(r.sequence, r.session, broken).pack())
        m = io.read()
        assert (_fields(m), _temps(m)) == (good_fields, good_temps)
        assert (io.malformed_replies, io.missed_replies, io.replies) == (k, k, 1)
    address = f"127.0.0.1:{hand_bridge.port}"
    assert io.faults() == (f"bridge {address}: no reply for {n} periods (the last reply was "
                           f"malformed: a READINGS datagram's disk_temp_c is {bad!r}: a "
                           "thermocouple reads NaN (not fitted) or -273.15 to 2000 degC)",)
    io.reply_timeout_s = LONG_TIMEOUT_S
    _period(hand_bridge, io)
    assert math.isfinite(io.read().disk_temp_c)
    assert io.faults() == ()  # back with the next good reply
    io.close()


def _welcome_with(data: bytes, specimen_temp_c: float) -> bytes:
    """The bridge's welcome `data`, its specimen temperature changed."""
    w = decode(data)
    return dataclasses.replace(w, readings=dataclasses.replace(
        w.readings, specimen_temp_c=specimen_temp_c)).pack()


def test_a_welcome_with_a_temperature_no_thermocouple_reads_fails_the_handshake(hand_bridge):
    real = hand_bridge.bridge
    real.handle = lambda data: _welcome_with(type(real).handle(real, data), -math.inf)
    with pytest.raises(BridgeError, match=r"answered the handshake with a bad datagram: a "
                       r"WELCOME datagram's specimen_temp_c is -inf"):
        hand_bridge.connect()


def test_a_version_1_bridge_is_refused_naming_both_versions(hand_bridge):
    """A bridge of version 1 (no thermocouples) answers in its own 112-byte layout: the
    console says which version it got and which it speaks."""
    real = hand_bridge.bridge

    def version_1(data: bytes) -> bytes:
        w = decode(type(real).handle(real, data))
        r = w.readings
        return struct.pack("<4sHHIIII4dHHIQ3q2d", MAGIC, 1, WELCOME, w.sequence, w.session,
                           w.capabilities, 0, w.period_s, w.vertical_counts_per_rev,
                           w.disk_motor_counts_per_rev, w.disk_counts_per_rev,
                           r.drive_status, r.faults, 0, r.bridge_periods,
                           r.vertical_motor_counts, r.disk_motor_counts, r.disk_counts,
                           r.normal_force_n, r.tangential_force_n)

    real.handle = version_1
    with pytest.raises(BridgeError, match=rf"bridge 127.0.0.1:{hand_bridge.port} speaks "
                       r"protocol version 1; this console speaks version 2"):
        hand_bridge.connect()


def test_disable_is_sent_and_a_disabled_rig_makes_no_torque(hand_bridge):
    io = hand_bridge.connect(reply_timeout_s=LONG_TIMEOUT_S)
    io.disable()
    assert not io.enabled
    io.write(5.0, 1.0)
    assert decode(hand_bridge.request()).drive_enable == 0
    io.enable()
    io.write(5.0, 1.0)
    assert decode(hand_bridge.request()).drive_enable == BOTH_DRIVES
    io.close()


def test_a_link_never_opened_says_so_sends_nothing_and_reads_nan(hand_bridge):
    io = UdpRigIO("127.0.0.1", hand_bridge.port, hand_bridge.rig, connect=False)
    assert io.faults() == (f"bridge 127.0.0.1:{hand_bridge.port}: not connected: no "
                           "handshake yet",)
    io.write(1.0, 1.0)
    assert io.requests_sent == 0
    assert all(x != x for x in _fields(io.read()))  # NaN: nothing is known of the rig
    io.close()


def test_a_bridge_that_does_not_answer_is_refused_naming_it():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    try:
        with pytest.raises(BridgeError, match=rf"bridge 127.0.0.1:{port}: no answer to the "
                           r"handshake within 0.2 s"):
            UdpRigIO("127.0.0.1", port, load_rig(None), hello_timeout_s=0.2)
    finally:
        silent.close()


def test_a_bridge_of_another_rig_or_that_cannot_reset_is_refused(hand_bridge):
    other = load_rig({"vertical": {"encoder_counts_per_rev": 40960}})
    with pytest.raises(BridgeError, match=r"does not match the rig file: vertical motor "
                       r"encoder \(counts/rev\): the bridge has 2e\+06, the rig file 40960"):
        hand_bridge.connect(rig=other)
    real = hand_bridge.bridge  # a bridge that says it cannot reset (a real rig's)
    welcome = Welcome

    def no_reset(data: bytes) -> bytes:
        w = decode(type(real).handle(real, data))
        return welcome(w.sequence, w.session, 0, w.period_s, w.vertical_counts_per_rev,
                       w.disk_motor_counts_per_rev, w.disk_counts_per_rev, w.readings).pack()

    real.handle = no_reset
    with pytest.raises(BridgeError, match="cannot reset its rig"):
        hand_bridge.connect(reset_seed=3)
    io = hand_bridge.connect()  # as it is: accepted
    assert not io.can_reset
    io.close()


@pytest.mark.parametrize("url, expected", [
    ("udp://127.0.0.1:9000", BridgeAddress("127.0.0.1", 9000)),
    ("udp://[::1]:9000?max_missed=3", BridgeAddress("::1", 9000, 3)),
    ("udp://rig.local:1?max_missed=10000&reply_timeout_ms=1.5",
     BridgeAddress("rig.local", 1, 10000, 0.0015)),
])
def test_io_urls(url, expected):
    assert parse_udp_url(url) == expected
    assert parse_io(url) == expected
    assert parse_io("sim") is None
    assert BridgeAddress("::1", 9).url == "udp://[::1]:9"


@pytest.mark.parametrize("url, message", [
    ("tcp://127.0.0.1:9000", "--io is 'sim' or udp://HOST:PORT"),
    ("udp://127.0.0.1", "a bridge is udp://HOST:PORT"),
    ("udp://127.0.0.1:0", "a bridge is udp://HOST:PORT"),
    ("udp://127.0.0.1:70000", "a bridge is udp://HOST:PORT"),
    ("udp://127.0.0.1:9000/x", "a bridge is udp://HOST:PORT"),
    ("udp://127.0.0.1:9000?max_missed=0", "max_missed is an integer from 1 to 10000"),
    ("udp://127.0.0.1:9000?max_missed=2.5", "max_missed is an integer"),
    ("udp://127.0.0.1:9000?max_missed=%C2%B2", "max_missed is an integer"),  # a superscript 2
    ("udp://127.0.0.1:9000?max_missed=" + "9" * 5000, "max_missed is an integer"),
    ("udp://127.0.0.1:9000?max_missed=1&max_missed=2", "given 2 times"),
    ("udp://127.0.0.1:9000?reply_timeout_ms=nan", "reply_timeout_ms is a number above 0"),
    ("udp://127.0.0.1:9000?timeout=1", "unknown option 'timeout'"),
])
def test_bad_io_urls_are_refused_naming_the_form(url, message):
    with pytest.raises(ValueError, match=message.replace("?", r"\?")):
        parse_io(url)


def test_connect_restarts_a_simulated_bridge_with_the_seed(hand_bridge):
    import threading

    def answer() -> None:
        data, peer = hand_bridge.sock.recvfrom(2048)
        hand_bridge.peer = peer
        hand_bridge.sock.sendto(hand_bridge.bridge.handle(data), peer)

    thread = threading.Thread(target=answer)
    thread.start()
    io = connect(f"udp://127.0.0.1:{hand_bridge.port}?max_missed=7", hand_bridge.rig, seed=9)
    thread.join()
    assert hand_bridge.bridge.seed == 9 and io.max_missed_periods == 7 and io.can_reset
    io.close()


class FaultyIO:
    """The simulated rig, whose faults the test sets (a lost link, a drive's fault)."""

    answering = True

    def __init__(self, rig) -> None:
        self.sim = SimulatedRigIO(rig, 0)
        self.fault: tuple[str, ...] = ()
        self.written: list[tuple[float, float]] = []

    period_s = property(lambda self: self.sim.period_s)
    enabled = property(lambda self: self.sim.enabled)

    def read(self) -> Measurement:
        return self.sim.read()

    def write(self, v: float, d: float) -> None:
        self.written.append((v, d))
        self.sim.write(v, d)

    def enable(self) -> None:
        self.sim.enable()

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        self.sim.disable(vertical, disk)

    def faults(self) -> tuple[str, ...]:
        return self.fault


@pytest.mark.parametrize("stopping", [False, True], ids=["running", "stopping"])
def test_a_rig_io_fault_trips_the_engine_drives_off_the_run_failed(stopping):
    rig = load_rig(None)
    io = FaultyIO(rig)
    engine = Engine(io, RigModel.build(rig))
    recipe = validate_recipe({"name": "r", "steps": [
        {"type": "touchdown", "force_n": 100},
        {"type": "disk_speed", "rpm": 33, "duration_s": 60}]}, rig)
    engine.start(recipe)
    while engine.step_index < 1:
        engine.step()
    for _ in range(100):
        engine.step()
    if stopping:
        engine.abort()
        engine.step()
        assert engine.state is EngineState.STOPPING
    io.fault = ("bridge 10.0.0.2:9000: no reply for 25 periods",)
    k = engine.k
    row = engine.step()
    assert engine.state is EngineState.IDLE and engine.status is RunStatus.FAILED
    assert engine.reason.startswith("interlock rig_io: bridge 10.0.0.2:9000: no reply for 25 "
                                    "periods")
    assert ("(while stopping after: aborted by the operator)" in engine.reason) is stopping
    assert engine.k == k + 1  # ended in the period the fault was seen
    assert not io.enabled and io.written[-1] == (0.0, 0.0) and row[TORQUES] == (0.0, 0.0)
    summary = engine.summary()
    assert summary["io_fault"] == io.fault[0]
    assert summary["steps"][-1]["error"] == "interlock rig_io: " + io.fault[0]
    assert summary["interlock"]["name"] == "rig_io"
    kinds = [e["kind"] for e in summary["events"]]
    assert kinds[-5:] == ["rig_fault", "interlock", "step_ended", "run_failed", "run_ended"]
    assert engine.unsafe_reason() == "the rig I/O reports: " + io.fault[0]
    engine.step()
    assert io.written[-1] == (0.0, 0.0)  # stays off
    io.fault = ()
    assert engine.unsafe_reason() is None or "rig I/O" not in engine.unsafe_reason()


def test_max_missed_default_is_documented():
    assert MAX_MISSED_PERIODS == 25


class _UnreachableSocket:
    """The UdpRigIO's socket, whose receives fail as after an ICMP host unreachable."""

    def __init__(self, sock: socket.socket) -> None:
        self._sock = sock

    def send(self, data: bytes) -> int:
        return self._sock.send(data)

    def recv(self, size: int) -> bytes:
        import errno

        raise OSError(errno.EHOSTUNREACH, "No route to host")

    def close(self) -> None:
        self._sock.close()


def test_an_icmp_error_during_the_handshake_is_no_answer_not_a_crash(hand_bridge):
    """A receive error (host or network unreachable) is no answer: the handshake fails
    with BridgeError and the link is down, as for a silent bridge (not an OSError out of
    the control process)."""
    io = hand_bridge.connect(reply_timeout_s=LONG_TIMEOUT_S)
    hand_bridge.send(b"TRBO")  # something to read, so that the poll wakes the receive
    io._sock = _UnreachableSocket(io._sock)
    with pytest.raises(BridgeError, match="no answer to the handshake within 0.2 s"):
        io.handshake(None, 0.2)
    assert io.faults() == (f"bridge 127.0.0.1:{hand_bridge.port}: no answer to the handshake "
                           "within 0.2 s (is `tribo plant` or the rig's bridge running "
                           "there?)",)
    io.close()
