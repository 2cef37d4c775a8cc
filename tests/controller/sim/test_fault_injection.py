"""Faults of the simulated rig (controller.sim.fault_injection through SimulatedRigIO): each
fault as the control system meets it (readings, drives, reports), its timeline by the
rig's clock, and the carrier's hard end stops.

The rig is driven with fixed torques; the hidden truth says what the plant did. A twin rig
of the same seed without the fault gives the readings the sensors would have given.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import struct

import pytest
from pydantic import ValidationError

from tribo.controller.faults import DiskJam
from tribo.controller.rig_io import DEFAULT_MAX_MISSED_PERIODS
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.fault_injection import DISK_DRIVE_FAULT, VERTICAL_DRIVE_FAULT
from tribo.controller.sim.plant import D_TORQUE, DCOUL, V_ANGLE, V_TORQUE, VCOUL
from tribo.controller.sim.rig_file import load_rig
from tribo.controller.units import TWO_PI

T = 0.002
I_V = TWO_PI * 1e3  # spindle, rad/m
GAP_M = 0.5e-3
C_SP = 1e7  # spindle stiffness, N/m
V_RAD_PER_COUNT = TWO_PI / 2e6
D_RAD_PER_COUNT = TWO_PI / 5e6
NORMAL_RANGE_N, TANGENTIAL_RANGE_N = 2000.0, 600.0
FLAT = {"disk": {"profile_um": []}}
STOPS = {"interlocks": {"travel_min_mm": -30.0, "travel_max_mm": 25.0},
         "vertical": {"end_stop_margin_mm": 1.0}}


def rig_io(*faults: dict, seed: int = 3, **sections) -> SimulatedRigIO:
    return SimulatedRigIO(load_rig({**sections, "faults": list(faults)}), seed)


def run(io: SimulatedRigIO, periods: int, vertical_nm: float = 0.0, disk_nm: float = 0.0
        ) -> list[tuple[float, ...]]:
    """The readings of `periods` periods under fixed torques (read, then write)."""
    out = []
    for _ in range(periods):
        m = io.read()
        out.append((m.normal_force_n, m.tangential_force_n, m.vertical_angle_rad,
                    m.vertical_speed_rad_s, m.disk_motor_angle_rad, m.disk_motor_speed_rad_s,
                    m.disk_angle_rad, m.disk_speed_rad_s))
        io.write(vertical_nm, disk_nm)
    return out


def state(io: SimulatedRigIO) -> dict[str, str]:
    return {f["type"]: f["state"] for f in io.fault_states()}


def test_the_drive_fault_names_are_the_protocols_fault_bits():
    from tribo.server.bridge.protocol import FAULT_BITS

    assert (VERTICAL_DRIVE_FAULT, DISK_DRIVE_FAULT) == (FAULT_BITS[1], FAULT_BITS[2])


# ==================================================================== load cell


def test_a_stuck_load_cell_holds_the_raw_reading_of_the_period_it_began():
    io = rig_io({"type": "load_cell_stuck", "at_s": 0.02, "duration_s": 0.04})
    rows = run(io, 40)
    held = rows[10][:2]  # period 10: t = 0.02 s, the sensors' own reading (offsets, noise)
    assert rows[9][:2] != held
    assert all(r[:2] == held for r in rows[10:30])  # bit for bit, 20 periods
    assert rows[30][:2] != held and rows[31][:2] != rows[30][:2]  # live again at 0.06 s
    twin = run(rig_io(), 40)
    assert twin[10][:2] == held and twin[30:] == rows[30:]


def test_a_dropped_out_channel_reads_exactly_zero_the_other_lives():
    io = rig_io({"type": "load_cell_dropout", "at_s": 0.0, "channel": "normal"})
    rows = run(io, 20)
    assert all(r[0] == 0.0 for r in rows)
    assert len({r[1] for r in rows}) == 20  # the tangential channel's noise, period by period


def test_a_saturated_channel_reads_the_end_of_its_range():
    io = rig_io({"type": "load_cell_saturated", "at_s": 0.0, "channel": "normal"},
                {"type": "load_cell_saturated", "at_s": 0.0, "channel": "tangential",
                 "direction": "negative"})
    assert all(r[:2] == (NORMAL_RANGE_N, -TANGENTIAL_RANGE_N) for r in run(io, 10))


def test_of_overlapping_load_cell_faults_the_dropout_wins():
    io = rig_io({"type": "load_cell_stuck", "at_s": 0.0},
                {"type": "load_cell_dropout", "at_s": 0.01, "duration_s": 0.01})
    rows = run(io, 12)
    assert rows[4][:2] == rows[0][:2] and rows[5][:2] == (0.0, 0.0)
    assert rows[10][:2] == rows[0][:2]  # the dropout over, the stuck value again


# ==================================================================== encoders


def test_a_frozen_encoder_holds_its_count_then_counts_on_from_the_true_position():
    io = rig_io({"type": "encoder_frozen", "at_s": 0.1, "duration_s": 0.1,
                 "encoder": "vertical"})
    rows = run(io, 50, vertical_nm=-1.0)  # lifting the carrier, away from the disk
    frozen_at = io.counts[0]
    travel_m = io.truth().carrier_travel_m
    rows += run(io, 50, vertical_nm=-1.0)  # to the reading of t = 0.2 s
    assert all(r[2] == frozen_at * V_RAD_PER_COUNT for r in rows[50:])  # held 50 periods
    assert all(r[3] == 0.0 for r in rows[51:])  # no count difference: speed 0
    assert io.truth().carrier_travel_m < travel_m - 1e-3  # while the carrier went on 1 mm+
    true_angle = io.truth().carrier_travel_m * I_V
    m = io.read()  # t = 0.2 s: counting again from where the motor is
    assert io.counts[0] != frozen_at
    assert m.vertical_angle_rad == pytest.approx(true_angle, abs=V_RAD_PER_COUNT)
    assert m.vertical_speed_rad_s == pytest.approx(
        (m.vertical_angle_rad - frozen_at * V_RAD_PER_COUNT) / T)  # the jump, in one period


def test_an_encoder_jump_offsets_the_count_with_a_speed_spike_at_each_end():
    jump = 1_000_000
    fault = {"type": "encoder_jump", "at_s": 0.02, "duration_s": 0.02, "encoder": "disk",
             "counts": jump}
    rows = run(rig_io(fault), 30, disk_nm=5.0)
    twin = run(rig_io(), 30, disk_nm=5.0)
    offset = jump * D_RAD_PER_COUNT  # 1/5 of a revolution
    for k in range(10, 20):
        assert rows[k][6] - twin[k][6] == pytest.approx(offset, rel=1e-9)
    assert rows[10][7] - twin[10][7] == pytest.approx(offset / T, rel=1e-9)
    assert [r[7] for r in rows[11:20]] == pytest.approx([r[7] for r in twin[11:20]], rel=1e-9)
    assert rows[20][7] - twin[20][7] == pytest.approx(-offset / T, rel=1e-9)
    assert rows[21:] == twin[21:]  # the readings of the unfaulted rig again
    assert rows[:10] == twin[:10]


# ==================================================================== drives


def test_a_lost_vertical_torque_moves_nothing_and_reports_nothing():
    io = rig_io({"type": "vertical_torque_lost", "at_s": 0.0})
    for _ in range(200):
        io.write(1.5, 5.0)  # the peak torque, down towards the disk
        assert io.truth().vertical_speed_rad_s == 0.0 and io.faults() == ()
    assert io.truth().carrier_travel_m == 0.0 and io.truth().disk_speed_rad_s > 1.0


@pytest.mark.parametrize("drive", ["vertical", "disk"])
def test_a_drive_fault_is_reported_by_name_and_its_drive_makes_no_torque(drive):
    faulted, healthy = (V_TORQUE, D_TORQUE) if drive == "vertical" else (D_TORQUE, V_TORQUE)
    name = VERTICAL_DRIVE_FAULT if drive == "vertical" else DISK_DRIVE_FAULT
    io = rig_io({"type": "drive_fault", "at_s": 0.01, "duration_s": 0.1, "drive": drive})
    run(io, 4, -1.0, 5.0)
    assert io.faults() == ()
    run(io, 1, -1.0, 5.0)  # t = 0.01 s
    assert io.faults() == (name,)
    run(io, 49, -1.0, 5.0)
    s = io.plant.state  # the drives' torques after their lag
    assert abs(s[faulted]) < 1e-9 and s[healthy] == pytest.approx((-1.0, 5.0)[healthy == D_TORQUE])
    run(io, 1, -1.0, 5.0)  # t = 0.11 s: over
    assert io.faults() == () and state(io) == {"drive_fault": "ended"}
    run(io, 20, -1.0, 5.0)
    assert s[faulted] == pytest.approx((-1.0, 5.0)[faulted == D_TORQUE])
    # faulted from the start: that axis never moves, the other does
    io = rig_io({"type": "drive_fault", "at_s": 0.0, "drive": drive})
    run(io, 100, -1.5, 10.0)
    travel, disk = io.truth().carrier_travel_m, io.truth().disk_speed_rad_s
    assert (travel == 0.0, disk == 0.0) == (drive == "vertical", drive == "disk")
    assert io.faults() == (name,)


def test_a_disk_jam_brakes_the_disk_to_rest_under_a_torque_below_it():
    io = rig_io({"type": "disk_jam", "at_s": 0.4, "duration_s": 0.4})  # 50 N m
    friction_nm = io.plant._p[DCOUL]
    run(io, 200, disk_nm=20.0)  # spun up, 0.4 s
    spun = io.truth().disk_speed_rad_s
    assert spun > 100.0
    assert io.plant._p[DCOUL] == friction_nm + 50.0
    speeds = []
    for _ in range(199):
        io.write(0.0, 20.0)  # below the jam's 50 N m
        speeds.append(io.truth().disk_speed_rad_s)
    assert all(b <= a for a, b in zip(speeds, speeds[1:], strict=False))
    assert speeds[-1] == 0.0 and speeds.count(0.0) > 50  # stopped, and held at rest
    run(io, 1, disk_nm=20.0)  # t = 0.8 s: the jam is over
    assert io.plant._p[DCOUL] == friction_nm  # restored exactly
    run(io, 20, disk_nm=20.0)
    assert io.truth().disk_speed_rad_s > 10.0


def test_a_vertical_jam_holds_the_carrier_under_the_peak_torque_then_lets_it_go():
    friction_nm = rig_io().plant._p[VCOUL]  # the spindle's own, 0.05 N m
    io = rig_io({"type": "vertical_jam", "at_s": 0.0, "duration_s": 0.2})  # 5 N m
    run(io, 1, vertical_nm=-1.5)  # the peak torque, up, away from the disk
    assert io.plant._p[VCOUL] == friction_nm + 5.0
    run(io, 98, vertical_nm=-1.5)
    assert io.truth().carrier_travel_m == 0.0 and io.truth().vertical_speed_rad_s == 0.0
    assert io.faults() == ()  # the drive says nothing
    run(io, 1, vertical_nm=-1.5)  # t = 0.2 s: over
    assert io.plant._p[VCOUL] == friction_nm  # restored exactly
    run(io, 20, vertical_nm=-1.5)
    assert io.truth().carrier_travel_m < -1e-5  # 1500 rpm/s^2 of the free motor: it moves


def test_a_disk_runaway_adds_its_torque_to_the_command_clipped_at_the_peak_none_when_off():
    io = rig_io({"type": "disk_runaway", "at_s": 0.0, "torque_nm": 40.0})
    run(io, 50, disk_nm=-30.0)  # the full braking of the speed loop: 10 N m net forwards
    assert io.plant.state[D_TORQUE] == pytest.approx(10.0)
    assert io.truth().disk_speed_rad_s > 0.0 and io.faults() == ()
    run(io, 50, disk_nm=0.0)  # 40 N m asked of the drive, its amplifier clips it at 30
    assert io.plant.state[D_TORQUE] == pytest.approx(30.0)
    io.disable(vertical=False, disk=True)  # the power stage off: no runaway torque either
    run(io, 50, disk_nm=0.0)
    assert abs(io.plant.state[D_TORQUE]) < 1e-9
    braked = rig_io({"type": "disk_runaway", "at_s": 0.0, "torque_nm": -5.0})
    run(braked, 50, disk_nm=5.0)  # within the peak: the command makes up for it
    assert abs(braked.plant.state[D_TORQUE]) < 1e-9 and braked.truth().disk_speed_rad_s == 0.0


def test_a_broken_specimen_pushes_back_with_a_fraction_of_the_force_at_the_same_depth():
    force_n = 300.0
    torque_nm = force_n / I_V  # 0.048 N m: within the motor's 0.05 N m friction, stuck
    io = rig_io(**FLAT)
    s = io.plant.state
    s[V_ANGLE] = (GAP_M + force_n / C_SP) * I_V
    s[V_TORQUE] = torque_nm
    run(io, 5, torque_nm)
    before = io.truth()
    assert before.normal_force_n == pytest.approx(force_n, rel=1e-9)
    io.inject({"type": "specimen_break", "at_s": 0.0, "duration_s": 0.01,
               "stiffness_factor": 0.01})  # periods 6 to 10
    truths = []
    for _ in range(7):
        io.write(torque_nm, 0.0)
        truths.append(io.truth())  # the plant after the period
    # at rest: the carrier stays stuck in its friction, at the same depth
    assert {t.carrier_travel_m for t in truths} == {before.carrier_travel_m}
    assert truths[0].normal_force_n == before.normal_force_n  # period 5: not yet
    for t in truths[1:6]:
        assert t.normal_force_n == pytest.approx(0.01 * before.normal_force_n, rel=1e-9)
    assert truths[6].normal_force_n == pytest.approx(before.normal_force_n, rel=1e-9)


# ==================================================================== the link


def test_an_io_timeout_gives_stale_readings_no_torque_and_is_reported_after_25_periods():
    io = rig_io({"type": "io_timeout", "at_s": 0.1, "duration_s": 0.1})
    rows = run(io, 50, -1.0, 5.0)  # to t = 0.1 s
    last = rows[-1]
    truth = io.truth()
    assert not io.answering and io.faults() == ()  # it began with this period's reading
    stale = run(io, DEFAULT_MAX_MISSED_PERIODS - 1, -1.0, 5.0)
    assert all(r == last for r in stale)  # the last readings from before it, stale
    assert io.faults() == () and not io.answering  # 24 periods after it began
    # the drives' own watchdog: their torque lags down to nothing, the motors coast
    assert abs(io.plant.state[V_TORQUE]) < 1e-9 and abs(io.plant.state[D_TORQUE]) < 1e-9
    assert abs(io.truth().vertical_speed_rad_s) < abs(truth.vertical_speed_rad_s)
    stale += run(io, 1, -1.0, 5.0)
    assert io.t_s == pytest.approx(0.1 + DEFAULT_MAX_MISSED_PERIODS * T)
    assert io.faults() == ("rig I/O: no reply for 25 periods",)
    stale += run(io, 25, -1.0, 5.0)  # to t = 0.2 s: the 50 periods it lasts
    assert len(stale) == 50 and all(r == last for r in stale)
    assert io.faults() == () and io.answering
    assert run(io, 1)[0] != last  # fresh readings


def test_a_timeout_shorter_than_the_limit_is_never_reported():
    io = rig_io({"type": "io_timeout", "at_s": 0.0, "duration_s": 0.048})  # 24 periods
    for _ in range(30):
        assert io.faults() == ()
        io.write(0.0, 0.0)


# ==================================================================== the timeline


def test_states_go_pending_active_ended_by_the_rigs_clock():
    io = rig_io({"type": "disk_jam", "at_s": 0.01, "duration_s": 0.01},
                {"type": "load_cell_stuck", "at_s": 0.015})
    assert io.fault_states() == [
        {"type": "disk_jam", "at_s": 0.01, "duration_s": 0.01, "torque_nm": 50.0,
         "state": "pending"},
        {"type": "load_cell_stuck", "at_s": 0.015, "duration_s": None, "channel": "both",
         "state": "pending"}]
    seen = []
    for _ in range(12):
        io.write(0.0, 0.0)
        seen.append((round(io.t_s, 6), *state(io).values()))
    assert seen[3:12] == [
        (0.008, "pending", "pending"), (0.01, "active", "pending"),
        (0.012, "active", "pending"), (0.014, "active", "pending"),
        (0.016, "active", "active"),  # 0.015 s: the first period at or after it
        (0.018, "active", "active"), (0.02, "ended", "active"),
        (0.022, "ended", "active"), (0.024, "ended", "active")]


def test_clear_faults_ends_them_all_now_the_readings_are_the_sensors_again():
    faults = ({"type": "load_cell_stuck", "at_s": 0.0},
              {"type": "encoder_frozen", "at_s": 0.0, "encoder": "disk_motor"},
              {"type": "specimen_break", "at_s": 0.0}, {"type": "io_timeout", "at_s": 0.5})
    io = rig_io(*faults, **FLAT)
    twin = rig_io(**FLAT)
    run(io, 100, 0.0, 5.0)
    run(twin, 100, 0.0, 5.0)  # the faults above leave the plant alone while out of contact
    assert io.read() != twin.read()
    io.clear_faults()
    m, m_twin = io.read(), twin.read()
    # at once: the same period's true readings; the disk motor's count resumes from its
    # true position, its speed the count's jump since the frozen count (as at a fault's end)
    assert dataclasses.replace(m, disk_motor_speed_rad_s=0.0) == dataclasses.replace(
        m_twin, disk_motor_speed_rad_s=0.0)
    assert m.disk_motor_speed_rad_s > 10 * m_twin.disk_motor_speed_rad_s
    assert io.counts == twin.counts
    assert set(state(io).values()) == {"ended"}  # the pending io_timeout too
    rows, twin_rows = run(io, 300, 0.5, 5.0), run(twin, 300, 0.5, 5.0)
    assert rows[1:] == twin_rows[1:]  # into contact: the same plant, the same sensors
    assert io.faults() == () and io.answering


def test_a_fault_injected_in_the_past_begins_at_the_next_period():
    io = rig_io()
    run(io, 10)
    assert io.t_s == pytest.approx(0.02)
    fault = io.inject({"type": "load_cell_dropout", "at_s": 0.0, "duration_s": 0.004})
    assert state(io) == {"load_cell_dropout": "pending"} and io.read().normal_force_n != 0.0
    rows = run(io, 4)
    assert [r[0] == 0.0 for r in rows] == [False, True, True, False]  # 2 periods, 4 ms
    assert fault.duration_s == 0.004 and state(io) == {"load_cell_dropout": "ended"}
    io.inject(DiskJam(type="disk_jam", at_s=1.0))  # a model is taken as it is
    assert list(state(io).values()) == ["pending"]  # the ended one goes: no history kept


def test_an_invalid_fault_is_refused_and_changes_nothing():
    io = rig_io()
    with pytest.raises(ValidationError):
        io.inject({"type": "disk_jam", "at_s": 0.0, "torque_nm": -1.0})
    with pytest.raises(ValidationError):
        io.inject({"type": "meteor", "at_s": 0.0})
    assert io.fault_states() == []
    assert _digest(run(io, 100, 0.4, 3.0)) == _digest(run(rig_io(), 100, 0.4, 3.0))


def _digest(rows: list[tuple[float, ...]]) -> str:
    return hashlib.sha256(b"".join(struct.pack("<8d", *r) for r in rows)).hexdigest()


def test_the_same_rig_seed_and_faults_give_the_same_samples_bit_for_bit():
    faults = ({"type": "encoder_jump", "at_s": 0.1, "duration_s": 0.2},
              {"type": "specimen_break", "at_s": 0.3, "duration_s": 0.1},
              {"type": "load_cell_stuck", "at_s": 0.5, "duration_s": 0.05},
              {"type": "disk_jam", "at_s": 0.6, "duration_s": 0.1, "torque_nm": 5.0},
              {"type": "io_timeout", "at_s": 0.8, "duration_s": 0.1})
    a = run(rig_io(*faults), 600, 0.4, 3.0)
    b = run(rig_io(*faults), 600, 0.4, 3.0)
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(run(rig_io(), 600, 0.4, 3.0))


def test_faults_still_pending_leave_every_sample_as_it_was():
    """A rig with faults to come takes the faulted path, and changes nothing until then."""
    late = rig_io({"type": "drive_fault", "at_s": 100.0}, {"type": "io_timeout", "at_s": 99.0})
    assert _digest(run(late, 800, 0.4, 3.0)) == _digest(run(rig_io(), 800, 0.4, 3.0))


# ==================================================================== drives and stops


def test_disable_switches_the_named_drives_off_enable_both_on():
    io = rig_io()
    io.disable(vertical=True, disk=False)
    assert not io.enabled
    run(io, 50, -1.0, 5.0)
    assert io.truth().carrier_travel_m == 0.0 and io.truth().disk_speed_rad_s > 1.0
    io.enable()
    io.disable(vertical=False, disk=True)
    speed = io.truth().disk_speed_rad_s
    run(io, 50, -1.0, 5.0)
    assert io.truth().carrier_travel_m < 0.0 and io.truth().disk_speed_rad_s < speed
    io.enable()
    assert io.enabled
    off = rig_io()
    off.disable()
    assert not off.enabled
    run(off, 50, -1.0, 5.0)
    assert off.truth().carrier_travel_m == 0.0 and off.truth().disk_speed_rad_s == 0.0


def test_the_carrier_stops_at_its_end_stop_away_from_the_disk_until_pulled_back():
    io = rig_io(**STOPS)  # soft limit -30 mm, the stop 1 mm beyond
    run(io, 400, -1.0)
    truth = io.truth()
    assert truth.carrier_travel_m == pytest.approx(-0.031, rel=1e-12)
    assert truth.vertical_speed_rad_s == 0.0
    run(io, 10, -1.5)  # pushed against it at the peak torque: it stays
    assert io.truth().carrier_travel_m == truth.carrier_travel_m
    assert io.read().vertical_speed_rad_s == 0.0
    run(io, 10, 0.5)  # pulled back
    assert io.truth().carrier_travel_m > truth.carrier_travel_m


def test_the_carrier_stops_at_its_end_stop_beyond_a_broken_specimen():
    io = rig_io({"type": "specimen_break", "at_s": 0.0}, **STOPS, **FLAT)  # stiffness / 1000
    run(io, 400, 1.0)
    truth = io.truth()
    assert truth.carrier_travel_m == pytest.approx(0.026, rel=1e-12)  # 25 mm + 1 mm
    assert truth.vertical_speed_rad_s == 0.0 and truth.in_contact
    assert truth.normal_force_n == pytest.approx(1e-3 * C_SP * (0.026 - GAP_M), rel=1e-9)


def test_stops_follow_the_rig_file():
    io = rig_io(interlocks={"travel_min_mm": -5.0}, vertical={"end_stop_margin_mm": 0.5})
    run(io, 200, -1.0)
    assert io.truth().carrier_travel_m == pytest.approx(-0.0055, rel=1e-12)
    assert math.isfinite(io.read().vertical_angle_rad)
