"""Commissioning on the simulated rig: the commissioning recipe
(`controller/commissioning_recipe.py`) and its steps, tare, drive identification and
loading curve (`controller/steps/contact.py`, `identify_drive.py`, `loading_curve.py` and
their `_run` modules), the model they give, and how well it tunes the controllers.

The rigs are the reference rig and rigs drawn with a seeded RNG around it; the identified
parameters are compared with the simulation's truth (`controller.sim.rig_file.
exact_parameters`), which the control system never sees. Each test prints the figures it judges."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.random_rigs import random_rigs
from tribo.controller.commissioning_recipe import commissioning_recipe
from tribo.controller.engine import Engine
from tribo.controller.identification import measured_from_steps
from tribo.controller.lifecycle import EngineState
from tribo.controller.model import MeasuredParameters, RigModel
from tribo.controller.recipe import RecipeError, estimate_duration_s, validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import exact_model, exact_parameters, load_rig
from tribo.controller.steps.identify_drive_run import IdentifyDrive
from tribo.controller.steps.loading_curve_run import LoadingCurve
from tribo.server.headless.run import run_to_completion

ROOT = Path(__file__).resolve().parents[2]
RNG_SEED = 20240611
RANDOM_RIGS = 6


RIGS = [{}] + random_rigs(RNG_SEED, RANDOM_RIGS)
RIG_IDS = ["reference"] + [f"random-{i}" for i in range(RANDOM_RIGS)]


def run(recipe: dict, rig_overrides: dict, model: RigModel | None = None, seed: int = 1
        ) -> tuple[Engine, dict]:
    """A run on the rig, tuned from `model` (None: the rig's nominal model)."""
    rig = load_rig(rig_overrides)
    model = model or RigModel.build(rig)
    engine = Engine(SimulatedRigIO(rig, seed), model)
    run_to_completion(engine, validate_recipe(recipe, rig, model=model))
    return engine, engine.summary()


_COMMISSIONED: dict[str, tuple[dict, MeasuredParameters]] = {}


def commission(overrides: dict) -> tuple[dict, MeasuredParameters]:
    """The commissioning run's summary and the model it gives (computed once per rig)."""
    key = json.dumps(overrides, sort_keys=True)
    if key not in _COMMISSIONED:
        rig = load_rig(overrides)
        seed = RIGS.index(overrides) + 1 if overrides in RIGS else 1  # its own noise
        _, summary = run(commissioning_recipe(), overrides, seed=seed)
        assert summary["status"] == "completed", summary["reason"]
        measured = measured_from_steps(summary["steps"],
                                       MeasuredParameters.nominal(rig.suspension.fitted))
        assert measured is not None
        _COMMISSIONED[key] = (summary, measured)
    return _COMMISSIONED[key]


def test_random_rigs_vary_what_they_should():
    rigs = [load_rig(o) for o in RIGS[1:]]
    assert {r.suspension.fitted for r in rigs} == {False, True}
    assert len({r.vertical.inertia_kgm2 for r in rigs}) == RANDOM_RIGS


@pytest.mark.parametrize("overrides", RIGS, ids=RIG_IDS)
def test_commissioning_identifies_the_rig(overrides):
    rig = load_rig(overrides)
    summary, measured = commission(overrides)
    truth = exact_parameters(rig)
    rel = {
        "J_v": measured.vertical.inertia_kgm2 / truth.vertical.inertia_kgm2 - 1,
        "J_r": measured.disk.inertia_kgm2 / truth.disk.inertia_kgm2 - 1,
        "M_Cv": measured.vertical.coulomb_torque_nm / truth.vertical.coulomb_torque_nm - 1,
        "M_Cr": measured.disk.coulomb_torque_nm / truth.disk.coulomb_torque_nm - 1,
        "c": measured.vertical.effective_stiffness_n_per_m
        / truth.vertical.effective_stiffness_n_per_m - 1,
    }
    lag_ms = {"T_mv": (measured.vertical.torque_lag_s - truth.vertical.torque_lag_s) * 1e3,
              "T_mr": (measured.disk.torque_lag_s - truth.disk.torque_lag_s) * 1e3}
    offsets = {"normal": measured.load_cell.normal_offset_n - truth.load_cell.normal_offset_n,
               "tangential": measured.load_cell.tangential_offset_n
               - truth.load_cell.tangential_offset_n}
    print(f"\n{summary['duration_s']:.1f} s rig time; relative errors "
          f"{ {k: f'{v * 100:+.3f} %' for k, v in rel.items()} }, lags "
          f"{ {k: f'{v:+.3f} ms' for k, v in lag_ms.items()} }, offsets "
          f"{ {k: f'{v:+.3f} N' for k, v in offsets.items()} }")
    assert measured.source == "identified"
    assert measured.suspension.fitted is rig.suspension.fitted
    for name in ("J_v", "J_r"):
        assert abs(rel[name]) < 0.03, name
    for name in ("M_Cv", "M_Cr"):
        assert abs(rel[name]) < 0.10, name
    assert abs(rel["c"]) < 0.05
    for name, err in lag_ms.items():
        assert abs(err) < 0.5, name
    for name, err in offsets.items():
        assert abs(err) < 0.2, name
    assert summary["duration_s"] < 30.0


def test_reference_commissioning_takes_at_most_15_s_and_ends_safe():
    rig = load_rig({})
    engine, summary = run(commissioning_recipe(), {})
    print(f"\ncommissioning: {summary['duration_s']:.3f} s of rig time, estimate "
          f"{estimate_duration_s(validate_recipe(commissioning_recipe(), rig), rig):.2f} s")
    assert summary["status"] == "completed"
    assert summary["duration_s"] <= 15.0
    assert engine.unsafe_reason() is None
    assert engine.vertical.mode != "torque" and engine.disk.torque_ref_nm is None
    # the carrier is back up, off the disk
    assert engine.io.truth().in_contact is False
    assert [s["type"] for s in summary["steps"]] == [
        "tare", "identify_drive", "identify_drive", "touchdown", "loading_curve", "lift_off",
        "safe_stop"]
    assert 5.0 < estimate_duration_s(validate_recipe(commissioning_recipe(), rig), rig) < 15.0


def test_example_file_is_the_commissioning_recipe():
    example = json.loads((ROOT / "examples" / "commissioning.json").read_text())
    assert example == commissioning_recipe()
    validate_recipe(example)


TUNING_SEEDS = range(1, 11)


def _tuned_figures(overrides: dict, model: RigModel) -> dict[str, float]:
    """The force step 100 -> 200 N and the disk step 0 -> 33 rpm of test_findings under
    `model`'s tuning, each figure the mean over TUNING_SEEDS noise seeds: on a stiff axis
    with much Coulomb friction the force creeps up to its target in stick-slip, and one
    run's 90 % crossing moves by 10-30 % with a gain changed by 0.1 % (or another seed),
    so a single run's rise time says nothing of the tuning."""
    force = {"name": "force-step", "steps": [
        {"type": "touchdown", "force_n": 100}, {"type": "hold", "duration_s": 0.5},
        {"type": "force", "force_n": 200, "duration_s": 1.0}]}
    disk = {"name": "disk", "steps": [{"type": "disk_speed", "rpm": 33, "duration_s": 2.0}]}
    runs: dict[str, list[float]] = {}
    for seed in TUNING_SEEDS:
        _, a = run(force, overrides, model, seed)
        _, b = run(disk, overrides, model, seed)
        assert a["status"] == b["status"] == "completed"
        fa = next(s["figures"] for s in a["steps"] if s["type"] == "force")
        fb = next(s["figures"] for s in b["steps"] if s["type"] == "disk_speed")
        for name, value in (("force_rise_s", fa["rise_time_90_s"]),
                            ("force_overshoot_n", fa["overshoot_n"]),
                            ("disk_rise_s", fb["rise_time_90_s"]),
                            ("disk_overshoot_rpm", fb["overshoot_rpm"])):
            runs.setdefault(name, []).append(value)
    return {name: float(np.mean(values)) for name, values in runs.items()}


@pytest.mark.parametrize("overrides", RIGS, ids=RIG_IDS)
def test_identified_model_tunes_like_the_truth(overrides):
    """The force-step and disk-step figures (as test_findings computes them) tuned from
    the identified model, against tuned from the plant's truth: within 5 % (a force
    overshoot below 1 N, the load cell's noise on the peak, within 0.1 N besides)."""
    rig = load_rig(overrides)
    _, measured = commission(overrides)
    identified = _tuned_figures(overrides, RigModel.build(rig, measured))
    truth = _tuned_figures(overrides, exact_model(rig))
    print(f"\nidentified { {k: round(v, 4) for k, v in identified.items()} }"
          f"\ntruth      { {k: round(v, 4) for k, v in truth.items()} }")
    for name, value in truth.items():
        tolerance = 0.05 * abs(value) + (0.1 if name == "force_overshoot_n" else 0.0)
        assert abs(identified[name] - value) <= tolerance, name


def test_nominal_model_on_a_random_rig_tunes_otherwise():
    """Without commissioning, the same figures drift: the identification is what fixes
    them (the check above is not trivially true)."""
    overrides = RIGS[1]
    rig = load_rig(overrides)
    nominal = RigModel.build(rig)
    _, measured = commission(overrides)
    assert RigModel.build(rig, measured).vertical.inertia_kgm2 != pytest.approx(
        nominal.vertical.inertia_kgm2, rel=0.05) or RigModel.build(
        rig, measured).disk.inertia_kgm2 != pytest.approx(nominal.disk.inertia_kgm2, rel=0.05)


# --------------------------------------------------------------------------- plots


def _finite_lists(plot: dict) -> bool:
    return all(isinstance(v, list) and all(isinstance(x, float) and math.isfinite(x)
                                           for x in v) for v in plot.values())


def test_steps_record_plot_data_json_ready():
    summary, _ = commission({})
    drive = [s for s in summary["steps"] if s["type"] == "identify_drive"]
    loading = next(s for s in summary["steps"] if s["type"] == "loading_curve")
    for step in drive:
        plot = step["plot"]
        for key in ("start_time_s", "start_speed_rad_s", "start_fit_time_s",
                    "start_fit_speed_rad_s", "stop_time_s", "stop_speed_rad_s",
                    "stop_fit_speed_rad_s", "friction_speed_rad_s", "friction_torque_nm",
                    "friction_fit_speed_rad_s", "friction_fit_torque_nm", "delay_time_s",
                    "delay_speed_rad_s", "delay_fit_time_s", "delay_fit_speed_rad_s"):
            assert key in plot, key
        assert len(plot["start_time_s"]) == len(plot["start_speed_rad_s"]) <= 200
        assert plot["friction_fit_speed_rad_s"][0] == 0.0  # extrapolated to zero speed
        assert plot["friction_fit_torque_nm"][0] == pytest.approx(
            step["figures"]["coulomb_torque_nm"])
        assert plot["delay_fit_speed_rad_s"][0] == pytest.approx(0.0, abs=1e-9)
        assert _finite_lists(plot)
    assert len(loading["plot"]["loading_travel_mm"]) == len(loading["plot"]["loading_force_n"])
    assert _finite_lists(loading["plot"])
    json.dumps(summary, allow_nan=False)  # the whole summary is strict JSON
    # other steps carry no plot
    assert "plot" not in next(s for s in summary["steps"] if s["type"] == "touchdown")


def test_drive_figures_on_the_reference_rig():
    summary, _ = commission({})
    disk, vertical = (s["figures"] for s in summary["steps"] if s["type"] == "identify_drive")
    print(f"\ndisk {disk}\nvertical {vertical}")
    # the paper's Fig. 10: an initial delay of about 3 ms, T_m about 2 ms
    for fig in (disk, vertical):
        assert fig["identified"] is True
        assert 0.0025 < fig["initial_delay_s"] < 0.004
        assert fig["torque_lag_s"] == pytest.approx(0.002, abs=1e-4)
        assert fig["start_fit_rms_rad_s"] < 0.01 and fig["stop_fit_rms_rad_s"] < 0.01
    assert disk["viscous_nm_s_per_rad"] == pytest.approx(2e-4, rel=0.1)
    # the vertical experiment rose away from the disk and came back
    assert 0.5 < vertical["carrier_rise_mm"] < 20.0
    assert vertical["direction"] == -1


# --------------------------------------------------------------------------- tare


def test_tare_removes_the_offsets_for_the_rest_of_the_run():
    overrides = {"load_cell": {"normal_offset_n": 3.0, "tangential_offset_n": -2.0}}
    recipe = {"name": "tare", "steps": [{"type": "tare", "duration_s": 0.5},
                                        {"type": "hold", "duration_s": 1.0}]}
    engine, summary = run(recipe, overrides)
    rig = load_rig(overrides)
    engine2 = Engine(SimulatedRigIO(rig, 1), RigModel.build(rig))
    rows: list[tuple] = []
    run_to_completion(engine2, validate_recipe(recipe, rig), rows.append)
    tare = summary["steps"][0]["figures"]
    print(f"\ntare {tare}")
    assert tare["normal_offset_n"] == pytest.approx(3.0, abs=0.1)
    assert tare["tangential_offset_n"] == pytest.approx(-2.0, abs=0.1)
    hold = [r for r in rows if r[1] == 1]
    before = [r for r in rows if r[1] == 0]
    assert np.mean([r[2] for r in before]) == pytest.approx(3.0, abs=0.1)  # not yet removed
    assert np.mean([r[2] for r in hold]) == pytest.approx(0.0, abs=0.1)
    assert np.mean([r[4] for r in hold]) == pytest.approx(0.0, abs=0.1)
    # the next run starts from the model's offsets again
    engine.start(validate_recipe({"name": "again", "steps": [{"type": "hold",
                                                             "duration_s": 0.1}]}, rig))
    assert engine.ctx.load_cell_offsets_n == (0.0, 0.0)
    assert engine.step()[2] == pytest.approx(3.0, abs=1.5)


def test_tare_reports_the_raw_zero_with_a_model_offset():
    overrides = {"load_cell": {"normal_offset_n": 1.0, "tangential_offset_n": 0.5}}
    rig = load_rig(overrides)
    measured = MeasuredParameters.nominal(False).model_copy(update={
        "load_cell": MeasuredParameters.nominal(False).load_cell.model_copy(
            update={"normal_offset_n": 0.8})})
    _, summary = run({"name": "t", "steps": [{"type": "tare"}]}, overrides,
                     RigModel.build(rig, measured))
    fig = summary["steps"][0]["figures"]
    assert fig["normal_offset_n"] == pytest.approx(1.0, abs=0.1)
    assert fig["normal_offset_change_n"] == pytest.approx(0.2, abs=0.1)


# --------------------------------------------------------------------------- safety


def _abort_in(kind: type, phase: str | None, overrides: dict, periods_in: int = 3,
              axis: str | None = None) -> Engine:
    """Run the commissioning, abort (as the emergency stop does) `periods_in` periods into
    the first step of `kind` (on `axis`) in `phase`, run the safe stop to its end."""
    rig = load_rig(overrides)
    engine = Engine(SimulatedRigIO(rig, 1), RigModel.build(rig))
    engine.start(validate_recipe(commissioning_recipe(), rig))
    seen = 0
    while engine.state is EngineState.RUNNING:
        step = engine.current_step
        if (isinstance(step, kind) and (phase is None or step.phase == phase)
                and (axis is None or step.spec.axis == axis)):
            seen += 1
            if seen > periods_in:
                engine.abort("emergency stop")
                break
        engine.step()
    assert engine.state is EngineState.STOPPING, "the phase was never reached"
    while engine.state is not EngineState.IDLE:
        engine.step()
    return engine


@pytest.mark.parametrize("axis, phase", [
    (axis, phase) for axis in ("disk", "vertical")
    for phase in ("stopping", "rest", "start", "coast", "braking")] + [("vertical", "return")])
def test_drive_experiment_aborts_safely_in_every_phase(axis, phase):
    engine = _abort_in(IdentifyDrive, phase, {}, periods_in=1 if phase == "start" else 3,
                       axis=axis)
    summary = engine.summary()
    assert summary["status"] == "aborted"
    assert engine.vertical.mode != "torque" and engine.disk.torque_ref_nm is None
    assert engine.unsafe_reason() is None
    assert engine.io.truth().in_contact is False
    ended = [s for s in summary["steps"] if s["type"] == "identify_drive"]
    assert ended[-1]["figures"]["axis"] == axis
    assert ended[-1]["figures"]["identified"] is False
    assert "plot" not in ended[-1]
    assert measured_from_steps(ended[-1:], MeasuredParameters.nominal(False)) is None


def test_aborts_during_torque_steps_leave_no_loop_in_torque_mode():
    for overrides in ({}, RIGS[2]):
        for axis in ("disk", "vertical"):
            for periods in (1, 7, 40):
                engine = _abort_in(IdentifyDrive, "start", overrides, periods, axis)
                assert engine.vertical.mode != "torque" and engine.disk.torque_ref_nm is None
                assert engine.unsafe_reason() is None
                assert engine.summary()["status"] == "aborted"


def test_loading_curve_abort_lifts_off():
    engine = _abort_in(LoadingCurve, "loading", {}, periods_in=50)
    summary = engine.summary()
    fig = next(s for s in summary["steps"] if s["type"] == "loading_curve")["figures"]
    assert fig["identified"] is False
    assert engine.unsafe_reason() is None
    assert engine.io.truth().in_contact is False


def test_vertical_experiment_stops_before_leaving_its_travel():
    """The model (nominal) says the experiment fits travel_mm; the true drive coasts four
    times farther (twice the inertia, half the friction): the step stops it in time."""
    overrides = {"vertical": {"inertia_kgm2": 4e-4, "coulomb_torque_nm": 0.025}}
    recipe = {"name": "tight", "steps": [
        {"type": "identify_drive", "axis": "vertical", "travel_mm": 6.0}]}
    engine, summary = run(recipe, overrides)
    rig = load_rig(overrides)
    rise_mm = -engine.io.truth().carrier_travel_m * 1e3
    fig = summary["steps"][0]["figures"]
    print(f"\n{summary['reason']}; peak rise {fig['carrier_rise_mm']:.2f} mm")
    assert summary["status"] == "failed"
    assert "travel_mm = 6 mm" in summary["reason"]
    assert fig["carrier_rise_mm"] < 6.0 and rise_mm < 6.0
    assert engine.vertical.mode != "torque"
    assert engine.unsafe_reason() is None
    assert rig.vertical.initial_gap_mm > 0  # still above its start, off the disk
    assert engine.io.truth().in_contact is False


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("steps, loc, needle", [
    ([{"type": "identify_drive", "axis": "disk", "torque_nm": 31}], ["steps", 0, "torque_nm"],
     "exceeds the disk motor's peak torque 30 N m"),
    ([{"type": "identify_drive", "axis": "vertical", "torque_nm": 0.06}],
     ["steps", 0, "torque_nm"], "less than twice the rig model's vertical Coulomb torque"),
    ([{"type": "identify_drive", "axis": "vertical", "direction": 1}],
     ["steps", 0, "direction"], "must move away from the disk"),
    ([{"type": "identify_drive", "axis": "vertical", "travel_mm": 2}],
     ["steps", 0, "travel_mm"], "more than travel_mm = 2 mm"),
    ([{"type": "identify_drive", "axis": "disk", "speed_low_rad_s": 10,
       "speed_high_rad_s": 12}], ["steps", 0, "speed_high_rad_s"], "more than 1.5 times"),
    ([{"type": "identify_drive", "axis": "disk", "speed_high_rad_s": 700}],
     ["steps", 0, "speed_high_rad_s"], "exceeds the disk motor's rated speed"),
    ([{"type": "identify_drive", "axis": "spindle"}], ["steps", 0, "axis"], "'disk' or"),
    ([{"type": "touchdown", "force_n": 50}, {"type": "tare"}], ["steps", 1],
     "a tare step needs the specimen lifted"),
    ([{"type": "touchdown", "force_n": 50}, {"type": "identify_drive", "axis": "disk"}],
     ["steps", 1], "needs the specimen lifted"),
    ([{"type": "loading_curve"}], ["steps", 0], "needs the specimen in contact"),
    ([{"type": "touchdown", "force_n": 150}, {"type": "loading_curve", "max_force_n": 200}],
     ["steps", 1, "max_force_n"], "raise max_force_n to at least 300 N"),
    ([{"type": "touchdown", "force_n": 50}, {"type": "loading_curve", "max_force_n": 2500}],
     ["steps", 1, "max_force_n"], "exceeds the normal force interlock's limit"),
    ([{"type": "tare", "duration_s": 0}], ["steps", 0, "duration_s"], "more than 0 s"),
    # a speed that would divide by nearly zero is the field's limit, in its own unit
    ([{"type": "touchdown", "force_n": 50},
      {"type": "loading_curve", "max_force_n": 200, "speed_mm_s": 5e-324}],
     ["steps", 1, "speed_mm_s"], "must be at least 0.0001 mm/s, got 4.94066e-324"),
    # a tag of the wrong type is the field's error, never a crash of the defaults' filling
    ([{"type": "identify_drive", "axis": {}}], ["steps", 0, "axis"], "'disk' or"),
    ([{"type": "identify_drive", "axis": ["disk"]}], ["steps", 0, "axis"], "'disk' or"),
])
def test_refusals_name_the_field_and_limit(steps, loc, needle):
    with pytest.raises(RecipeError) as exc:
        validate_recipe({"name": "x", "steps": steps})
    errors = exc.value.errors
    print(f"\n{errors}")
    assert any(e["loc"] == loc and needle in e["msg"] for e in errors), errors


def test_axis_defaults_are_filled_in():
    recipe = validate_recipe(commissioning_recipe())
    disk, vertical = recipe.steps[1], recipe.steps[2]
    assert (disk.torque_nm, disk.speed_low_rad_s, disk.speed_high_rad_s, disk.direction) == (
        2.0, 5.0, 30.0, 1)
    assert (vertical.torque_nm, vertical.direction) == (0.2, -1)
    assert validate_recipe(recipe.model_dump()) == recipe


def test_validation_uses_the_model_it_is_given():
    """The travel check reckons with the model that will run the step: an identified
    model with twice the inertia and half the friction needs four times the coast."""
    rig = load_rig({})
    step = {"type": "identify_drive", "axis": "vertical", "travel_mm": 8.0}
    validate_recipe({"name": "x", "steps": [step]}, rig)
    base = MeasuredParameters.nominal(False)
    slow = base.model_copy(update={"vertical": base.vertical.model_copy(update={
        "inertia_kgm2": 4e-4, "coulomb_torque_nm": 0.025})})
    with pytest.raises(RecipeError, match="travel_mm = 8 mm"):
        validate_recipe({"name": "x", "steps": [step]}, rig, model=RigModel.build(rig, slow))


# --------------------------------------------------------------------------- review fixes


@pytest.mark.parametrize("overrides, changed", [
    ({"vertical": {"rated_speed_rpm": 900}}, {"steps.2.speed_high_rad_s"}),
    ({"disk": {"rated_speed_rpm": 200}}, {"steps.1.speed_high_rad_s"}),
    ({"vertical": {"peak_torque_nm": 0.15}}, {"steps.2.torque_nm"}),
    ({"load_cell": {"normal_range_n": 100}}, {"steps.3.force_n", "steps.4.max_force_n"}),
])
def test_the_commissioning_recipe_fits_a_rig_its_defaults_do_not(overrides, changed):
    """A rig whose motor is too slow, too weak or whose load cell too small for the
    reference values: the plain recipe is refused at the field, the rig's own recipe is
    taken, the same recipe elsewhere, and it commissions the rig."""
    rig = load_rig(overrides)
    model = RigModel.build(rig)
    with pytest.raises(RecipeError) as exc:
        validate_recipe(commissioning_recipe(), rig)
    refused = {".".join(map(str, e["loc"])) for e in exc.value.errors}
    assert refused & changed, exc.value.errors
    fitted = commissioning_recipe(model)
    differs = {f"steps.{i}.{k}" for i, (a, b) in enumerate(zip(
        commissioning_recipe()["steps"], fitted["steps"], strict=True))
        for k in b if a.get(k) != b[k]}
    assert changed <= differs, differs
    _, summary = run(fitted, overrides)
    assert summary["status"] == "completed", summary["reason"]
    measured = measured_from_steps(summary["steps"], MeasuredParameters.nominal(False))
    truth = exact_parameters(rig)
    assert measured.vertical.inertia_kgm2 == pytest.approx(truth.vertical.inertia_kgm2, rel=0.05)
    assert measured.disk.inertia_kgm2 == pytest.approx(truth.disk.inertia_kgm2, rel=0.05)


def test_the_reference_rig_gets_the_plain_commissioning_recipe():
    assert commissioning_recipe(RigModel.build(load_rig({}))) == commissioning_recipe()


def test_a_recommissioning_steps_above_the_identified_coulomb_torque():
    """An identified vertical Coulomb torque of 0.12 N m: the plain 0.2 N m step is less
    than twice it, refused; the model's own recipe steps by 2.5 of it, 0.3 N m."""
    rig = load_rig({})
    base = MeasuredParameters.nominal(False)
    sticky = RigModel.build(rig, base.model_copy(update={"vertical": base.vertical.model_copy(
        update={"coulomb_torque_nm": 0.12})}))
    with pytest.raises(RecipeError, match="twice the rig model's vertical Coulomb"):
        validate_recipe(commissioning_recipe(), rig, model=sticky)
    recipe = validate_recipe(commissioning_recipe(sticky), rig, model=sticky)
    assert recipe.steps[2].torque_nm == pytest.approx(0.3)


@pytest.mark.parametrize("steps, loc, needle", [
    # ten cycles of the slow weak-torque experiment: some 54 s by the model, 53.6 > 30
    ([{"type": "identify_drive", "axis": "disk", "torque_nm": 0.2, "repeats": 10,
       "timeout_s": 30}], ["steps", 0, "timeout_s"], "more than timeout_s = 30 s"),
    ([{"type": "identify_drive", "axis": "disk", "speed_high_rad_s": 200, "repeats": 10}],
     ["steps", 0, "timeout_s"], "more than timeout_s = 60 s"),
    # 10 mm/s on the 1e7 N/m axis crosses the 90 N band in under one sample
    ([{"type": "touchdown", "force_n": 50}, {"type": "loading_curve", "speed_mm_s": 10}],
     ["steps", 1, "speed_mm_s"], "fewer than 20 samples"),
    ([{"type": "touchdown", "force_n": 50}, {"type": "loading_curve", "speed_mm_s": 1e-4}],
     ["steps", 1, "timeout_s"], "the loading curve takes about 400 s"),
    # held below 1.2 x the 15 N contact threshold: the release would read as contact lost
    ([{"type": "touchdown", "force_n": 12}, {"type": "loading_curve", "max_force_n": 100}],
     ["steps", 0, "force_n"], "less than 1.2 x the contact threshold 15 N: it would read as "
     "contact lost; at least 18 N"),
])
def test_bodies_certain_to_fail_are_refused_at_the_field(steps, loc, needle):
    with pytest.raises(RecipeError) as exc:
        validate_recipe({"name": "x", "steps": steps})
    errors = exc.value.errors
    print(f"\n{errors}")
    assert any(e["loc"] == loc and needle in e["msg"] for e in errors), errors


def test_a_range_the_models_friction_never_lets_the_drive_reach_is_refused():
    """A model with 0.1 N m s/rad of disk viscous friction: the 2 N m step levels off at
    19 rad/s, below the default range's 31.5; refused naming the limit (2 - 0.1) / 0.1 /
    1.05 = 18.1 rad/s. The model's own commissioning recipe halves the margin: 9.05 rad/s."""
    rig = load_rig({})
    base = MeasuredParameters.nominal(False)
    viscous = RigModel.build(rig, base.model_copy(update={"disk": base.disk.model_copy(
        update={"viscous_nm_s_per_rad": 0.1})}))
    step = {"type": "identify_drive", "axis": "disk"}
    with pytest.raises(RecipeError) as exc:
        validate_recipe({"name": "x", "steps": [step]}, rig, model=viscous)
    (error,) = exc.value.errors
    assert error["loc"] == ["steps", 0, "speed_high_rad_s"]
    assert "would never reach 30 rad/s; lower speed_high_rad_s below 18.1 rad/s" in error["msg"]
    fitted = validate_recipe(commissioning_recipe(viscous), rig, model=viscous)
    assert fitted.steps[1].speed_high_rad_s == pytest.approx(0.5 * 1.9 / 0.1 / 1.05)
    assert fitted.steps[1].speed_low_rad_s == pytest.approx(
        fitted.steps[1].speed_high_rad_s / 6)


@pytest.mark.parametrize("overrides, axis, needle, within_s", [
    # the truth's 0.1 N m s/rad levels the 2 N m step off at (2 - 0.1) / 0.1 = 19 rad/s
    ({"disk": {"viscous_nm_s_per_rad": 0.1}}, "disk", "disk drive levelled off at 18.9", 1.0),
    # a frictionless disk never coasts down: failed within the model's coast (some 2.1 s)
    ({"disk": {"coulomb_torque_nm": 0.0, "viscous_nm_s_per_rad": 0.0}}, "disk",
     "disk drive coasts on at 32.", 3.0),
    ({"vertical": {"viscous_nm_s_per_rad": 0.0015}}, "vertical",
     "vertical drive levelled off at 99.", 1.5),
])
def test_a_drive_that_cannot_cover_its_range_fails_early_and_safe(overrides, axis, needle,
                                                                   within_s):
    """The nominal model says the range is reachable; the plant's friction says otherwise.
    The step fails as soon as the speed stops moving towards the phase's end (not after
    timeout_s = 60 s of torque mode), saying which limit to change, and the rig ends safe."""
    engine, summary = run({"name": "x", "steps": [{"type": "identify_drive", "axis": axis}]},
                          overrides)
    print(f"\n{summary['reason']} after {summary['duration_s']:.3f} s")
    assert summary["status"] == "failed"
    assert needle in summary["reason"], summary["reason"]
    fig = summary["steps"][0]["figures"]
    assert fig["identified"] is False and fig["phase"] in ("start", "coast")
    ended = next(e["t_s"] for e in summary["events"] if e["kind"] == "run_failed")
    assert ended < within_s
    assert engine.vertical.mode != "torque" and engine.disk.torque_ref_nm is None
    assert engine.unsafe_reason() is None
    assert engine.io.truth().in_contact is False
