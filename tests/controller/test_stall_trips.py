"""Stalls and runaways caught at every speed and force the example recipes use: a jam of
the disk or of the spindle, a disk drive that runs away, a drive too weak for its
reference, each injected on the simulated reference rig at the examples' operating points
(record_profile's 1.6 rpm, the 33 rpm run-in, the harmonic Stribeck sweep's slow and fast
turns, the 300 rpm wear test; forces of 50 to 300 N; the touchdown's 330 and the
commissioning's 100 rpm lowering, the lift-off), each trip with its time from the fault
in the test's numbers; and none of them tripping on any example recipe run clean on the
reference rig and on the suspended one.

The interlocks judge the rig only by its readings (`Measurement`) and the torques the
loops commanded; the simulation's truth is used here only to check the rig's end.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from tribo.controller.axes import DISK, VERTICAL
from tribo.controller.engine import Engine
from tribo.controller.interlock_monitor import Monitor
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.recipe import RecipeError, validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import RigConfig, exact_model, load_rig
from tribo.controller.stribeck import process_stribeck, swept_span_m_s
from tribo.controller.units import RAD_S_TO_RPM

PERIOD_S = 0.002
EXAMPLES = Path(__file__).parents[2] / "examples"
DISK_STILL_RPM = 0.5  # the defaults of the rig file's interlocks section
VERTICAL_STILL_RPM = 10.0
DISK_STALL_NM = 0.95 * 30.0  # 95 % of the reference disk motor's peak torque
VERTICAL_STALL_NM = 0.95 * 1.5
STALL_PERIODS = 50  # 0.1 s
STANDSTILL_PERIODS = 1000  # 2 s
FOLLOWING_PERIODS = 250  # 0.5 s
SAFE_RPM = 0.1

FROZEN_OFF = {"encoder_frozen_torque_pct": 100.0}
"""The vertical encoder_frozen check under torque never fires (a command beyond the friction
and the force's load by the whole peak torque): what the vertical stall finds alone."""
STALL_OFF = {"stall_s": 60.0}


@dataclass
class Outcome:
    engine: Engine
    io: SimulatedRigIO
    rows: list[tuple] = field(default_factory=list)
    motor_rpm: list[float] = field(default_factory=list)
    """The disk motor encoder's speed at the disk (through the belt), as read."""
    counters: dict[str, int] = field(default_factory=dict)
    """The longest each new counter of the monitor ran (periods)."""

    @property
    def trip(self):
        return self.engine.trip

    def trip_period(self) -> int:
        event = next(e for e in self.engine.events if e.kind == "interlock")
        return round(event.t_s / PERIOD_S)

    def disk_rpm(self, k: int) -> float:
        """Both disk encoders' speed at the disk in period k, the faster one."""
        return max(abs(self.rows[k][6]), abs(self.motor_rpm[k]))


def run(recipe: dict, faults: list[dict] = (), rig: dict | None = None,
        max_s: float = 400.0, seed: int = 0) -> Outcome:
    """`recipe` on the reference rig (with `rig` overrides and `faults`) to its end."""
    config = load_rig({**(rig or {}), "faults": list(faults)})
    model = exact_model(config)
    io = SimulatedRigIO(config, seed)
    engine = Engine(io, model)
    engine.start(validate_recipe(recipe, config, model=model))
    out = Outcome(engine, io)
    mon = engine.monitor
    longest = dict.fromkeys(("disk_following", "vertical_following", "disk_stall",
                             "vertical_stall", "disk_standstill", "vertical_standstill"), 0)
    belt = config.disk.belt_ratio
    for _ in range(round(max_s / PERIOD_S)):
        out.rows.append(engine.step())
        out.motor_rpm.append(engine.meas.disk_motor_speed_rad_s / belt * RAD_S_TO_RPM)
        for name, value in (("disk_following", mon._disk_late),
                            ("vertical_following", mon._vertical_late),
                            ("disk_stall", mon._stalled[1]), ("vertical_stall", mon._stalled[0]),
                            ("disk_standstill", mon._still[1]),
                            ("vertical_standstill", mon._still[0])):
            longest[name] = max(longest[name], value)
        if engine.state is EngineState.IDLE:
            break
    assert engine.state is EngineState.IDLE, "the run did not end"
    out.counters = longest
    return out


def pressed(force_n: float, *steps: dict, **touchdown) -> dict:
    return {"name": "stall", "steps": [{"type": "touchdown", "force_n": force_n, **touchdown},
                                       *steps, {"type": "lift_off"}]}


def assert_failed_by(out: Outcome, name: str) -> None:
    summary = out.engine.summary()
    assert summary["status"] == RunStatus.FAILED, summary["reason"]
    assert summary["reason"].startswith(f"interlock {name}: "), summary["reason"]
    assert summary["interlock"]["name"] == name


def assert_disk_off_and_lifted(out: Outcome) -> None:
    assert out.trip.untrusted == {DISK}
    assert out.io.disabled_drives() == (False, True) and out.rows[-1][13] == 0.0
    assert not out.io.truth().in_contact


PROFILE = {"type": "record_profile", "rpm": 1.6, "revolutions": 1}
RUN_IN = {"type": "disk_speed", "rpm": 33.0, "duration_s": 4.0}
SWEEP = {"type": "harmonic_speed", "mean_rpm": 50.0, "amplitude_rpm": 48.0,
         "frequency_hz": 0.2, "periods": 2, "stribeck": True}
WEAR = {"type": "wear_test", "force_n": 200.0, "rpm": 300.0, "distance_m": 30.0,
        "ramp_s": 2.0}


def held_for(condition, k: int) -> int:
    """How many periods up to period k in a row `condition(j)` holds."""
    n = 0
    while k - n >= 1 and condition(k - n):
        n += 1
    return n


def assert_counted(condition, k: int, periods: int) -> None:
    """The trip in period k came after the condition had held `periods` periods in a row
    (within one: the trace's references are this period's, the monitor's the last one's)."""
    assert periods - 1 <= held_for(condition, k) <= periods + 1, held_for(condition, k)


def step_start_s(out: Outcome, index: int) -> float:
    return out.engine.records[index].start_s


# --- the disk: jams ---------------------------------------------------------------------

# (what, recipe, the jam's time after its step began, the longest time to trip, s);
# measured: 0.968, 0.856, 0.128, 0.562, 0.106, 0.128 s
DISK_JAMS = {
    "record_profile 1.6 rpm, 50 N": (pressed(50.0, PROFILE), 4.0, 1.0),
    "record_profile 1.6 rpm, 300 N": (pressed(300.0, PROFILE), 4.0, 0.9),
    "run-in 33 rpm, 250 N": (pressed(250.0, RUN_IN), 1.5, 0.15),
    "Stribeck sweep at its slowest, 2 rpm, 250 N": (pressed(250.0, SWEEP), 3.7, 0.6),
    "Stribeck sweep at its fastest, 98 rpm, 250 N": (pressed(250.0, SWEEP), 1.2, 0.15),
    "wear test 300 rpm, 200 N": (pressed(200.0, WEAR), 2.5, 0.15),
}


@pytest.mark.parametrize("case", list(DISK_JAMS))
def test_a_disk_jam_trips_the_disk_stall_at_every_speed_and_force_of_the_examples(case):
    """The jam (50 N m, beyond the motor's 30 N m) stops the disk; the speed loop drives its
    motor to the peak torque; 0.1 s at the limit without a count of motion trips, the disk
    drive off, the specimen lifted. At a crawl the loop's integral takes most of the time
    (record_profile: 0.87 s to wind up from a 1.6 rpm error); before this trip the disk
    stood at 0 rpm under the peak torque until the step's timeout."""
    recipe, after_s, within_s = DISK_JAMS[case]
    probe = run(recipe)  # the same run without the fault: where its step begins
    at_s = round(step_start_s(probe, 1) + after_s, 3)
    out = run(recipe, [{"type": "disk_jam", "at_s": at_s}])
    assert_failed_by(out, "disk_stall")
    k = out.trip_period()
    assert 0.0 < k * PERIOD_S - at_s <= within_s
    # the 50 periods before the trip: the torque commanded at its limit in the period
    # before, the disk under its standstill speed on both encoders; not so one earlier
    assert_counted(lambda j: abs(out.rows[j - 1][13]) >= DISK_STALL_NM
                   and out.disk_rpm(j) < DISK_STILL_RPM, k, STALL_PERIODS)
    assert out.trip.values["duration_s"] == pytest.approx(0.1)
    assert_disk_off_and_lifted(out)
    summary = out.engine.summary()
    assert "stribeck_fit" not in summary  # a sweep cut short by a jam reports no fit


def test_a_disk_stalled_from_rest_trips_before_record_profile_starts_it():
    """Jammed before record_profile asks it to turn: it trips from rest as well."""
    out = run(pressed(300.0, PROFILE), [{"type": "disk_jam", "at_s": 0.0}])
    assert_failed_by(out, "disk_stall")
    assert out.engine.records[-2].type == "record_profile"
    assert out.trip_period() * PERIOD_S - step_start_s(out, 1) < 1.2
    assert_disk_off_and_lifted(out)


@pytest.mark.parametrize("case", ["record_profile 1.6 rpm, 300 N", "wear test 300 rpm, 200 N"])
def test_a_disk_asked_to_turn_that_stands_still_trips_the_standstill_on_its_own(case):
    """With the stall timer off (60 s) the standstill check finds the jam alone: the disk
    under 0.5 rpm on its own encoder for 2 s while its reference asks at least 1 rpm."""
    recipe, after_s, _ = DISK_JAMS[case]
    probe = run(recipe)
    at_s = round(step_start_s(probe, 1) + after_s, 3)
    out = run(recipe, [{"type": "disk_jam", "at_s": at_s}], rig={"interlocks": STALL_OFF})
    assert_failed_by(out, "disk_standstill")
    k = out.trip_period()
    # (the reference the monitor judges by is the one the loops used: the last period's)
    assert_counted(lambda j: abs(out.rows[j][6]) < DISK_STILL_RPM
                   and abs(out.rows[j - 1][7]) >= 2 * DISK_STILL_RPM, k, STANDSTILL_PERIODS)
    assert 1.99 < k * PERIOD_S - at_s <= 2.2
    assert out.trip.values["reference_rpm"] == pytest.approx(
        PROFILE["rpm"] if "profile" in case else WEAR["rpm"], rel=1e-3)
    assert_disk_off_and_lifted(out)


# --- the disk: runaways -----------------------------------------------------------------


@pytest.mark.parametrize("case,band_rpm,earlier_s", [
    ("record_profile 1.6 rpm, 300 N", 0.5, 0.01), ("wear test 300 rpm, 200 N", 60.0, 0.0)])
def test_a_disk_runaway_trips_the_following_error_in_a_band_relative_to_the_reference(
        case, band_rpm, earlier_s):
    """The disk drive adds 40 N m its speed loop cannot brake (30 N m): the disk runs away
    from its reference. The band is 20 % of the reference, at least 0.5 rpm, at most 100
    rpm: the disk trips 0.5 s after it left the band (at 1.6 rpm: 0.5 rpm), earlier than
    the old absolute band of 100 rpm would have."""
    recipe, after_s, _ = DISK_JAMS[case]
    probe = run(recipe)
    at_s = round(step_start_s(probe, 1) + after_s, 3)
    out = run(recipe, [{"type": "disk_runaway", "at_s": at_s}])
    k = out.trip_period()
    if out.trip.name == "disk_overspeed":
        # at a crawl the runaway may reach the overspeed limit (~0.63 s) about when the
        # following error's 0.5 s ends: either catches it, within 0.7 s, drive off
        assert_failed_by(out, "disk_overspeed")
        assert 0.0 < k * PERIOD_S - at_s <= 0.7
        assert_disk_off_and_lifted(out)
        return
    assert_failed_by(out, "disk_following_error")
    assert out.trip.values["band_rpm"] == pytest.approx(band_rpm, rel=1e-3)
    assert_counted(lambda j: abs(out.rows[j - 1][7] - out.motor_rpm[j]) > band_rpm, k,
                   FOLLOWING_PERIODS)
    assert 0.49 < k * PERIOD_S - at_s <= 0.52
    old = next(j for j in range(round(at_s / PERIOD_S), k + 1)
               if abs(out.rows[j - 1][7] - out.motor_rpm[j]) > 100.0) + FOLLOWING_PERIODS
    assert (old - k) * PERIOD_S > earlier_s
    assert_disk_off_and_lifted(out)


# --- the vertical axis ------------------------------------------------------------------


@pytest.mark.parametrize("lowering_rpm,force_n", [(330.0, 200.0), (100.0, 50.0)])
def test_a_spindle_jammed_while_lowering_trips_the_vertical_stall(lowering_rpm, force_n):
    """The spindle seizes (5 N m, beyond the motor's 1.5 N m) as the touchdown lowers: the
    speed loop drives the motor to its peak; 0.1 s at the limit without moving trips, the
    vertical drive off, the disk stopped. (By default the encoder_frozen check under
    torque finds it first, within 5 periods; it is turned off here.)"""
    recipe = pressed(force_n, lowering_speed_rpm=lowering_rpm)
    out = run(recipe, [{"type": "vertical_jam", "at_s": 0.03}], rig={"interlocks": FROZEN_OFF})
    assert_failed_by(out, "vertical_stall")
    k = out.trip_period()
    assert_counted(lambda j: abs(out.rows[j - 1][12]) >= VERTICAL_STALL_NM
                   and abs(out.rows[j][9]) < VERTICAL_STILL_RPM, k, STALL_PERIODS)
    assert k * PERIOD_S - 0.03 <= 0.2  # measured: 0.114 s (330 rpm), 0.184 s (100 rpm)
    assert out.trip.untrusted == {VERTICAL} and out.io.disabled_drives() == (True, False)
    assert abs(out.io.truth().disk_speed_rad_s) * RAD_S_TO_RPM < SAFE_RPM


def test_by_default_a_spindle_jammed_while_lowering_trips_within_5_periods():
    out = run(pressed(200.0), [{"type": "vertical_jam", "at_s": 0.03}])
    assert_failed_by(out, "encoder_frozen")
    assert out.trip_period() * PERIOD_S - 0.03 <= 0.015


def test_a_spindle_jammed_in_the_lift_off_trips_the_vertical_stall():
    """Pressed at 300 N, jammed just before the lift-off: the lift pulls at the peak torque
    in vain; 0.1 s of it trips (the disk at rest: nothing else to stop)."""
    recipe = pressed(300.0, {"type": "hold", "duration_s": 1.0})
    probe = run(recipe)
    at_s = round(step_start_s(probe, 2) - 0.01, 3)
    out = run(recipe, [{"type": "vertical_jam", "at_s": at_s}], rig={"interlocks": FROZEN_OFF})
    assert_failed_by(out, "vertical_stall")
    assert out.engine.records[-2].type == "lift_off"
    assert out.trip.values["torque_nm"] == pytest.approx(-1.5)
    assert 0.1 < out.trip_period() * PERIOD_S - at_s <= 0.2
    assert out.trip.untrusted == {VERTICAL}


def test_a_spindle_asked_to_move_that_stands_still_trips_the_standstill_on_its_own():
    """With both the encoder_frozen torque check and the stall timer off, the standstill
    check finds the seized spindle of a 100 rpm lowering: 2 s under 10 rpm while asked at
    least 20 rpm."""
    out = run(pressed(50.0, lowering_speed_rpm=100.0), [{"type": "vertical_jam", "at_s": 0.03}],
              rig={"interlocks": FROZEN_OFF | STALL_OFF})
    assert_failed_by(out, "vertical_standstill")
    k = out.trip_period()
    assert_counted(lambda j: abs(out.rows[j][9]) < VERTICAL_STILL_RPM
                   and abs(out.rows[j - 1][11]) >= 20.0, k, STANDSTILL_PERIODS)
    assert 2.0 < k * PERIOD_S - 0.03 <= 2.02
    assert out.trip.untrusted == {VERTICAL}


def test_a_vertical_drive_too_weak_for_a_slow_lowering_trips_the_relative_following_error():
    """Viscous friction tops the motor out at 50 rpm, asked to lower at 100 rpm: 50 rpm
    behind, beyond the band of 20 % (20 rpm), not the old absolute 300 rpm: trips 0.5 s
    after it left the band."""
    out = run(pressed(200.0, lowering_speed_rpm=100.0),
              rig={"vertical": {"viscous_nm_s_per_rad": 0.277, "initial_gap_mm": 2.0}})
    assert_failed_by(out, "vertical_following_error")
    k = out.trip_period()
    assert out.trip.values["band_rpm"] == pytest.approx(20.0)
    assert max(abs(row[9]) for row in out.rows[:k + 1]) < 51.0
    # counted once the motor moves (10 rpm): from rest its first periods are not
    assert_counted(lambda j: abs(out.rows[j - 1][11] - out.rows[j][9]) > 20.0
                   and abs(out.rows[j][9]) >= VERTICAL_STILL_RPM, k, FOLLOWING_PERIODS)
    assert out.trip.untrusted == {VERTICAL}


# --- a Stribeck curve of one speed --------------------------------------------------------

SLOW_TRIPS = {"stall_s": 60.0, "standstill_s": 60.0, "following_error_s": 60.0}
"""The disk's trips slowed down to a minute: what the Stribeck step does on its own."""


def test_a_stribeck_sweep_of_a_disk_that_did_not_turn_fails_the_step_instead_of_a_fit():
    """Jammed from the start with the disk's trips slowed down, the 2 s sweep records its
    2000 samples all at 0 m/s: the step fails at its end, naming the span it recorded, and
    no fit is reported (before: a fit mu_s = mu_c of one speed, RMS 5e-5)."""
    sweep = SWEEP | {"frequency_hz": 1.0, "periods": 2}
    out = run(pressed(200.0, sweep), [{"type": "disk_jam", "at_s": 0.0}],
              rig={"interlocks": SLOW_TRIPS})
    summary = out.engine.summary()
    assert summary["status"] == RunStatus.FAILED and out.engine.trip is None
    assert summary["reason"].startswith("the Stribeck recording's sliding speed swept 0 m/s")
    assert "a curve of one speed, no fit" in summary["reason"]
    assert "0.503 m/s needed" in summary["reason"]  # half of 2 x 48 rpm at the 0.1 m track
    sweep_record = summary["steps"][1]
    assert sweep_record["type"] == "harmonic_speed"
    assert "stribeck_fit" not in summary and "fit_mu_static" not in sweep_record["figures"]
    assert sweep_record["figures"]["stribeck_error"] == summary["reason"]
    assert sweep_record["end_s"] - sweep_record["start_s"] == pytest.approx(2.0, abs=0.003)


def test_the_examples_sweep_spans_most_of_the_speeds_it_asks():
    """The check leaves a good sweep alone: the reference rig's follows 2 to 98 rpm."""
    recipe = pressed(250.0, SWEEP | {"frequency_hz": 1.0, "periods": 2})
    out = run(recipe)
    assert out.engine.status is RunStatus.COMPLETED, out.engine.reason
    k0 = round(step_start_s(out, 1) / PERIOD_S)
    k1 = round(out.engine.records[1].end_s / PERIOD_S)
    v = [abs(row[6]) for row in out.rows[k0:k1]]
    assert (max(v) - min(v)) / 96.0 > 0.9
    assert "stribeck_fit" in out.engine.summary()


def test_process_stribeck_refuses_points_of_one_speed():
    n = 5000
    speed = np.full(n, 0.0)
    normal = np.full(n, 200.0)
    with pytest.raises(ValueError, match="a curve of one speed"):
        process_stribeck(speed, normal, 0.25 * normal, PERIOD_S, 1.0)
    # the same, turning: fitted
    t = np.arange(n) * PERIOD_S
    speed = 0.5 + 0.48 * np.sin(2 * math.pi * t)
    curve = process_stribeck(speed, normal, normal * (0.35 + 0.1 * np.exp(-speed / 0.05)),
                             PERIOD_S, 1.0)
    assert np.ptp(curve.sliding_speed_m_s) > 0.9


# --- no false trips ------------------------------------------------------------------------

RIGS = {"reference": {}, "suspended": {"suspension": {"fitted": True}}}


@pytest.mark.parametrize("rig", list(RIGS))
@pytest.mark.parametrize("example", ["stribeck-200N", "commissioning", "wear-test-dry"])
def test_no_stall_or_runaway_trips_on_an_example_recipe_run_clean(example, rig):
    """Every example recipe (harmonic sweeps through 2 rpm, touchdowns and lift-offs, disk
    ramps to 300 rpm, force steps, the drive identifications) on the reference and the
    suspended rig: completed, no interlock event, and each new counter stays at most a
    quarter of its limit (measured: following errors at most 30 periods of 250, stalls 0
    of 50, standstills 48 of 1000: record_profile's breakaway at 250 N)."""
    recipe = json.loads((EXAMPLES / f"{example}.json").read_text())
    assert_clean(run(recipe, rig=RIGS[rig], seed=3))


def assert_clean(out) -> None:
    """Completed, no interlock event, each new counter at most a quarter of its limit."""
    assert out.engine.status is RunStatus.COMPLETED, out.engine.reason
    assert not any(e.kind == "interlock" for e in out.engine.events)
    c = out.counters
    assert max(c["disk_following"], c["vertical_following"]) <= FOLLOWING_PERIODS / 4, c
    assert max(c["disk_stall"], c["vertical_stall"]) <= STALL_PERIODS / 4, c
    assert max(c["disk_standstill"], c["vertical_standstill"]) <= STANDSTILL_PERIODS / 4, c


# --- the reviewer's points: each with the run that failed before its fix ------------------


def test_a_stribeck_sweep_too_small_for_a_curve_is_refused_naming_amplitude_rpm():
    """50 rpm +- 0 with stribeck: before, it ran and reported a fit (mu_static 3.51, the
    exponent at its bound 5) of the speed ripple; now refused at validation."""
    for amplitude in (0.0, 1.99):
        recipe = pressed(200.0, SWEEP | {"amplitude_rpm": amplitude})
        with pytest.raises(RecipeError) as info:
            validate_recipe(recipe, RigConfig())
        (error,) = info.value.errors
        assert error["loc"] == ["steps", 1, "amplitude_rpm"]
        assert "under the 2 rpm a Stribeck recording needs" in error["msg"]
        assert error["type"] == "stribeck_amplitude"
    validate_recipe(pressed(200.0, SWEEP | {"amplitude_rpm": 2.0}), RigConfig())
    validate_recipe(pressed(200.0, SWEEP | {"amplitude_rpm": 0.0, "stribeck": False}),
                    RigConfig())


def test_the_sweep_is_measured_on_the_phase_averaged_points_not_the_raw_span():
    """A disk that spins up from rest to 50 rpm and then holds it with its ripple: its raw
    span is the whole 0.52 m/s (the old check passed it), but it swept nothing in phase
    with the harmonic asked; a real sweep of 4 rpm (the smallest accepted) is measured
    within 5 % of what it asks."""
    n = 2500  # one period at 0.2 Hz
    t = np.arange(n) * PERIOD_S
    rng = np.random.default_rng(1)
    r = 0.1 * 2 * math.pi / 60  # m/s per rpm at the reference track radius
    spin_up = np.minimum(t / 0.2, 1.0) * 50.0 * r
    ripple = 0.38 * r * np.sin(2 * math.pi * 5 * t) + rng.normal(0, 0.1 * r, n)
    normal = np.full(n, 200.0)
    held = spin_up + ripple
    assert np.ptp(held) > 0.5
    assert swept_span_m_s(held, normal, PERIOD_S, 0.2) < 0.25 * 2 * 2.0 * r
    swept = 50.0 * r + 2.0 * r * np.sin(2 * math.pi * 0.2 * t) + ripple
    assert swept_span_m_s(swept, normal, PERIOD_S, 0.2) == pytest.approx(4.0 * r, rel=0.05)
    with pytest.raises(ValueError, match="a curve of one speed"):
        process_stribeck(held, normal, 0.4 * normal, PERIOD_S, 0.2,
                         min_speed_span_m_s=2.0 * r)


def test_a_stribeck_sweep_from_rest_that_never_sweeps_fails_its_step():
    """From rest, a 50 +- 48 rpm sweep with the disk jammed 0.3 s into it (its trips slowed
    down): the spin-up spans 0 to over 48 rpm on its own, which the old raw span counted;
    the phase-averaged sweep fails the step."""
    sweep = SWEEP | {"frequency_hz": 1.0, "periods": 2}
    probe = run(pressed(200.0, sweep))
    at_s = round(step_start_s(probe, 1) + 0.3, 3)
    out = run(pressed(200.0, sweep), [{"type": "disk_jam", "at_s": at_s}],
              rig={"interlocks": SLOW_TRIPS})
    k0 = round(step_start_s(out, 1) / PERIOD_S)
    # it did turn at first: a raw span over the 48 rpm (0.503 m/s) the old check needed
    assert max(abs(row[6]) for row in out.rows[k0:]) > 48.0
    summary = out.engine.summary()
    assert summary["status"] == RunStatus.FAILED and out.engine.trip is None
    assert summary["reason"].startswith("the Stribeck recording's sliding speed swept")
    assert "stribeck_fit" not in summary


LOW_HIGH = {"1.0 rpm, 1250 N": (1.0, 1250.0), "1.05 rpm, 1250 N": (1.05, 1250.0),
            "1.1 rpm, 1200 N": (1.1, 1200.0), "1.6 rpm, 1250 N": (1.6, 1250.0)}


@pytest.mark.parametrize("case", list(LOW_HIGH))
def test_no_standstill_trip_at_the_slowest_speed_judged_and_the_highest_force(case):
    """The breakaway at a crawl under the highest force a run reaches (the tangential
    limit's 570 N of friction at mu_s 0.45): the loop's integral takes up to 0.98 s to
    build the torque (491 periods at 1.0 rpm; 438 of the old 500 at 1.05 rpm): within
    half the 2 s standstill time, and the run completes."""
    rpm, force = LOW_HIGH[case]
    out = run(pressed(force, {"type": "disk_speed", "rpm": rpm, "duration_s": 3.0}))
    assert out.engine.status is RunStatus.COMPLETED, out.engine.reason
    limit = out.engine.monitor.standstill_periods
    assert out.counters["disk_standstill"] <= 0.55 * limit, (out.counters, limit)
    assert limit == STANDSTILL_PERIODS
    assert out.counters["disk_stall"] == 0


def test_a_reference_of_exactly_twice_the_standstill_speed_is_judged():
    """1.0 rpm: the prefiltered reference only approaches it, so before the fix a disk
    jammed at 1.0 rpm was never judged for standstill; the unfiltered reference asks it."""
    recipe = pressed(300.0, {"type": "disk_speed", "rpm": 1.0, "duration_s": 6.0})
    out = run(recipe, [{"type": "disk_jam", "at_s": 0.0}], rig={"interlocks": STALL_OFF})
    assert_failed_by(out, "disk_standstill")
    assert out.trip.values["reference_rpm"] == pytest.approx(1.0)
    assert 1.99 < out.trip_period() * PERIOD_S - step_start_s(out, 1) <= 2.1
    assert_disk_off_and_lifted(out)


def test_the_stall_message_and_the_following_error_limits_say_what_is_judged():
    monitor = Monitor(exact_model(RigConfig()), 5.0)
    limits, bands = monitor.limits(), monitor.bands()
    assert limits["disk_following_error"] == pytest.approx(20.0)
    assert limits["vertical_following_error"] == pytest.approx(20.0)
    assert bands["disk_following_error"] == pytest.approx(
        {"pct_of_reference": 20.0, "floor_rpm": 0.5, "cap_rpm": 100.0})
    assert bands["vertical_following_error"] == pytest.approx(
        {"pct_of_reference": 20.0, "floor_rpm": 10.0, "cap_rpm": 300.0})
    trip = monitor._stall("disk_stall", "disk motor", 28.6, 28.5, 0.0, 0.5 * 0.10472, 50)
    assert "at its torque limit (at least 95 % of its 30 N m peak: 28.50 N m)" in trip.message
    assert trip.values["peak_torque_nm"] == 30.0


@pytest.mark.parametrize("field,cap", [("disk_standstill_rpm", "disk_following_error_rpm"),
                                       ("vertical_standstill_rpm",
                                        "vertical_following_error_rpm")])
def test_a_standstill_speed_at_or_over_its_following_error_cap_is_refused(field, cap):
    """Before, disk_standstill_rpm 150 with the cap 100 was accepted: a band of floor 150
    and cap 100, and a reference of 300 rpm needed to count as asking the disk to turn."""
    with pytest.raises(ValueError) as info:
        load_rig({"interlocks": {field: 20.0, cap: 20.0}})
    text = str(info.value)
    assert f"interlocks.{field}" in text and f"must be under {cap} 20 rpm" in text
    load_rig({"interlocks": {field: 19.0, cap: 20.0}})


def test_the_clutch_facing_rig_runs_the_stribeck_example_without_a_trip():
    rig = json.loads((EXAMPLES / "clutch-facing-rig.json").read_text())
    recipe = json.loads((EXAMPLES / "stribeck-200N.json").read_text())
    out = run(recipe, rig=rig, seed=2)
    assert_clean(out)
    assert "stribeck_fit" in out.engine.summary()


def test_a_motor_turning_on_a_slipping_belt_trips_the_disk_standstill():
    """The disk motor follows its 10 rpm reference (the speed loop's encoder), the disk's
    own encoder reads 0.3 rpm (a belt that slips, not exactly 0: the encoders' frozen
    check does not see it): the disk does not turn. Before, either encoder over 0.5 rpm
    counted as moving and nothing tripped; now the standstill trips after 2 s, on the
    disk's own encoder."""
    from types import SimpleNamespace

    from tribo.controller.rig_io import Measurement
    from tribo.controller.units import RPM_TO_RAD_S

    config = RigConfig()
    monitor = Monitor(exact_model(config), 5.0)
    ref = 10.0 * RPM_TO_RAD_S
    disk = SimpleNamespace(filtered_ref_rad_s=ref, speed_ref_rad_s=ref, torque_ref_nm=None,
                           pi=SimpleNamespace(output=2.0))
    vertical = SimpleNamespace(applied_speed_ref_rad_s=0.0, mode="position")
    monitor.watch(vertical, disk, SimpleNamespace(in_contact=False))
    rng = np.random.default_rng(0)
    trip, periods = None, 0
    while trip is None and periods < 1200:
        periods += 1
        n, t = rng.normal(0.0, 0.3, 2)
        m = Measurement(normal_force_n=n, tangential_force_n=t,
                        disk_motor_speed_rad_s=ref * config.disk.belt_ratio,
                        disk_speed_rad_s=0.3 * RPM_TO_RAD_S)
        trip = monitor.check(m, n, t)
    assert trip is not None and trip.name == "disk_standstill", trip
    assert periods == STANDSTILL_PERIODS
    assert trip.values["speed_rpm"] == pytest.approx(0.3)


def test_the_smallest_stribeck_amplitude_accepted_records_a_curve():
    """50 +- 2 rpm at 0.2 Hz after a 50 rpm step: the sweep check passes it and the fit is
    the reference pair's flat friction there (mu 0.35 at 48 to 52 rpm, far beyond its
    Stribeck speed)."""
    out = run(pressed(250.0, {"type": "disk_speed", "rpm": 50.0, "duration_s": 2.0},
                      SWEEP | {"amplitude_rpm": 2.0, "frequency_hz": 0.2}))
    summary = out.engine.summary()
    assert summary["status"] == RunStatus.COMPLETED, summary["reason"]
    assert "stribeck_error" not in summary["steps"][2]["figures"]
    assert summary["stribeck_fit"]["mu_coulomb"] == pytest.approx(0.35, abs=0.005)
