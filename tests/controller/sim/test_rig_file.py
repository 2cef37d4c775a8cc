"""The rig file: every accepted rig is one the simulation and the controllers can run; the
others are refused naming the field and the limit. Its sections are the hardware facts and
the simulation's truth, each field defined once.

A fuzz over the field ranges (a fixed seed) runs every rig it accepts through a short
recipe: no reading may ever be NaN or infinite, and a rig left idle must be safe.
"""

from __future__ import annotations

import json
import math
import pickle
import random

import pytest

from tribo.controller.axes import DISK, VERTICAL, VERTICAL_ENCODER
from tribo.controller.engine import Engine
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import RigModel
from tribo.controller.recipe import RecipeError, validate_recipe
from tribo.controller.rig_facts import (
    DiskFacts,
    FrictionPairFacts,
    InterlockConfig,
    LoadCellFacts,
    RigFacts,
    SamplingFacts,
    SuspensionFacts,
    VerticalFacts,
)
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import (
    RigConfig,
    RigConfigError,
    exact_model,
    load_rig,
    rig_section,
)
from tribo.controller.sim.truth import (
    DiskTruth,
    FrictionPairTruth,
    LoadCellTruth,
    SamplingTruth,
    SuspensionTruth,
    VerticalTruth,
)
from tribo.controller.units import RPM_TO_RAD_S

RECIPE = {"name": "fuzz", "steps": [{"type": "touchdown", "force_n": 50},
                                    {"type": "disk_speed", "rpm": 10, "duration_s": 0.5},
                                    {"type": "lift_off"}]}
SECTIONS = ("sampling", "vertical", "suspension", "disk", "friction_pair", "load_cell",
            "thermal")
HEAT_AND_WEAR = {("friction_pair", f) for f in ("fade_per_k", "specific_wear_rate_mm3_per_n_m",
                                                "pin_contact_area_mm2",
                                                "pin_expansion_um_per_k")}
"""Fields drawn from a stream of their own (with the thermal section), so that the
mechanical fields keep the cases the fuzz has always run."""


def ranged_fields(rig: RigConfig, heat_and_wear: bool = False):
    """(section, field, low, high) of every float field with a finite range: the mechanical
    ones, or (`heat_and_wear`) the thermal and wear ones."""
    for section in SECTIONS:
        for name, field in type(getattr(rig, section)).model_fields.items():
            if field.annotation is not float:
                continue
            if heat_and_wear != (section == "thermal" or (section, name) in HEAT_AND_WEAR):
                continue
            low = next((getattr(m, a) for m in field.metadata for a in ("ge", "gt")
                        if getattr(m, a, None) is not None), None)
            high = next((getattr(m, a) for m in field.metadata for a in ("le", "lt")
                         if getattr(m, a, None) is not None), None)
            if low is not None and high is not None:
                yield section, name, float(low), float(high)


def random_overrides(rng: random.Random, heat_rng: random.Random | None = None) -> dict:
    """About a third of the fields set anywhere in their ranges (log-uniform on wide ones);
    the thermal and wear fields from `heat_rng` when given."""
    out: dict = {}
    streams = [(rng, False)] + ([(heat_rng, True)] if heat_rng is not None else [])
    for stream, heat_and_wear in streams:
        for section, name, low, high in ranged_fields(RigConfig(), heat_and_wear):
            if stream.random() < 0.3:
                floor = max(low, 1e-12)
                value = (math.exp(stream.uniform(math.log(floor), math.log(high)))
                         if high / floor > 100 else stream.uniform(low, high))
                out.setdefault(section, {})[name] = value
    return out


def could_not_move(rig: RigConfig, name: str) -> bool:
    """A stall or standstill trip of the fuzz is a rig whose drive cannot move its axis
    for the recipe: its peak torque not clearly beyond what holds it (the disk: its
    bearing friction and the pin's static friction at the recipe's 50 N on the track; the
    vertical: its friction and the 50 N on the spindle), or its net peak torque on its
    inertia too weak to carry the axis past twice its standstill speed within the trip's
    time (a stall's 0.1 s, a standstill's 2 s)."""
    v, d, lim = rig.vertical, rig.disk, rig.interlocks
    within_s = lim.stall_s if name.endswith("stall") else lim.standstill_s
    if name.startswith("disk"):
        hold = d.coulomb_torque_nm + (rig.friction_pair.mu_static * 50.0 * d.track_radius_m
                                      / d.belt_ratio)
        reach = (d.peak_torque_nm - hold) / d.inertia_kgm2 / d.belt_ratio * within_s
        still = lim.disk_standstill_rpm * RPM_TO_RAD_S
    else:
        hold = v.coulomb_torque_nm + 50.0 / rig.spindle_ratio_rad_per_m
        reach = (v.peak_torque_nm - hold) / v.inertia_kgm2 * within_s
        still = lim.vertical_standstill_rpm * RPM_TO_RAD_S
    peak = d.peak_torque_nm if name.startswith("disk") else v.peak_torque_nm
    return peak <= 1.5 * hold or reach < 2.0 * still


def test_every_accepted_rig_runs_with_finite_readings_and_ends_safe():
    rng, heat_rng = random.Random(8), random.Random(80)
    accepted = tripped = 0
    names: dict[str, int] = {}
    for _ in range(120):
        overrides = random_overrides(rng, heat_rng)
        try:
            rig = load_rig(overrides)
            recipe = validate_recipe(RECIPE, rig)
        except (RigConfigError, RecipeError):
            continue
        accepted += 1
        engine = Engine(SimulatedRigIO(rig, 1), exact_model(rig))  # commissioned
        engine.start(recipe)
        for _ in range(3000):
            row = engine.step()
            # every column but friction_coefficient (nan without load, on purpose)
            # (and the vertical speed reference, none while a lift by force pulls by torque)
            assert all(math.isfinite(v) for i, v in enumerate(row)
                       if i != 5 and not (i == 11 and VERTICAL_ENCODER in engine.untrusted)
                       ), overrides
            if engine.state is EngineState.IDLE:
                break
        if engine.state is EngineState.IDLE:
            trip = engine.trip
            if trip is not None:  # a rig too weak or too small for the recipe trips
                tripped += 1
                assert engine.status is RunStatus.FAILED and engine.reason.startswith(trip.reason)
                names[trip.name] = names.get(trip.name, 0) + 1
                if trip.name in ("disk_stall", "disk_standstill", "vertical_stall",
                                 "vertical_standstill"):
                    assert could_not_move(rig, trip.name), (overrides, trip.reason)
            if VERTICAL not in engine.untrusted:  # else its drive is off, the specimen down
                unsafe = engine.unsafe_reason()
                # a disk drive switched off (a stall, a runaway) lets the disk coast on its
                # own friction: the reset waits for it to stop, as for a hardware stop
                if DISK in engine.untrusted and unsafe is not None:
                    assert unsafe.startswith("the disk still turns"), (overrides, unsafe)
                    assert engine.io.disabled_drives()[1], overrides
                else:
                    assert unsafe is None, (overrides, engine.reason)
    print(f"{accepted} of 120 random rigs accepted and run, {tripped} of them tripped", names)
    assert accepted > 40  # the fuzz is not vacuous
    # most of them run their recipe through; the others are too weak or too small for it,
    # and since the stall and relative following-error trips, a drive whose peak torque
    # cannot move its axis (a 0.01 N m disk motor, a spindle's friction beyond the peak)
    # trips instead of "completing" with an axis that never moved (24 of 58 trip); each
    # stall or standstill among them a rig that could not move its axis (`could_not_move`)
    assert tripped < accepted / 2


@pytest.mark.parametrize("overrides,loc,needle", [
    ({"vertical": {"viscous_nm_s_per_rad": 6.4}}, ["vertical", "viscous_nm_s_per_rad"],
     "it must stay below 0.8 N m s/rad"),
    ({"disk": {"viscous_nm_s_per_rad": 31.0, "inertia_kgm2": 0.05}},
     ["disk", "viscous_nm_s_per_rad"], "it must stay below 25 N m s/rad"),
    ({"vertical": {"lift_height_mm": 0.01}}, ["vertical", "lift_height_mm"], "at least 0.05"),
    ({"disk": {"profile_um": [{"harmonic": 1, "amplitude_um": 800}]}},
     ["vertical", "initial_gap_mm"], "does not clear the disk surface"),
    ({"disk": {"motor_encoder_counts_per_rev": 11.4}},
     ["disk", "motor_encoder_counts_per_rev"], "at least 10000"),
])
def test_rigs_the_simulation_cannot_run_are_refused_naming_the_field(overrides, loc, needle):
    with pytest.raises(RigConfigError) as info:
        load_rig(overrides)
    (error,) = info.value.errors
    assert error["loc"] == loc and needle in error["msg"], error


def test_each_section_is_its_facts_and_its_truth_once():
    """The rig file's sections hold exactly the fields of the facts and of the truth, each
    once, each defined where it belongs (the same range, default and description)."""
    pairs = {"sampling": (SamplingFacts, SamplingTruth),
             "vertical": (VerticalFacts, VerticalTruth),
             "suspension": (SuspensionFacts, SuspensionTruth), "disk": (DiskFacts, DiskTruth),
             "friction_pair": (FrictionPairFacts, FrictionPairTruth),
             "load_cell": (LoadCellFacts, LoadCellTruth)}
    for section, parts in pairs.items():
        fields = type(getattr(RigConfig(), section)).model_fields
        defined = {n: i for part in parts for n, i in part.model_fields.items()}
        assert sorted(fields) == sorted(defined), section
        for name, info in fields.items():
            assert (info.description, info.metadata, info.get_default(call_default_factory=True)
                    ) == (defined[name].description, defined[name].metadata,
                          defined[name].get_default(call_default_factory=True)), name
    assert list(RigConfig.model_fields) == [*RigFacts.model_fields, "thermal", "faults"]
    assert RigConfig.model_fields["interlocks"].annotation is InterlockConfig
    assert isinstance(RigConfig(), RigFacts)  # what the control system is handed


def test_a_section_whose_layout_misses_a_field_does_not_load():
    with pytest.raises(TypeError, match=r"the layout must name each field of SamplingFacts, "
                       r"SamplingTruth once \(missing: \['integration_substeps'\]"):
        rig_section("SamplingConfig", SamplingFacts, SamplingTruth, layout=("period_s",))
    with pytest.raises(TypeError, match="define a field twice"):
        rig_section("Twice", SamplingFacts, SamplingFacts)


def test_a_rig_file_travels_to_the_control_process_whole():
    rig = load_rig({"vertical": {"inertia_kgm2": 3e-4}, "suspension": {"fitted": True},
                    "faults": [{"type": "io_timeout", "at_s": 1.0}]})
    again = pickle.loads(pickle.dumps(rig))
    assert again == rig and again.vertical.model_fields_set == {"inertia_kgm2"}


def test_the_exact_model_is_the_facts_with_the_plants_true_parameters():
    rig = load_rig({"vertical": {"inertia_kgm2": 3e-4, "rated_speed_rpm": 5000},
                    "suspension": {"fitted": True}, "load_cell": {"normal_offset_n": 1.5}})
    model = exact_model(rig)
    assert model.source == "identified"
    assert (model.vertical.inertia_kgm2, model.vertical.rated_speed_rpm) == (3e-4, 5000)
    assert model.effective_stiffness_n_per_m == pytest.approx(1e7 * 1e5 / (1e7 + 1e5))
    assert model.load_cell.normal_offset_n == 1.5
    assert RigModel.build(rig).vertical.inertia_kgm2 == 2e-4  # nominal: not the plant's


# ------------------------------------------------------------------ reading a rig file


def test_load_rig_defaults_and_partial_override():
    assert load_rig(None) == RigConfig()
    rig = load_rig({"suspension": {"fitted": True}})
    assert rig.suspension.fitted is True
    assert rig.suspension.stiffness_n_per_m == RigConfig().suspension.stiffness_n_per_m
    assert rig.vertical == RigConfig().vertical


def test_rig_file_error_names_field():
    with pytest.raises(RigConfigError) as info:
        load_rig({"vertical": {"inertia_kgm2": -1}})
    (error,) = info.value.errors
    assert error["loc"] == ["vertical", "inertia_kgm2"]
    assert str(info.value) == "vertical.inertia_kgm2: must be at least 1e-07 kg m^2, got -1"


def test_rig_file_unknown_field_and_nested_list():
    text = json.dumps({"vertical": {"inertia": 1},
                       "disk": {"profile_um": [{"harmonic": 0, "amplitude_um": 1}]}})
    with pytest.raises(RigConfigError) as info:
        load_rig(text)
    locs = [e["loc"] for e in info.value.errors]
    assert locs == [["vertical", "inertia"], ["disk", "profile_um", 0, "harmonic"]]
    assert "allowed: inertia_kgm2" in info.value.errors[0]["msg"]


def test_rig_file_invalid_json():
    with pytest.raises(RigConfigError) as info:
        load_rig("{vertical: 1}")
    (error,) = info.value.errors
    assert error["loc"] == [] and error["msg"].startswith("invalid JSON rig file:")
