"""The simulated rig's faults over the bridge (server.bridge.plant.PlantBridge): what the
console receives is what a real rig's bridge would send, faulted encoders' counts and
load cell included, a drive fault as its fault bit, an io_timeout as missing replies."""

from __future__ import annotations

import json

from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig
from tribo.server.bridge.plant import PlantBridge
from tribo.server.bridge.protocol import (
    BOTH_DRIVES,
    DISK_DRIVE,
    HELLO_RESET,
    Cycle,
    Hello,
    Readings,
    decode,
    fault_names,
)
from tribo.server.bridge.rig_io import UdpRigIO

SESSION = 5


def bridge_with(*faults: dict, seed: int = 4) -> PlantBridge:
    """A bridge whose rig file has `faults`, its session opened with a reset."""
    b = PlantBridge(load_rig({"faults": list(faults)}), 0)
    w = decode(b.handle(Hello(0, SESSION, HELLO_RESET, seed).pack()))
    assert w.readings.bridge_periods == 0
    return b


def cycle(b: PlantBridge, sequence: int, v: float = 0.0, d: float = 0.0) -> Readings | None:
    reply = b.handle(Cycle(sequence, SESSION, BOTH_DRIVES, v, d).pack())
    return None if reply is None else decode(reply)


def test_a_drive_fault_sets_its_fault_bit_named_as_the_console_names_it():
    b = bridge_with({"type": "drive_fault", "at_s": 0.01, "duration_s": 0.01,
                     "drive": "vertical"})
    bits = [cycle(b, k, 1.0, 5.0).readings.faults for k in range(1, 12)]
    assert bits == [0] * 4 + [0b01] * 5 + [0] * 2  # periods 5 to 9
    assert fault_names(0b01) == ["vertical drive fault"]
    b = bridge_with({"type": "drive_fault", "at_s": 0.0, "drive": "disk"})
    assert cycle(b, 1).readings.faults == 0b10


def test_an_io_timeout_answers_nothing_while_it_lasts_then_answers_again():
    b = bridge_with({"type": "io_timeout", "at_s": 0.02, "duration_s": 0.01})  # 10 to 14
    replies = [cycle(b, k, 0.0, 5.0) for k in range(1, 21)]
    answered = [r is not None for r in replies]
    assert answered == [True] * 9 + [False] * 5 + [True] * 6
    assert b.counters.timeouts == 5 and b.counters.cycles == 20
    again = replies[14].readings
    assert again.bridge_periods == 15  # the unanswered cycles were stepped: on time
    assert again.faults == 0  # the link's loss is for the console to see, not a fault bit
    assert b.handle(Cycle(14, SESSION, BOTH_DRIVES, 0.0, 0.0).pack()) is None  # old: ignored
    assert cycle(b, 20) == replies[19]  # a repeat of an answered cycle: answered again


def test_a_repeat_of_an_unanswered_cycle_is_not_answered_either():
    b = bridge_with({"type": "io_timeout", "at_s": 0.0, "duration_s": 0.01})
    assert cycle(b, 1) is None and cycle(b, 1) is None
    assert b.counters.timeouts == 2 and b.counters.cycles == 1 and b.bridge_periods == 1


def test_a_dropped_out_load_cell_reads_zero_in_the_readings():
    b = bridge_with({"type": "load_cell_dropout", "at_s": 0.0, "channel": "normal"})
    for k in range(1, 6):
        r = cycle(b, k).readings
        assert r.normal_force_n == 0.0 and r.tangential_force_n != 0.0


def test_the_counts_sent_are_the_faulted_encoders():
    fault = {"type": "encoder_jump", "at_s": 0.0, "encoder": "disk_motor", "counts": 12345}
    faulted, plain = bridge_with(fault), bridge_with()
    for k in range(1, 30):
        r, p = cycle(faulted, k, 0.0, 3.0).readings, cycle(plain, k, 0.0, 3.0).readings
        assert r.disk_motor_counts == p.disk_motor_counts + 12345
        assert (r.vertical_motor_counts, r.disk_counts) == (p.vertical_motor_counts,
                                                            p.disk_counts)


def test_the_bridge_sends_what_the_in_process_faulted_rig_reads():
    faults = [{"type": "encoder_frozen", "at_s": 0.01, "duration_s": 0.02, "encoder": "disk"},
              {"type": "load_cell_stuck", "at_s": 0.03, "duration_s": 0.02}]
    b = bridge_with(*faults, seed=8)
    sim = SimulatedRigIO(load_rig({"faults": faults}), 8)
    for k in range(1, 40):
        r = cycle(b, k, 0.2, 4.0).readings
        sim.write(0.2, 4.0)
        m = sim.read()
        assert (r.normal_force_n, r.tangential_force_n) == (m.normal_force_n,
                                                            m.tangential_force_n)
        assert (r.vertical_motor_counts, r.disk_motor_counts, r.disk_counts) == sim.counts


def test_a_reset_starts_the_faults_again_from_run_time_zero():
    b = bridge_with({"type": "io_timeout", "at_s": 0.004, "duration_s": 0.004})
    assert [cycle(b, k) is None for k in range(1, 5)] == [False, True, True, False]
    decode(b.handle(Hello(100, SESSION + 1, HELLO_RESET, 4).pack()))
    replies = [b.handle(Cycle(100 + k, SESSION + 1, BOTH_DRIVES, 0.0, 0.0).pack())
               for k in range(1, 5)]
    assert [r is None for r in replies] == [False, True, True, False]


def test_the_console_sees_the_lost_link_and_its_return(auto_bridge):
    """A UdpRigIO on a bridge whose rig goes silent for 30 periods: 25 misses in a row
    report the link lost, the first reply clears it."""
    rig = load_rig({"faults": [{"type": "io_timeout", "at_s": 0.02, "duration_s": 0.06}]})
    auto_bridge.bridge = PlantBridge(rig, 0)
    io = UdpRigIO("127.0.0.1", auto_bridge.port, rig, reply_timeout_s=0.05, reset_seed=1)
    seen = []
    try:
        for _ in range(45):
            io.write(0.0, 0.0)
            io.read()
            seen.append(io.faults())
    finally:
        io.close()
    lost = (f"bridge 127.0.0.1:{auto_bridge.port}: no reply for 25 periods",)
    assert seen[:9] == [()] * 9  # periods 1 to 9 answered
    assert seen[9 + 23] == () and seen[9 + 24] == lost  # the 25th miss in a row
    assert seen[39] == () and io.max_consecutive_missed == 30  # period 40: answered again


def test_tribo_plant_serves_a_rig_file_with_faults(tmp_path):
    from tests.server.bridge.conftest import PlantProcess

    rig_file = tmp_path / "rig.json"
    faults = [{"type": "drive_fault", "at_s": 0.004, "drive": "disk"}]
    rig_file.write_text(json.dumps({"faults": faults}))
    plant = PlantProcess("--rig", str(rig_file))
    try:
        io = UdpRigIO(plant.host, plant.port, load_rig({"faults": faults}), reset_seed=2,
                      reply_timeout_s=1.0)
        seen = []
        for _ in range(3):
            io.write(0.0, 0.0)
            io.read()
            seen.append(io.faults())
        io.close()
    finally:
        plant.stop()
    disk = (f"bridge {plant.host}:{plant.port}: disk drive fault",)
    assert seen == [(), disk, disk]


def test_the_console_switches_off_the_named_drives_only(hand_bridge):
    io = hand_bridge.connect(reply_timeout_s=1.0)
    io.disable(vertical=True, disk=False)
    assert not io.enabled
    io.write(1.0, 1.0)
    assert decode(hand_bridge.request()).drive_enable == DISK_DRIVE
    io.disable(vertical=False, disk=True)
    io.write(1.0, 1.0)
    assert decode(hand_bridge.request()).drive_enable == 0
    io.enable()
    assert io.enabled
    io.write(1.0, 1.0)
    assert decode(hand_bridge.request()).drive_enable == BOTH_DRIVES
    io.close()
