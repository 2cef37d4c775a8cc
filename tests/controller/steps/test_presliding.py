"""The presliding step (controller.steps.presliding, presliding_run): the disk held in the
contact's stick by a torque cascade and moved micrometres at the track; the stiffness, the
loop's energy and the breakaway against the simulated pair's truth on the reference and on
seeded random dynamic pairs, at low and high normal force; what it says of a pair it cannot
measure; the refusals at their fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.dynamic_pairs import RANDOM_SEEDS, REFERENCE, DynamicPair, random_pair
from tests.refusals import assert_refused_at
from tests.simrun import run_recipe
from tribo.controller.recipe import RecipeError, validate_recipe
from tribo.controller.trace import TRACE_COLUMNS

RADIUS_M = 0.1
COL = {name: i for i, name in enumerate(TRACE_COLUMNS)}


def presliding(force_n: float, amplitude_um: float = 1.0, frequency_hz: float = 1.0,
               cycles: float = 5, breakaway: float | None = 0.5) -> dict:
    step = {"type": "presliding", "amplitude_um": amplitude_um, "frequency_hz": frequency_hz,
            "cycles": cycles}
    if breakaway is not None:
        step["breakaway_mu_per_s"] = breakaway
    return {"name": "presliding", "steps": [
        {"type": "touchdown", "force_n": force_n}, {"type": "hold", "duration_s": 0.5}, step,
        {"type": "hold", "duration_s": 0.2}]}


def step_rows(out, step_type: str = "presliding") -> np.ndarray:
    step = next(s for s in out.summary["steps"] if s["type"] == step_type)
    return np.array([r for r in out.rows if r[COL["step"]] == step["index"]])


PAIRS = [REFERENCE, *(random_pair(seed) for seed in RANDOM_SEEDS)]


@pytest.mark.parametrize("pair", PAIRS, ids=["reference", *map(str, RANDOM_SEEDS)])
def test_stiffness_and_breakaway_are_the_pairs(pair: DynamicPair):
    """1 um at 1 Hz under 200 N, then a ramp at 0.5 F_n per s: the amplitude followed within
    5 %; the stiffness within 10 % of the pair's sigma0 F_n (F_n / 100 N)^(n - 1) and
    within its reported 95 % interval widened by 5 % (the loop's curvature); the breakaway
    mu within 5 % of mu_s under the same law, after a displacement longer than the
    presliding's amplitude."""
    out = run_recipe(presliding(200.0), pair.rig())
    fig = out.figures("presliding")
    assert fig["presliding_error"] is None and fig["presliding_note"] is None
    assert fig["displacement_followed"] is True
    assert fig["displacement_amplitude_um"] == pytest.approx(1.0, rel=0.05)
    assert fig["cycles_analysed"] >= 3
    load = fig["normal_force_n"]
    assert load == pytest.approx(200.0, rel=0.02)
    truth = pair.sigma0_per_m * load * pair.load_factor(load)
    assert fig["stiffness_n_per_m"] == pytest.approx(truth, rel=0.10)
    assert abs(fig["stiffness_n_per_m"] - truth) <= fig["stiffness_ci95_n_per_m"] + 0.05 * truth
    assert fig["sigma0_per_m"] == pytest.approx(fig["stiffness_n_per_m"] / load, rel=1e-12)
    assert fig["dynamic_stiffness_n_per_m"] == pytest.approx(truth, rel=0.15)
    assert fig["loop_energy_j"] > 0
    assert fig["broke_away"] is True
    mu_s = pair.mu_static * pair.load_factor(load)
    assert fig["breakaway_mu"] == pytest.approx(mu_s, rel=0.05)
    assert fig["breakaway_displacement_um"] > 1.0


def test_figures_agree_with_the_trace():
    """The loop's energy is the trace's work of F_T over the track's displacement in the
    cycles analysed within 2 %, its amplitude the trace's fundamental within 2 %, the
    breakaway force the largest F_T the trace holds after the cycles; the disk is left at
    rest and held there."""
    out = run_recipe(presliding(200.0, amplitude_um=2.0, cycles=4), REFERENCE.rig())
    fig = out.figures("presliding")
    rows = step_rows(out)
    # the cycles begin once the disk is still and the force unloaded
    assert 0.44 <= fig["cycles_start_s"] < 0.6
    t = rows[:, COL["t_s"]] - rows[0, COL["t_s"]] - fig["cycles_start_s"]
    x = np.unwrap(np.radians(rows[:, COL["disk_angle_deg"]])) * RADIUS_M
    ft = rows[:, COL["tangential_force_n"]]
    work, amplitude = [], []
    for k in range(4 - fig["cycles_analysed"], 4):
        c = (t >= k - 1e-9) & (t < k + 1 - 1e-9)
        work.append(np.sum(ft[c][1:] * np.diff(x[c])))
        phase = 2 * math.pi * t[c]
        amplitude.append(2 * abs(np.mean(x[c] * np.exp(1j * phase))))
    assert fig["loop_energy_j"] == pytest.approx(np.mean(work), rel=0.02)
    # the fundamental's loss: pi k'' A^2 of the loop's energy, most of it at 1 Hz
    fundamental = math.pi * fig["loss_stiffness_n_per_m"] * (fig["displacement_amplitude_um"]
                                                           * 1e-6) ** 2
    assert 0.5 * fig["loop_energy_j"] < fundamental <= 1.05 * fig["loop_energy_j"]
    assert fig["displacement_amplitude_um"] == pytest.approx(np.mean(amplitude) * 1e6, rel=0.02)
    after = t >= 4.0 - 1e-9
    assert fig["breakaway_force_n"] == pytest.approx(ft[after].max(), rel=1e-3)
    hold = step_rows(out, "hold")[-50:]  # the second hold, after the step
    assert np.all(np.abs(hold[:, COL["sliding_speed_m_s"]]) < 1e-3)


@pytest.mark.parametrize("force_n,amplitude_um", [(20.0, 1.0), (600.0, 0.5)])
def test_low_and_high_normal_force(force_n, amplitude_um):
    """Under 20 N (the contact ten times softer, the drive's own friction 15 % of the
    loop's force) and 600 N: the stiffness within 10 % of sigma0 F_n."""
    out = run_recipe(presliding(force_n, amplitude_um=amplitude_um, breakaway=None),
                     REFERENCE.rig())
    fig = out.figures("presliding")
    assert fig["presliding_error"] is None
    assert fig["displacement_amplitude_um"] == pytest.approx(amplitude_um, rel=0.05)
    assert fig["stiffness_n_per_m"] == pytest.approx(5e4 * fig["normal_force_n"], rel=0.10)
    assert fig["broke_away"] is None and fig["breakaway_mu"] is None


def test_the_loss_grows_with_frequency_as_sigma1():
    """The loss stiffness at 1 and 10 Hz on the reference pair (sigma1 100 s/m) and on one
    of 300 s/m: its slope against 2 pi f F_n is sigma1 within 15 %."""
    for sigma1 in (100.0, 300.0):
        rig = {"friction_pair": {"dynamics": {"model": "lugre", "sigma1_s_per_m": sigma1}}}
        loss = {}
        for f in (1.0, 10.0):
            fig = run_recipe(presliding(200.0, frequency_hz=f, cycles=6 * f, breakaway=None),
                             rig).figures("presliding")
            loss[f] = fig["loss_stiffness_n_per_m"] / fig["normal_force_n"]
        slope = (loss[10.0] - loss[1.0]) / (2 * math.pi * 9.0)
        assert slope == pytest.approx(sigma1, rel=0.15), (sigma1, loss)


def test_a_cycle_the_step_cuts_short_is_not_analysed():
    """3, 3.25 and 3.5 cycles: the same cycles analysed, the same loop energy and amplitude
    (a part of a cycle would skew both)."""
    figs = [run_recipe(presliding(200.0, cycles=c, breakaway=None), REFERENCE.rig())
            .figures("presliding") for c in (3, 3.25, 3.5)]
    assert [f["cycles_analysed"] for f in figs] == [figs[0]["cycles_analysed"]] * 3
    for fig in figs[1:]:
        assert fig["loop_energy_j"] == pytest.approx(figs[0]["loop_energy_j"], rel=0.05)
        assert fig["displacement_amplitude_um"] == pytest.approx(
            figs[0]["displacement_amplitude_um"], rel=0.01)


@pytest.mark.parametrize("frequency_hz", [0.1, 5.0])
def test_slow_and_fast_cycles(frequency_hz):
    """0.1 and 5 Hz: the stiffness as at 1 Hz within 10 %."""
    out = run_recipe(presliding(200.0, frequency_hz=frequency_hz, cycles=4, breakaway=None),
                     REFERENCE.rig())
    fig = out.figures("presliding")
    assert fig["presliding_error"] is None
    assert fig["displacement_amplitude_um"] == pytest.approx(1.0, rel=0.05)
    assert fig["stiffness_n_per_m"] == pytest.approx(5e4 * fig["normal_force_n"], rel=0.10)


def test_a_static_pair_is_rigid_to_the_encoder():
    """The static pair has no presliding: the track does not move, and the figures say so
    instead of a stiffness."""
    fig = run_recipe(presliding(200.0, breakaway=None)).figures("presliding")
    assert fig["stiffness_n_per_m"] is None
    assert "did not move" in fig["presliding_error"]


def test_an_amplitude_beyond_the_presliding_slides_and_is_said_so():
    """40 um on the reference pair (its presliding is mu_s / sigma0 = 9 um): the track slides
    in the first cycle, the step stops there with the disk left at rest, no figures."""
    out = run_recipe(presliding(200.0, amplitude_um=40.0, breakaway=None), REFERENCE.rig())
    fig = out.figures("presliding")
    assert fig["stiffness_n_per_m"] is None
    assert "the track slid" in fig["presliding_error"]
    rows = step_rows(out)
    assert rows[-1, COL["t_s"]] - rows[0, COL["t_s"]] < 1.5
    hold = step_rows(out, "hold")[-50:]
    assert np.all(np.abs(hold[:, COL["sliding_speed_m_s"]]) < 1e-3)


@pytest.mark.parametrize("change,field,words", [
    ({"amplitude_um": 60.0}, "amplitude_um", "must be at most 50 um, got 60"),
    ({"amplitude_um": 0.0}, "amplitude_um", "must be more than 0 um"),
    ({"cycles": 1.0}, "cycles", "at least 2"),
    ({"frequency_hz": 20.0}, "frequency_hz", "10"),
    ({"breakaway_mu_per_s": 0.001}, "breakaway_mu_per_s", "0.01"),
    ({"amplitude_um": 0.3}, "amplitude_um",
     "0.3 um is under 3 counts of the disk encoder at the track (0.125664 um a count)"),
])
def test_refusals_name_the_field_and_the_limit(change, field, words):
    recipe = presliding(200.0)
    recipe["steps"][2].update(change)
    assert_refused_at(recipe, ("steps", 2, field), words)


def test_a_breakaway_the_drive_cannot_pull_is_refused():
    """1000 N: a ramp to mu 1 needs more than half the disk motor's peak torque."""
    assert_refused_at(presliding(1000.0), ("steps", 2, "breakaway_mu_per_s"),
                      "a breakaway the disk drive cannot pull")
    validate_recipe(presliding(1000.0, breakaway=None))  # without the ramp it may run


def test_presliding_needs_contact():
    recipe = {"name": "p", "steps": [
        {"type": "presliding", "amplitude_um": 1, "frequency_hz": 1, "cycles": 2}]}
    with pytest.raises(RecipeError) as info:
        validate_recipe(recipe)
    assert ("steps", 0) in {tuple(e["loc"])[:2] for e in info.value.errors}


@pytest.mark.parametrize("phase_s", [0.2, 1.5, 6.2])
def test_an_abort_in_any_phase_hands_the_disk_back_and_stops(phase_s):
    """Aborted while the disk comes to rest (0.2 s), in the cycles (1.5 s) and in the
    breakaway ramp (6.2 s): the safe stop lifts the specimen and stops the disk, whose
    speed loop is back in charge (its reference a number again, not torque mode's NaN)."""
    from tribo.controller.engine import Engine
    from tribo.controller.sim import SimulatedRigIO
    from tribo.controller.sim.rig_file import exact_model, load_rig
    from tribo.server.headless.run import run_to_completion

    rig = load_rig(REFERENCE.rig())
    model = exact_model(rig)
    engine = Engine(SimulatedRigIO(rig, 0), model)
    start: list[float] = []
    rows: list[tuple] = []

    def on_row(row: tuple) -> None:
        rows.append(row)
        if row[COL["step"]] == 2:
            start.append(row[COL["t_s"]])
            if row[COL["t_s"]] - start[0] >= phase_s:
                engine.abort("test abort")

    recipe = validate_recipe(presliding(200.0, cycles=5, breakaway=0.1), rig, model=model)
    run_to_completion(engine, recipe, on_row)
    summary = engine.summary()
    assert summary["status"] == "aborted"
    fig = summary["steps"][2]["figures"]
    if phase_s > 6:  # cut in the ramp: no breakaway measured, and it says so
        assert fig["broke_away"] is None and fig["breakaway_force_n"] is None
        assert "the ramp was cut short" in fig["breakaway_note"]
    assert engine.disk.torque_ref_nm is None
    assert engine.unsafe_reason() is None
    last = np.array(rows[-20:])
    assert np.all(np.abs(last[:, COL["sliding_speed_m_s"]]) < 1e-3)
    assert np.all(last[:, COL["normal_force_n"]] < 1.0)


@pytest.mark.parametrize("force_n,cycles", [(50.0, 6), (400.0, 6), (200.0, 12)])
def test_a_disk_jam_in_the_presliding_is_caught(force_n, cycles):
    """The disk jammed 1.5 s (or, of 12 cycles, 5.5 s) into the step: under 50 N the loop's
    small force never winds up and the figures say the track stopped moving; under 400 N
    the cascade winds the motor up to its limit and the disk stall trips; after five
    cycles that moved, the ones that did not are named and not analysed."""
    from tests.controller.test_stall_trips import assert_failed_by, run, step_start_s

    recipe = presliding(force_n, cycles=cycles, breakaway=None)
    probe = run(recipe, rig=REFERENCE.rig())
    after_s = 1.5 if cycles == 6 else 5.95
    out = run(recipe, [{"type": "disk_jam", "at_s": round(step_start_s(probe, 2) + after_s, 3)}],
              rig=REFERENCE.rig())
    summary = out.engine.summary()
    fig = summary["steps"][2]["figures"]
    if force_n == 400.0:
        assert_failed_by(out, "disk_stall")
    elif cycles == 6:
        assert summary["status"] == "completed"
        assert "did not move" in fig["presliding_error"] and fig["stiffness_n_per_m"] is None
    else:
        assert fig["presliding_error"] is None and fig["displacement_followed"] is False
        assert "cycle(s) did not move the track" in fig["presliding_note"]
        assert fig["cycles_analysed"] >= 3
        assert fig["stiffness_n_per_m"] == pytest.approx(5e4 * fig["normal_force_n"], rel=0.1)
