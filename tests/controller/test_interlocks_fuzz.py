"""Fuzzing the interlocks with the simulated rig's faults: a fixed, seeded sample of runs
(a recipe of a few shapes, one to three random faults of any type with random valid
parameters) and of runs without faults on rigs with plausible non-default parameters,
each judged by properties that must hold whatever the fault:

- the engine never raises: a fault is met through the readings, never as an exception;
- every trace row is a number in every column, except the friction coefficient (NaN
  below 5 N of normal force by design) and a speed reference while its drive is in torque
  mode (the drive identification's torque steps read NaN there by design);
- the run ends: the engine is idle at most `END_WITHIN_S` after the recipe's own
  duration (every step and the safe stop have timeouts; a run that hangs is a bug);
- a run an interlock tripped is failed, its reason naming the interlock;
- each axis still trusted reaches its safe state: the specimen lifted off the disk (by
  the truth of the simulation, not the readings) unless the vertical axis was left
  untrusted, the disk stopped unless the disk axis was. The only fault that may keep a
  trusted axis from it is an I/O timeout still in force at the end: the readings are
  stale and the rig cannot be judged (io.answering is False); nor can a vertical axis lift
  that makes no torque, or whose spindle a jam beyond its peak torque holds. A jam, a
  runaway, a frozen or jumping encoder either do not prevent the safe state or must trip
  an interlock that leaves their axis untrusted;
- the true normal force never passes the normal force limit by more than
  `FORCE_MARGIN_N`: every recipe here presses at most 400 N, so nothing but a fault and
  the reaction to it can bring the force near the 1800 N limit;
- without faults, nothing trips and the run completes (a false trip stops real tests).

The sample is drawn once from `FUZZ_SEED`, so every run of this file judges the same cases
bit for bit (the simulated rig's noise is seeded too). Cases that fail through a bug found
by the fuzzing are marked `xfail(strict=True)` with the bug (`BUGS`): the properties
themselves are not weakened, and a fix turns the mark into a failure to remove.
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass
from pathlib import Path

import pytest

from tribo.controller.axes import DISK, LOAD_CELL, VERTICAL, VERTICAL_ENCODER
from tribo.controller.engine import Engine
from tribo.controller.faults import FAULT_TYPES
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, load_rig
from tribo.controller.units import RAD_S_TO_RPM

FUZZ_SEED = 20_240_917
"""Draws the sample (chosen; any seed gives a valid sample, this one is the one judged)."""
FAULT_CASES = 100
NORMAL_LIMIT_N = 1800.0
"""The reference rig's normal force trip: 90 % of the load cell's 2000 N range."""
FORCE_MARGIN_N = 150.0
"""What the true force may pass the limit by (as `test_interlocks.py`): the trip within one
period, the drive's reversal within another."""
SAFE_RPM = 0.1
"""The disk counts as stopped below this (the engine's SAFE_DISK_SPEED_RPM)."""
END_WITHIN_S = 60.0
"""A run ends at most this long after its recipe would have without a fault (a safe stop
lifts within 60 s or fails; a touchdown gives up after its 30 s timeout)."""

FRICTION_COEFFICIENT, DISK_SPEED_REF, VERTICAL_SPEED_REF = 5, 7, 11
"""Trace columns that may be NaN (`controller.trace`)."""

EXAMPLE = json.loads((Path(__file__).parents[2] / "examples" / "stribeck-200N.json").read_text())

NOMINAL_S = {"speed": 3.4, "harmonic": 3.3, "force": 2.8, "identify": 3.0, "example": 70.6}
"""Each recipe shape's duration without a fault, s (measured: the longest of its variants)."""
SHAPES = tuple(NOMINAL_S)


def recipe_of(shape: str, rng: random.Random) -> dict:
    """A recipe of `shape`, its parameters drawn by `rng`; none presses more than 400 N."""
    force = rng.choice([100.0, 200.0, 300.0, 400.0])
    if shape == "speed":
        return {"name": "speed", "steps": [
            {"type": "touchdown", "force_n": force},
            {"type": "disk_speed", "rpm": rng.choice([30.0, 300.0, 600.0]), "duration_s": 2.0},
            {"type": "lift_off"}]}
    if shape == "harmonic":
        return {"name": "harmonic", "steps": [
            {"type": "touchdown", "force_n": force},
            {"type": "harmonic_speed", "mean_rpm": 50.0, "amplitude_rpm": 48.0,
             "frequency_hz": 1.0, "periods": 2, "stribeck": True}]}
    if shape == "force":
        return {"name": "force", "steps": [
            {"type": "touchdown", "force_n": 100.0},
            {"type": "force", "force_n": force, "duration_s": 0.5},
            {"type": "force", "force_n": 50.0, "duration_s": 0.5, "ramp_s": 0.2},
            {"type": "force", "force_n": 400.0, "duration_s": 0.5}]}
    if shape == "identify":
        return {"name": "identify", "steps": [
            {"type": "tare", "duration_s": 0.5},
            {"type": "identify_drive", "axis": rng.choice(["disk", "vertical"])}]}
    return EXAMPLE


def _log_uniform(rng: random.Random, low: float, high: float) -> float:
    return math.exp(rng.uniform(math.log(low), math.log(high)))


def fault_of(kind: str, rng: random.Random, run_s: float) -> dict:
    """A fault of type `kind` at a random time within the run, lasting a random time or to
    the end, its parameters drawn over their whole valid ranges (`controller.faults`)."""
    fault: dict = {"type": kind, "at_s": round(rng.uniform(0.0, run_s), 3)}
    if rng.random() < 0.5:
        fault["duration_s"] = round(_log_uniform(rng, 1e-3, 5.0), 4)
    if kind in ("load_cell_stuck", "load_cell_dropout"):
        fault["channel"] = rng.choice(["normal", "tangential", "both"])
    elif kind == "load_cell_saturated":
        fault["channel"] = rng.choice(["normal", "tangential"])
        fault["direction"] = rng.choice(["positive", "negative"])
    elif kind in ("encoder_frozen", "encoder_jump"):
        fault["encoder"] = rng.choice(["vertical", "disk_motor", "disk"])
        if kind == "encoder_jump":
            fault["counts"] = rng.choice([1, -1]) * round(_log_uniform(rng, 1.0, 1e9))
    elif kind in ("disk_jam", "vertical_jam"):
        fault["torque_nm"] = round(_log_uniform(rng, 0.1 if kind == "disk_jam" else 1e-3, 1e4), 3)
    elif kind == "disk_runaway":
        fault["torque_nm"] = rng.choice([1, -1]) * round(_log_uniform(rng, 0.1, 1e4), 3)
    elif kind == "specimen_break":
        fault["stiffness_factor"] = round(_log_uniform(rng, 1e-4, 0.99), 5)
    elif kind == "drive_fault":
        fault["drive"] = rng.choice(["vertical", "disk"])
    return fault


@dataclass(frozen=True)
class Case:
    shape: str
    recipe: dict
    faults: list[dict]
    seed: int
    rig: dict
    nominal_s: float


def fault_sample() -> dict[str, Case]:
    """`FAULT_CASES` cases: the first fault's type cycles through every type (ten cases
    each), the shape shifts so that each type meets every shape; up to two more faults of
    any type."""
    rng = random.Random(FUZZ_SEED)
    cases = {}
    for i in range(FAULT_CASES):
        kind = FAULT_TYPES[i % len(FAULT_TYPES)]
        shape = SHAPES[(i + i // len(FAULT_TYPES)) % len(SHAPES)]
        recipe = recipe_of(shape, rng)
        run_s = NOMINAL_S[shape]
        faults = [fault_of(kind, rng, run_s)]
        faults += [fault_of(rng.choice(FAULT_TYPES), rng, run_s)
                   for _ in range(rng.randint(0, 2))]
        cases[f"fault{i:02d}-{shape}-{kind}"] = Case(shape, recipe, faults,
                                                     rng.randrange(1000), {}, run_s)
    return cases


RIGS = {
    "suspension": {"suspension": {"fitted": True}},
    "heavy_disk": {"disk": {"inertia_kgm2": 0.02}},
    "stiff_spindle_friction": {"vertical": {"coulomb_torque_nm": 0.1}},
    "noisy_cell": {"load_cell": {"noise_n": 1.0}},
    "reference": {},
}
"""Plausible rigs other than the reference one: the leaf springs fitted, a disk of 2.5
times the inertia, twice the vertical Coulomb friction, a load cell three times noisier."""

NO_FAULT_TABLE = (  # shape, rig, seed: every shape twice, every rig twice
    ("speed", "suspension", 1), ("harmonic", "heavy_disk", 2),
    ("force", "stiff_spindle_friction", 3), ("identify", "noisy_cell", 4),
    ("example", "reference", 5),
    ("speed", "heavy_disk", 2),  # the safe stop once took the disk as stopped too soon
    ("harmonic", "noisy_cell", 6), ("force", "suspension", 7),
    ("identify", "stiff_spindle_friction", 8), ("example", "reference", 9),
)


def no_fault_sample() -> dict[str, Case]:
    return {f"nofault{i}-{shape}-{rig}": Case(shape, recipe_of(shape, random.Random(seed)),
                                              [], seed, RIGS[rig], NOMINAL_S[shape])
            for i, (shape, rig, seed) in enumerate(NO_FAULT_TABLE)}


SPEED_300 = {"name": "speed", "steps": [
    {"type": "touchdown", "force_n": 200.0},
    {"type": "disk_speed", "rpm": 300.0, "duration_s": 3.0}, {"type": "lift_off"}]}
FORCE_STEPS = {"name": "force", "steps": [
    {"type": "touchdown", "force_n": 100.0}, {"type": "force", "force_n": 400.0, "duration_s": 0.5},
    {"type": "force", "force_n": 50.0, "duration_s": 0.5, "ramp_s": 0.2},
    {"type": "force", "force_n": 400.0, "duration_s": 0.5}]}
IDENTIFY_VERTICAL = {"name": "identify", "steps": [
    {"type": "tare", "duration_s": 0.5}, {"type": "identify_drive", "axis": "vertical"}]}
IDENTIFY_DISK = {"name": "identify", "steps": [
    {"type": "tare", "duration_s": 0.5}, {"type": "identify_drive", "axis": "disk"}]}
PROFILE = {"name": "profile", "steps": [
    {"type": "touchdown", "force_n": 200.0}, {"type": "record_profile"}, {"type": "lift_off"}]}

REPRODUCTIONS = {
    # the smallest cases the fuzzing found for each bug it found, kept as regression cases
    # (those of a bug not fixed yet marked in `KNOWN`, with the bug in `BUGS`)
    # a jam at the profile's 1.6 rpm: the run never ended (record_profile's timeout now)
    "repro-record-profile-jammed": Case("profile", PROFILE, [
        {"type": "disk_jam", "at_s": 1.0}], 0, {}, 39.1),
    # a lasting trip masked later ones: the dropped-out tangential channel hid the lost
    # vertical torque for the whole safe stop, whose failure then replaced the reason
    "repro-dropout-masks-lost-torque": Case("speed", SPEED_300, [
        {"type": "load_cell_dropout", "channel": "tangential", "at_s": 1.5},
        {"type": "vertical_torque_lost", "at_s": 1.5}], 0, {}, 4.1),
    # frozen during the 50 N ramp (the specimen lifts off), the 400 N step drove the
    # carrier back in blind: 2011 N (now caught under torque, lifted by force)
    "repro-frozen-vertical-recontact": Case("force", FORCE_STEPS, [
        {"type": "encoder_frozen", "encoder": "vertical", "at_s": 1.605}], 0, {}, 2.8),
    # frozen in the return to the start position 0.5 mm above the disk: 6745 N
    "repro-frozen-vertical-identify-return": Case("identify", IDENTIFY_VERTICAL, [
        {"type": "encoder_frozen", "encoder": "vertical", "at_s": 1.6}], 0, {}, 3.0),
    # the step fails on the contact first, the trip follows: 4386 N, the trip not in the
    # reason
    "repro-frozen-vertical-after-step-failure": Case("identify", IDENTIFY_VERTICAL, [
        {"type": "encoder_frozen", "encoder": "vertical", "at_s": 1.69}], 757, {}, 3.0),
    # BUG specimen_break_heals: broken during the touchdown's force phase for 1 s: 7818 N
    "repro-specimen-heals-in-touchdown": Case("speed", SPEED_300 | {"steps": [
        {"type": "touchdown", "force_n": 400.0}, *SPEED_300["steps"][1:]]}, [
        {"type": "specimen_break", "at_s": 0.5, "duration_s": 1.0}], 0, {}, 4.1),
    # the safe stop braked the disk from the identification's 35 rpm and took one reading
    # under 0.05 rpm for rest: the run ended with it at 0.109 rpm
    "repro-disk-rings-after-trip": Case("identify", IDENTIFY_DISK, [
        {"type": "load_cell_saturated", "channel": "tangential", "direction": "negative",
         "at_s": 0.669}], 966, {}, 3.0),
}

CASES = {**fault_sample(), **no_fault_sample(), **REPRODUCTIONS}

# --- the run and its properties ------------------------------------------------------------


@dataclass
class Outcome:
    engine: Engine
    io: SimulatedRigIO
    rows: list[tuple]
    max_true_force_n: float


def run(case: Case) -> Outcome:
    """The case's recipe on its rig (commissioned exactly), stepped until the engine is
    idle or `END_WITHIN_S` past the recipe's nominal end."""
    config = load_rig({**case.rig, "faults": case.faults})
    model = exact_model(config)
    io = SimulatedRigIO(config, case.seed)
    engine = Engine(io, model)
    engine.start(validate_recipe(case.recipe, config, model=model))
    period_s = config.sampling.period_s
    rows = []
    max_force = 0.0
    for _ in range(round((case.nominal_s + END_WITHIN_S) / period_s)):
        rows.append(engine.step())
        max_force = max(max_force, io.truth().normal_force_n)
        if engine.state is EngineState.IDLE:
            break
    return Outcome(engine, io, rows, max_force)


def violations(case: Case, out: Outcome) -> list[str]:
    """Every property the run breaks, in words (empty: it holds them all)."""
    found = []
    engine = out.engine
    torque_from = {axis: min((k for k, s in enumerate(case.recipe["steps"])
                              if s["type"] == "identify_drive" and s["axis"] == axis),
                             default=math.inf) for axis in ("disk", "vertical")}
    for row in out.rows:
        bad = [i for i, v in enumerate(row) if not math.isfinite(v)
               and i != FRICTION_COEFFICIENT
               and not (i == DISK_SPEED_REF and row[1] >= torque_from["disk"])
               and not (i == VERTICAL_SPEED_REF and (row[1] >= torque_from["vertical"]
                                                     or VERTICAL_ENCODER in engine.untrusted))]
        if bad:
            found.append(f"columns {bad} not finite at t = {row[0]:.3f} s: {row}")
            break
    if engine.state is not EngineState.IDLE:
        found.append(f"the run did not end within {END_WITHIN_S:g} s of its nominal "
                     f"{case.nominal_s:g} s (state {engine.state}, step {engine.step_index})")
        return found
    reason = engine.reason or ""
    # the trip's reason first, or after a step's failure that came before it
    if engine.trip is not None and not (engine.status is RunStatus.FAILED and (
            reason.startswith("interlock ") or "; then interlock " in reason)):
        found.append(f"{engine.trip.name} tripped but the run is {engine.status}, reason "
                     f"{engine.reason!r}")
    truth = out.io.truth()
    disk_rpm = abs(truth.disk_speed_rad_s) * RAD_S_TO_RPM
    if out.io.answering:  # stale readings (an I/O timeout not yet declared): not judged
        # the vertical axis can lift: its drive on, and its encoder or the load cell to go by
        # (and a motor that makes no torque, as a lost torque leaves it, lifts nothing, nor
        # one whose spindle a jam beyond its peak torque holds)
        peak_nm = out.engine.rig.vertical.peak_torque_nm
        torque_lost = any(f["state"] == "active" and (
            f["type"] == "vertical_torque_lost"
            or (f["type"] == "vertical_jam" and f["torque_nm"] >= peak_nm))
            for f in out.io.fault_states())
        can_lift = VERTICAL not in engine.untrusted and not torque_lost and not (
            {VERTICAL_ENCODER, LOAD_CELL} <= engine.untrusted)
        if can_lift and truth.in_contact:
            found.append(f"the specimen is still in contact ({truth.normal_force_n:.1f} N) "
                         f"with the vertical axis trusted (untrusted "
                         f"{sorted(engine.untrusted)}; reason {engine.reason!r})")
        if DISK not in engine.untrusted and not disk_rpm < SAFE_RPM:
            found.append(f"the disk still turns at {disk_rpm:.3f} rpm with the disk axis "
                         f"trusted (untrusted {sorted(engine.untrusted)}; reason "
                         f"{engine.reason!r})")
    if not out.max_true_force_n <= NORMAL_LIMIT_N + FORCE_MARGIN_N:
        found.append(f"the true normal force reached {out.max_true_force_n:.0f} N (reason "
                     f"{engine.reason!r})")
    if not case.faults and not (engine.trip is None and engine.status is RunStatus.COMPLETED):
        found.append(f"a false trip without faults: {engine.status}, {engine.reason!r}")
    return found


BUGS = {
    # found by this fuzzing and not fixed yet: each names what the code does wrong
    "specimen_break_heals": (
        "BUG (fault model and touchdown) a specimen_break with a duration gives the specimen "
        "its full stiffness back when it ends; during a touchdown, where contact_lost is not "
        "watched, the force loop has by then pushed the carrier about 1 mm into the broken "
        "specimen, and the true force leaps to 7-17 kN within one period"),
}
KNOWN: dict[str, tuple[str, ...]] = {
    "repro-specimen-heals-in-touchdown": ("specimen_break_heals",),
}
"""The cases that fail through a bug of `BUGS`: expected to fail until it is fixed."""


def _params() -> list:
    params = []
    for name, case in CASES.items():
        marks = []
        if name in KNOWN:
            marks.append(pytest.mark.xfail(strict=True, raises=AssertionError,
                                           reason="; ".join(BUGS[bug] for bug in KNOWN[name])))
        params.append(pytest.param(case, id=name, marks=marks))
    return params


@pytest.mark.parametrize("case", _params())
def test_the_interlocks_hold_their_properties(case: Case):
    """The case's run keeps every property of the module docstring; the message lists the
    ones it breaks, with what reproduces it (rig, recipe, faults, seed)."""
    out = run(case)
    broken = violations(case, out)
    assert not broken, "\n".join([*broken, f"rig {case.rig}", f"recipe {case.recipe}",
                                  f"faults {case.faults}", f"seed {case.seed}"])
