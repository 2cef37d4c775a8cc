"""The interlocks on the simulated rig: every fault type trips its interlock within the
stated periods of becoming detectable, the true normal force stays under its limit plus a
stated margin, the rig ends safe by the path the remaining sensors allow (or with the
drive switched off that they do not), and the data up to the trip is kept."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from tribo.controller.axes import DISK, LOAD_CELL, VERTICAL, VERTICAL_ENCODER
from tribo.controller.engine import Engine
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, load_rig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.controller.units import RAD_S_TO_RPM

FAULT_AT_S = 1.5
"""The faults begin here: the touchdown has settled, the disk turns at 300 rpm."""
PERIOD_S = 0.002
RECIPE = {"name": "interlocks", "steps": [
    {"type": "touchdown", "force_n": 200.0},
    {"type": "disk_speed", "rpm": 300.0, "duration_s": 3.0},
    {"type": "lift_off"}]}
SAFE_RPM = 0.1
FORCE_MARGIN_N = 150.0
"""The true normal force may exceed the trip limit by at most this (1800 N on the reference
rig): the faults below press at 200 N, so it holds with room to spare."""

TORQUES = slice(TRACE_COLUMNS.index("vertical_torque_ref_nm"),
                TRACE_COLUMNS.index("disk_torque_ref_nm") + 1)
"""The trace row's two torque commands."""


@dataclass
class Outcome:
    engine: Engine
    io: SimulatedRigIO
    rows: list[tuple] = field(default_factory=list)
    true_force_n: list[float] = field(default_factory=list)

    @property
    def trip(self):
        return self.engine.trip

    def trip_period(self) -> int:
        """The period (row index) in which the trip was emitted."""
        (event,) = [e for e in self.engine.events if e.kind == "interlock"][:1]
        return round(event.t_s / PERIOD_S)

    def truth(self):
        return self.io.truth()


def run(faults: list[dict], recipe: dict | None = None, rig: dict | None = None,
        max_periods: int = 20_000, settle_periods: int = 0) -> Outcome:
    """The recipe on the reference rig (with `rig` overrides and `faults`), commissioned
    exactly; `settle_periods` idle periods after the run (a coasting disk)."""
    config = load_rig({**(rig or {}), "faults": faults})
    model = exact_model(config)
    io = SimulatedRigIO(config, 0)
    engine = Engine(io, model)
    engine.start(validate_recipe(recipe or RECIPE, config, model=model))
    out = Outcome(engine, io)
    for _ in range(max_periods):
        out.rows.append(engine.step())
        out.true_force_n.append(io.truth().normal_force_n)
        if engine.state is EngineState.IDLE:
            break
    for _ in range(settle_periods):
        engine.step()
    assert engine.state is EngineState.IDLE, "the run did not end"
    return out


def fault_period(at_s: float = FAULT_AT_S) -> int:
    return round(at_s / PERIOD_S)


def assert_failed_by(out: Outcome, name: str) -> None:
    summary = out.engine.summary()
    assert summary["status"] == RunStatus.FAILED, summary["reason"]
    assert summary["reason"].startswith(f"interlock {name}: "), summary["reason"]
    assert out.trip.name == name and summary["interlock"]["name"] == name


def assert_data_kept(out: Outcome) -> None:
    """Every period up to the end is a row, numbered without a gap."""
    times = [row[0] for row in out.rows]
    assert times == pytest.approx([k * PERIOD_S for k in range(len(times))])
    assert len(out.rows) > out.trip_period()


def assert_force_bounded(out: Outcome, limit_n: float = 1800.0) -> None:
    assert max(out.true_force_n) <= limit_n + FORCE_MARGIN_N


def assert_lifted_and_stopped(out: Outcome) -> None:
    truth = out.truth()
    assert not truth.in_contact and truth.normal_force_n == 0.0
    assert abs(truth.disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM


# --- the load cell ------------------------------------------------------------------------


@pytest.mark.parametrize("fault,periods", [
    ({"type": "load_cell_stuck"}, 10),
    ({"type": "load_cell_dropout", "channel": "normal"}, 10),
])
def test_a_stuck_or_dropped_out_load_cell_trips_in_10_periods_and_lifts_by_position(fault,
                                                                                  periods):
    out = run([{**fault, "at_s": FAULT_AT_S}])
    assert_failed_by(out, "load_cell_frozen")
    # detectable from the first faulted reading; trips once it held for 10 periods
    assert 0 <= out.trip_period() - fault_period() - periods <= 1
    assert out.trip.untrusted == {LOAD_CELL}
    if fault["type"] == "load_cell_dropout":
        assert "dropped out" in out.trip.message and out.trip.values["raw_n"] == 0.0
    assert_force_bounded(out)
    assert_lifted_and_stopped(out)  # lifted by the carrier's position, not the force
    assert_data_kept(out)


def test_a_saturated_load_cell_trips_in_one_period():
    out = run([{"type": "load_cell_saturated", "at_s": FAULT_AT_S}])
    assert_failed_by(out, "load_cell_saturated")
    assert out.trip_period() - fault_period() <= 1
    assert out.trip.values["raw_n"] == 2000.0 and out.trip.values["channel"] == "normal"
    assert_force_bounded(out)
    assert_lifted_and_stopped(out)
    assert_data_kept(out)


@pytest.mark.parametrize("lowering_rpm", [330.0, 600.0])
def test_the_normal_force_limit_trips_on_a_touchdown_overshoot_within_its_margin(lowering_rpm):
    """A fast touchdown overshoots: a recipe's max_normal_force_n just above the reference
    trips on the first reading beyond it. The true force passes the limit by at most what
    two periods of the approach add (c v 2T: the trip within one period, the lift's
    reversal within one more): 220 N at the paper's 330 rpm, 400 N at 600 rpm."""
    recipe = {"name": "overshoot", "max_normal_force_n": 230.0, "steps": [
        {"type": "touchdown", "force_n": 200.0, "lowering_speed_rpm": lowering_rpm,
         "speed_reversal": False}]}
    out = run([], recipe)
    assert_failed_by(out, "normal_force")
    measured = [row[2] for row in out.rows]
    first_over = next(k for k, f in enumerate(measured) if f > 230.0)
    assert out.trip_period() == first_over
    assert out.trip.values["limit_n"] == 230.0
    approach_m_s = lowering_rpm / 60.0 * 1e-3  # 1 mm per motor revolution
    margin_n = 1e7 * approach_m_s * 2 * PERIOD_S
    assert 230.0 < max(out.true_force_n) <= 230.0 + margin_n
    assert_lifted_and_stopped(out)


def test_the_tangential_force_limit_trips_when_the_friction_passes_it():
    # mu 0.35 at 200 N is 70 N of friction; the trip at 10 % of the 600 N range is 60 N
    out = run([], rig={"interlocks": {"tangential_force_limit_pct": 10.0}})
    assert_failed_by(out, "tangential_force")
    assert out.trip.values["limit_n"] == pytest.approx(60.0)
    assert out.trip.values["tangential_force_n"] > 60.0
    assert_lifted_and_stopped(out)


# --- the encoders -------------------------------------------------------------------------


def test_a_vertical_encoder_frozen_while_lifting_trips_at_once_and_switches_the_drive_off():
    """Frozen while the lift runs at 330 rpm: the speed reads 0 from one period to the next,
    faster than the drive could brake; the vertical drive is switched off (its encoder can
    no longer steer it), the disk is still stopped under control."""
    recipe = {"name": "lift", "steps": [
        {"type": "touchdown", "force_n": 200.0}, {"type": "lift_off"}]}
    probe = run([], recipe)
    lift = next(r for r in probe.engine.records if r.type == "lift_off")
    at_s = lift.start_s + 0.05  # lifting at full speed
    out = run([{"type": "encoder_frozen", "encoder": "vertical", "at_s": at_s}], recipe)
    assert_failed_by(out, "encoder_frozen")
    assert out.trip.untrusted == {VERTICAL_ENCODER}
    assert out.trip_period() - fault_period(at_s) <= 1
    assert out.trip.values["speed_before_rpm"] == pytest.approx(-330.0, abs=5.0)
    assert not out.io.enabled and out.rows[-1][12] == 0.0  # vertical drive off, no torque
    assert abs(out.truth().disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM
    assert_force_bounded(out)
    assert_data_kept(out)


@pytest.mark.parametrize("encoder", ["disk_motor", "disk"])
def test_a_disk_encoder_frozen_at_speed_trips_at_once(encoder):
    out = run([{"type": "encoder_frozen", "encoder": encoder, "at_s": FAULT_AT_S}])
    assert_failed_by(out, "encoder_frozen")
    assert out.trip.untrusted == {DISK}
    assert out.trip_period() - fault_period() <= 1
    assert not out.truth().in_contact  # lifted; the disk drive is off, the disk coasts
    assert not out.io.enabled and out.rows[-1][13] == 0.0
    assert_force_bounded(out)
    assert_data_kept(out)


def test_a_disk_encoder_frozen_at_a_crawl_trips_when_the_encoders_disagree_5_periods():
    """At 20 rpm the motor encoder's hold is not a jump: the two disk encoders disagree, and
    after 5 periods it trips."""
    recipe = {"name": "crawl", "steps": [
        {"type": "touchdown", "force_n": 200.0},
        {"type": "disk_speed", "rpm": 20.0, "duration_s": 3.0}]}
    out = run([{"type": "encoder_frozen", "encoder": "disk_motor", "at_s": FAULT_AT_S}],
              recipe)
    assert_failed_by(out, "encoder_frozen")
    assert 4 <= out.trip_period() - fault_period() <= 6
    assert out.trip.values["periods"] == 5


@pytest.mark.parametrize("encoder,axis", [("vertical", VERTICAL_ENCODER), ("disk_motor", DISK),
                                          ("disk", DISK)])
def test_an_encoder_jump_trips_in_the_period_it_is_read(encoder, axis):
    out = run([{"type": "encoder_jump", "encoder": encoder, "at_s": FAULT_AT_S}])
    assert_failed_by(out, "encoder_jump")
    assert out.trip_period() - fault_period() <= 1
    assert out.trip.untrusted == {axis}
    assert abs(out.trip.values["speed_change_rpm"]) > out.trip.values["limit_rpm"]
    assert_force_bounded(out)
    assert not out.io.enabled  # the axis's drive is off, it commands no torque
    if axis == DISK:
        assert not out.truth().in_contact and out.rows[-1][13] == 0.0
    else:
        assert abs(out.truth().disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM
        assert out.rows[-1][12] == 0.0
    assert_data_kept(out)


# --- the drives ---------------------------------------------------------------------------


def test_a_vertical_encoder_frozen_at_rest_in_force_control_trips_as_the_force_rises():
    """Frozen while the carrier rests under force control: the speed loop sees no motion
    and presses on; the force rises with no count, 200 N (10 % of the range) later it trips,
    and the true force stays far under its limit."""
    out = run([{"type": "encoder_frozen", "encoder": "vertical", "at_s": FAULT_AT_S}])
    assert_failed_by(out, "encoder_frozen")
    assert out.trip.untrusted == {VERTICAL_ENCODER}
    assert out.trip.values["force_change_n"] > 200.0 == out.trip.values["limit_n"]
    # the force when the encoder last counted, and the first reading 200 N above it
    k0 = fault_period()
    moved = max(k for k in range(k0) if out.rows[k][9] != 0.0)
    rise = next(k for k in range(k0, len(out.rows))
                if out.rows[k][2] - out.rows[moved][2] > 200.0)
    assert out.trip_period() == rise
    assert max(out.true_force_n) < 600.0
    assert abs(out.truth().disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM
    assert not out.io.enabled and out.rows[-1][12] == 0.0
    assert_data_kept(out)


def test_a_lost_vertical_torque_trips_when_the_torqued_axis_does_not_move():
    """The vertical motor loses its torque, the drive says nothing: the spindle's friction
    holds the carrier, the force loop's speed loop drives the torque up, the count holds
    under it, 5 periods later the safe stop pulls with the peak torque (in vain: the motor
    makes none), then switches the vertical drive off; the disk is stopped."""
    out = run([{"type": "vertical_torque_lost", "at_s": FAULT_AT_S}])
    assert_failed_by(out, "encoder_frozen")
    assert "a lost motor torque" in out.trip.message
    # torqued: 0.05 N m of friction, the force's load (F / i_v), and a quarter of 1.5 N m
    def torqued(row: tuple) -> bool:
        return abs(row[12]) >= 0.05 + 0.375 + abs(row[2]) / (2e3 * math.pi)

    assert out.trip.values["periods"] == 5 and torqued((0, 0, 0.0, *[0] * 9,
                                                        out.trip.values["torque_nm"]))
    first = next(k for k in range(fault_period(), len(out.rows)) if torqued(out.rows[k]))
    assert 4 <= out.trip_period() - first <= 6
    assert out.trip.untrusted == {VERTICAL_ENCODER}
    assert abs(out.truth().disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM
    assert_force_bounded(out)
    assert_data_kept(out)


def test_a_vertical_drive_too_weak_for_its_reference_trips_the_following_error():
    """A spindle so stiff with friction that the motor tops out at 100 rpm, asked to lower
    at 600 rpm: 500 rpm behind, beyond the band of 20 % of the reference (120 rpm), for 0.5 s
    (250 periods) trips, the vertical drive off."""
    recipe = {"name": "weak", "steps": [
        {"type": "touchdown", "force_n": 200.0, "lowering_speed_rpm": 600.0}]}
    out = run([], recipe, rig={"vertical": {"viscous_nm_s_per_rad": 0.138,
                                            "initial_gap_mm": 5.0}})
    assert_failed_by(out, "vertical_following_error")
    assert max(row[9] for row in out.rows) < 101.0  # it never got near 600 rpm
    late = next(k for k, row in enumerate(out.rows) if abs(row[11] - row[9]) > 120.0)
    assert 249 <= out.trip_period() - late <= 250
    assert out.trip.untrusted == {VERTICAL} and out.trip.values["band_rpm"] == 120.0
    assert not out.io.enabled and out.rows[-1][12] == 0.0


def test_a_disk_jam_trips_the_disk_stall_and_lifts():
    """The jam stops the disk from 300 rpm within 0.04 s under the motor's peak torque;
    0.1 s (50 periods) at the torque limit without motion trips (other speeds and forces:
    `test_stall_trips.py`)."""
    out = run([{"type": "disk_jam", "at_s": FAULT_AT_S}])
    assert_failed_by(out, "disk_stall")
    still = next(k for k, row in enumerate(out.rows)
                 if k > fault_period() and abs(row[6]) < 0.5)
    assert 49 <= out.trip_period() - still <= 51
    assert out.trip_period() - fault_period() <= 75  # 0.15 s from the jam
    assert out.trip.untrusted == {DISK}
    assert not out.truth().in_contact
    assert abs(out.truth().disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM  # jammed
    assert_force_bounded(out)
    assert_data_kept(out)


@pytest.mark.parametrize("drive", ["vertical", "disk"])
def test_a_drive_fault_trips_rig_io_at_once_with_both_drives_off(drive):
    out = run([{"type": "drive_fault", "drive": drive, "at_s": FAULT_AT_S}])
    assert_failed_by(out, "rig_io")
    assert out.trip_period() - fault_period() <= 1
    assert f"{drive} drive fault" in out.trip.message
    assert not out.io.enabled and out.rows[-1][TORQUES] == (0.0, 0.0)
    assert_force_bounded(out)
    assert_data_kept(out)


def test_an_io_timeout_trips_rig_io_after_25_missed_periods():
    out = run([{"type": "io_timeout", "at_s": FAULT_AT_S}])
    assert_failed_by(out, "rig_io")
    assert 0 <= out.trip_period() - fault_period() - 25 <= 1
    assert "no reply for 25 periods" in out.trip.message
    assert not out.io.enabled and out.rows[-1][TORQUES] == (0.0, 0.0)
    assert_force_bounded(out)
    assert_data_kept(out)


# --- the contact and the travel -----------------------------------------------------------


def test_a_broken_specimen_trips_contact_lost_and_lifts():
    out = run([{"type": "specimen_break", "at_s": FAULT_AT_S}])
    assert_failed_by(out, "contact_lost")
    under = next(k for k, row in enumerate(out.rows) if k > fault_period() and row[2] < 15.0)
    assert 99 <= out.trip_period() - under <= 100  # 0.2 s = 100 periods
    assert_lifted_and_stopped(out)
    assert_force_bounded(out)
    assert_data_kept(out)


def test_the_carrier_travel_limit_trips_when_a_broken_specimen_lets_it_plunge():
    rig = {"interlocks": {"travel_max_mm": 1.0, "contact_lost_s": 60.0}}
    out = run([{"type": "specimen_break", "at_s": FAULT_AT_S}], rig=rig)
    assert_failed_by(out, "carrier_travel")
    travel_mm = [row[10] for row in out.rows]
    first_over = next(k for k, x in enumerate(travel_mm) if x > 1.0)
    assert out.trip_period() == first_over
    # the hard end stop lies 1 mm beyond: the carrier never reaches it
    assert max(travel_mm) < 2.0
    assert_lifted_and_stopped(out)


def test_a_disk_overspeed_trips_on_a_reference_step_overshoot():
    """Without the prefilter a step to the maximum disk speed overshoots it by about 1 %:
    with the trip at 100 % of the maximum it trips on the first reading beyond, the disk
    drive is switched off."""
    recipe = {"name": "overspeed", "controller": {"disk_prefilter": False}, "steps": [
        {"type": "disk_speed", "rpm": 2000.0, "duration_s": 1.0}]}
    out = run([], recipe, rig={"interlocks": {"disk_overspeed_pct": 100.0}})
    assert_failed_by(out, "disk_overspeed")
    over = next(k for k, row in enumerate(out.rows) if abs(row[6]) > 2000.0)
    assert out.trip_period() - over <= 1
    assert out.trip.untrusted == {DISK} and out.trip.values["limit_rpm"] == pytest.approx(2000)
    assert not out.io.enabled and out.rows[-1][13] == 0.0


def test_a_vertical_overspeed_trips_on_a_lowering_overshoot():
    recipe = {"name": "overspeed", "steps": [
        {"type": "touchdown", "force_n": 200.0, "lowering_speed_rpm": 6000.0}]}
    out = run([], recipe, rig={"interlocks": {"vertical_overspeed_pct": 100.0},
                               "vertical": {"initial_gap_mm": 20.0}})
    assert_failed_by(out, "vertical_overspeed")
    over = next(k for k, row in enumerate(out.rows) if abs(row[9]) > 6000.0)
    assert out.trip_period() - over <= 1
    assert out.trip.untrusted == {VERTICAL}
    assert not out.io.enabled and out.rows[-1][12] == 0.0


def test_no_fault_no_trip_on_the_example_recipe():
    import json
    from pathlib import Path

    recipe = json.loads((Path(__file__).parents[2] / "examples" / "stribeck-200N.json")
                        .read_text())
    config = load_rig({})
    model = exact_model(config)
    engine = Engine(SimulatedRigIO(config, 3), model)
    engine.start(validate_recipe(recipe, config, model=model))
    while engine.state is not EngineState.IDLE:
        engine.step()
    assert engine.trip is None and engine.status is RunStatus.COMPLETED, engine.reason
    assert not any(e.kind == "interlock" for e in engine.events)
    assert math.isfinite(engine.k)
