"""The bridge side (server.bridge.plant.PlantBridge), without a socket: sessions, the
sequence rules, the refusals, and a plant that computes what the in-process rig computes."""

from __future__ import annotations

import math
import struct

import pytest

from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig
from tribo.server.bridge.plant import PlantBridge
from tribo.server.bridge.protocol import (
    BOTH_DRIVES,
    CAN_RESET,
    DISK_DRIVE,
    HELLO_RESET,
    VERSION,
    Cycle,
    Hello,
    RawReadings,
    Readings,
    Refused,
    Welcome,
    decode,
)

RIG = load_rig(None)


@pytest.fixture(scope="module")
def bridge() -> PlantBridge:
    return PlantBridge(RIG, 0)


def _hello(b: PlantBridge, session: int, sequence: int = 100, seed: int | None = None):
    flags, s = (0, 0) if seed is None else (HELLO_RESET, seed)
    return decode(b.handle(Hello(sequence, session, flags, s).pack()))


def _cycle(b: PlantBridge, session: int, sequence: int, v: float = 0.0, d: float = 0.0,
           enable: int = BOTH_DRIVES):
    reply = b.handle(Cycle(sequence, session, enable, v, d).pack())
    return None if reply is None else decode(reply)


def test_a_hello_opens_a_session_with_the_rigs_facts(bridge):
    w = _hello(bridge, 11, seed=3)
    assert isinstance(w, Welcome)
    assert (w.sequence, w.session, w.capabilities) == (100, 11, CAN_RESET)
    assert (w.period_s, w.vertical_counts_per_rev, w.disk_motor_counts_per_rev,
            w.disk_counts_per_rev) == (RIG.sampling.period_s, RIG.vertical.encoder_counts_per_rev,
                                       RIG.disk.motor_encoder_counts_per_rev,
                                       RIG.disk.disk_encoder_counts_per_rev)
    assert w.readings.bridge_periods == 0 and w.readings.drive_status == BOTH_DRIVES
    # the thermocouples of the simulated rig, at the start: the room's temperature
    ambient = RIG.thermal.ambient_temp_c
    for t in (w.readings.specimen_temp_c, w.readings.disk_temp_c, w.readings.load_cell_temp_c):
        assert abs(t - ambient) < 10 * RIG.thermal.thermocouple_noise_c  # 10 sigma


def test_cycles_step_once_each_repeats_are_answered_again_older_ones_ignored(bridge):
    _hello(bridge, 21, sequence=7, seed=0)
    c0 = bridge.counters.cycles
    r8 = _cycle(bridge, 21, 8, 0.5, 0.1)
    assert isinstance(r8, Readings) and (r8.sequence, r8.session) == (8, 21)
    assert r8.readings.bridge_periods == 1
    again = _cycle(bridge, 21, 8, 9.0, 9.0)  # a repeat: the stored reply, no step
    assert again == r8 and bridge.counters.cycles == c0 + 1
    r10 = _cycle(bridge, 21, 10)  # a gap (9 lost on the way) is stepped once
    assert r10.readings.bridge_periods == 2
    assert _cycle(bridge, 21, 9) is None  # older than the last: ignored, counted
    assert bridge.counters.stale >= 1
    assert _cycle(bridge, 21, 7) is None  # the hello's own sequence: nothing to answer


def test_sequences_wrap(bridge):
    _hello(bridge, 31, sequence=2**32 - 1, seed=0)
    r = _cycle(bridge, 31, 0)
    assert isinstance(r, Readings) and r.readings.bridge_periods == 1


def test_a_repeated_hello_changes_nothing_a_new_session_supersedes(bridge):
    _hello(bridge, 41, sequence=1, seed=0)
    _cycle(bridge, 41, 2)
    w = _hello(bridge, 41, sequence=1, seed=5)  # a retransmission: no reset
    assert w.readings.bridge_periods == 1
    _hello(bridge, 42, sequence=50)  # another console: no reset asked, the rig goes on
    old = _cycle(bridge, 41, 3)
    assert isinstance(old, Refused) and "superseded" in old.reason
    assert _cycle(bridge, 42, 51).readings.bridge_periods == 2


@pytest.mark.parametrize("datagram, reason", [
    (Cycle(1, 999, 3, 0.0, 0.0).pack(), "superseded"),
    (Hello(1, 0).pack(), "session 0 is not a session"),
    (Readings(1, 1, RawReadings(3, 0, 0, 0, 0, 0, 0.0, 0.0)).pack(), "does not take READINGS"),
    (Cycle(1, 1, 3, 0.0, 0.0).pack()[:-1], "40 bytes, got 39"),
])
def test_what_the_bridge_will_not_serve_is_refused_with_the_reason(datagram, reason):
    b = PlantBridge(RIG, 0)
    _hello(b, 1)
    _hello(b, 2)  # session 1 is now superseded
    msg = decode(b.handle(datagram))
    assert isinstance(msg, Refused) and reason in msg.reason
    assert (msg.min_version, msg.max_version) == (VERSION, VERSION)


def test_without_a_session_cycles_are_refused():
    b = PlantBridge(RIG, 0)
    msg = decode(b.handle(Cycle(1, 5, 3, 0.0, 0.0).pack()))
    assert isinstance(msg, Refused) and msg.reason == "no session: say hello first"


@pytest.mark.parametrize("version", [1, 7])
def test_another_version_is_refused_naming_the_versions_spoken(version):
    """A version-1 console (no thermocouples) learns that this bridge speaks version 2."""
    b = PlantBridge(RIG, 0)
    data = Hello(9, 1).pack()
    msg = decode(b.handle(data[:4] + struct.pack("<H", version) + data[6:]))
    assert isinstance(msg, Refused) and msg.sequence == 9
    assert VERSION == 2
    assert msg.reason == f"this bridge speaks protocol version 2, not {version}"
    assert (msg.version, msg.min_version, msg.max_version) == (VERSION, VERSION, VERSION)
    assert b.session == 0  # nothing opened


def test_a_torque_that_is_not_a_number_is_refused_without_stepping(bridge):
    _hello(bridge, 51, sequence=1, seed=0)
    for bad in (math.nan, math.inf):
        msg = _cycle(bridge, 51, 2, bad, 0.0)
        assert isinstance(msg, Refused) and "finite" in msg.reason
    assert _cycle(bridge, 51, 2).readings.bridge_periods == 1  # 2 was never stepped


def test_strangers_are_not_answered(bridge):
    assert bridge.handle(b"GET / HTTP/1.0\r\n\r\n") is None
    assert bridge.handle(b"") is None


def test_the_bridge_computes_what_the_in_process_rig_computes():
    """A reset with a seed gives the in-process rig of that seed: the same readings, as
    counts and newtons, period after period; a disabled drive makes no torque."""
    b = PlantBridge(RIG, 0)
    _hello(b, 61, sequence=0, seed=12)
    sim = SimulatedRigIO(RIG, 12)
    torques = [(2.0, 0.3)] * 300 + [(-1.0, 0.0)] * 100 + [(0.5, 0.2)] * 50
    for k, (v, d) in enumerate(torques, start=1):
        enable = BOTH_DRIVES if k <= 400 else DISK_DRIVE
        r = _cycle(b, 61, k, v, d, enable).readings
        sim.write(v if enable == BOTH_DRIVES else 0.0, d)
        m = sim.read()
        assert (r.normal_force_n, r.tangential_force_n) == (m.normal_force_n,
                                                            m.tangential_force_n)
        assert (r.vertical_motor_counts, r.disk_motor_counts,
                r.disk_counts) == sim.sensors.counts
        assert (r.specimen_temp_c, r.disk_temp_c, r.load_cell_temp_c) == (
            m.specimen_temp_c, m.disk_temp_c, m.load_cell_temp_c)
        assert r.drive_status == enable
    assert sim.sensors.counts[0] != 0  # the rig moved
    assert all(math.isfinite(t) for t in (r.specimen_temp_c, r.disk_temp_c,
                                          r.load_cell_temp_c))
