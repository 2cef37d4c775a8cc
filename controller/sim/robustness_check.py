"""The robustness analysis checked in the time domain: a force step of the real engine on
the simulated rig whose stiffness differs from the model's, against what the loci predict.

Why: the loci of `controller.robustness` are those of the linear loop (16); the rig has
Coulomb friction and its compensator, contact damping, a unilateral contact, encoders, a
torque limit, load-cell noise. The check tunes the controllers from the model, gives the
plant c x `factor` of the model's stiffness (the rest of the rig file's truth kept), runs
touchdown, a hold and a force step through `Engine` + `SimulatedRigIO` (tens of ms a
case), reads the step's figures from the plant's true force and speed (simulation only),
and sets them beside the same figures of (16)'s own step response and its poles:

- a stable prediction must give a run that completes with a force that settles;
- an unstable one a run that trips (the load-cell range, a touchdown that never settles)
  or a force that does not settle;
- of two stable cases, the one whose pair is the less damped must ring the more: the
  larger overshoot or the larger `speed_rebound_pct` (the rate's oscillation measure of
  `force_step_figures`).

`plant="rig"` runs the rig file's truth. Its Coulomb friction and contact damping are
left out of (16), and they damp the ringing (c x 6 on the reference rig overshoots 5 %
rather than 30 %), but not an unstable loop: c x 8 grows until the load cell reaches its
range and the run fails, as on the ideal plant. `plant="ideal"` takes them out
(and the compensator, which has nothing to compensate): what is left is the loop (16)
describes, sampled, quantised and torque-limited, and it loses stability where the loci
say (between c x 6 and x 8 on the reference rig, against the loci's x 7.37).

The result (SI units; null where a figure does not exist):

    {"tuning", "plant": "rig" | "ideal", "refusal": str | null, "model_omega0_rad_s",
     "model_stiffness_n_per_m",
     "step": {"from_n", "to_n", "hold_s", "duration_s"},
     "cases": [{"stiffness_factor", "plant_stiffness_n_per_m", "plant_omega0_rad_s",
                "tuned_over_true_omega0",
                "predicted": {"stable", "pair_damping_ratio", "pair_natural_frequency_rad_s",
                              "dominant_real_pole_rad_s", "max_real_part_rad_s",
                              "overshoot_pct", "rise_time_90_s", "settling_time_s",
                              "speed_rebound_pct"},
                "simulated": {"status", "reason", "settled", "peak_force_n",
                              "overshoot_pct", "rise_time_90_s", "settling_time_s",
                              "speed_rebound_pct"},
                "agrees": bool}],
     "less_damped_rings_more": bool | null,   # null: fewer than two stable cases
     "consistent": bool}                      # every case agrees, and so does the order
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from tribo.controller.config import ControllerConfig
from tribo.controller.engine import Engine
from tribo.controller.force_loop import force_loop_point
from tribo.controller.force_step_response import force_step_figures, predicted_force_step
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import RigModel
from tribo.controller.recipe import RecipeError, validate_recipe
from tribo.controller.robustness import tuning_limits
from tribo.controller.sim.rig import SimulatedRigIO
from tribo.controller.sim.rig_file import RigConfig, exact_model
from tribo.controller.tuning import natural_frequency_rad_s, tune

__all__ = ["DEFAULT_FACTORS", "PlantKind", "force_step_check", "ideal_plant",
           "plant_with_stiffness"]

PlantKind = Literal["rig", "ideal"]

DEFAULT_FACTORS: tuple[float, ...] = (0.5, 2.0)
"""The plant's stiffness over the model's: half and twice (a plausible commissioning error
either way)."""
FACTOR_RANGE = (0.01, 100.0)
"""Factors the check takes (the plant's stiffness must stay a stiffness a rig can have)."""
FROM_FRACTION, TO_FRACTION = 0.05, 0.10
"""The step's forces, as fractions of the load cell's normal range (100 -> 200 N on the
reference rig, the paper's force step)."""
HOLD_S = 0.3
"""After touchdown: the touchdown step has already settled the force in its band."""
STEP_S = 1.0
"""The force step's record: several times the slowest settling the factors give."""
TOUCHDOWN_TIMEOUT_S = 2.0
"""A touchdown that has not settled by then has failed (the reference rig needs 0.3 s)."""
SETTLE_BAND = 0.02
"""Settled: within 2 % of the step of the target (the same for the prediction)."""


def plant_with_stiffness(rig: RigConfig, stiffness_n_per_m: float) -> RigConfig:
    """`rig` whose effective vertical stiffness is `stiffness_n_per_m` (the spindle and, when
    fitted, the leaf springs scaled alike), everything else of its truth kept.

    Not re-validated: a plant the rig file's validation would refuse (one its own exact
    model cannot tune) is what shows an unstable prediction diverging."""
    if not (math.isfinite(stiffness_n_per_m) and stiffness_n_per_m > 0.0):
        raise ValueError(f"the plant's stiffness must be positive, got {stiffness_n_per_m!r}")
    scale = stiffness_n_per_m / rig.effective_stiffness_n_per_m
    vertical = rig.vertical.model_copy(
        update={"stiffness_n_per_m": rig.vertical.stiffness_n_per_m * scale})
    suspension = rig.suspension.model_copy(
        update={"stiffness_n_per_m": rig.suspension.stiffness_n_per_m * scale})
    return rig.model_copy(update={"vertical": vertical, "suspension": suspension})


def ideal_plant(rig: RigConfig) -> RigConfig:
    """`rig` without what (16) leaves out of the vertical axis: its Coulomb and viscous
    friction and the contact's (and the leaves') damping."""
    vertical = rig.vertical.model_copy(update={
        "coulomb_torque_nm": 0.0, "viscous_nm_s_per_rad": 0.0, "contact_damping_ratio": 0.0})
    suspension = rig.suspension.model_copy(update={"damping_ratio": 0.0})
    return rig.model_copy(update={"vertical": vertical, "suspension": suspension})


def force_step_check(rig: RigConfig, model: RigModel | None = None,
                     controller: ControllerConfig | None = None,
                     factors: Sequence[float] = DEFAULT_FACTORS, seed: int = 0,
                     plant: PlantKind = "rig") -> dict[str, Any]:
    """The check (the module docstring: what it runs, what it returns) of the controllers
    tuned from `model` (None: the rig file's exact model) on plants of c x each factor of
    the model's stiffness, `plant` the rig file's truth or its `ideal_plant` (then without
    the friction compensator). Raises ValueError for a factor outside FACTOR_RANGE."""
    if plant not in ("rig", "ideal"):
        raise ValueError(f"plant is 'rig' or 'ideal', got {plant!r}")
    model = model or exact_model(rig)
    ctrl = controller or ControllerConfig()
    if plant == "ideal":
        ctrl = ctrl.model_copy(update={"friction_compensation": False})
        rig = ideal_plant(rig)
    fs = [float(f) for f in factors]
    bad = [f for f in fs if not (math.isfinite(f) and FACTOR_RANGE[0] <= f <= FACTOR_RANGE[1])]
    if bad or not fs:
        raise ValueError(f"the stiffness factors must be {FACTOR_RANGE[0]:g} to "
                         f"{FACTOR_RANGE[1]:g}, got {list(factors)!r}")
    j, i_v = model.vertical.inertia_kgm2, model.spindle_ratio_rad_per_m
    c_model = model.effective_stiffness_n_per_m
    range_n = model.load_cell.normal_range_n
    step = {"from_n": FROM_FRACTION * range_n, "to_n": TO_FRACTION * range_n,
            "hold_s": HOLD_S, "duration_s": STEP_S}
    out: dict[str, Any] = {"tuning": ctrl.tuning, "plant": plant, "refusal": None,
                           "model_omega0_rad_s": natural_frequency_rad_s(c_model, i_v, j),
                           "model_stiffness_n_per_m": c_model, "step": step, "cases": [],
                           "less_damped_rings_more": None, "consistent": False}
    refusal = tuning_limits(model, ctrl)["refusal"]
    recipe = None
    if refusal is None:
        try:
            recipe = validate_recipe(_recipe(ctrl, step), rig, model=model)
        except RecipeError as exc:
            refusal = "the check's recipe is refused on this rig: " + "; ".join(
                f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors)
    if refusal is not None:
        out["refusal"] = refusal
        return out
    tuning = tune(model, ctrl)
    for f in fs:
        w_true = natural_frequency_rad_s(f * c_model, rig.spindle_ratio_rad_per_m,
                                         rig.vertical.inertia_kgm2)
        predicted = _predicted(tuning, model, w_true, step)
        simulated = _simulated(plant_with_stiffness(rig, f * c_model), model, recipe, step,
                               seed)
        stable = predicted["stable"]
        ran = simulated["status"] == RunStatus.COMPLETED and simulated["settled"]
        out["cases"].append({
            "stiffness_factor": f, "plant_stiffness_n_per_m": f * c_model,
            "plant_omega0_rad_s": w_true,
            "tuned_over_true_omega0": tuning.omega0_rad_s / w_true,
            "predicted": predicted, "simulated": simulated, "agrees": ran == stable})
    out["less_damped_rings_more"] = _order(out["cases"])
    out["consistent"] = all(c["agrees"] for c in out["cases"]) and \
        out["less_damped_rings_more"] is not False
    return out


def _recipe(ctrl: ControllerConfig, step: dict[str, float]) -> dict[str, Any]:
    return {"name": "robustness-check", "controller": ctrl.model_dump(mode="json"),
            "steps": [{"type": "touchdown", "force_n": step["from_n"],
                       "timeout_s": TOUCHDOWN_TIMEOUT_S},
                      {"type": "hold", "duration_s": step["hold_s"]},
                      {"type": "force", "force_n": step["to_n"],
                       "duration_s": step["duration_s"]}]}


def _predicted(tuning: Any, model: RigModel, w_true: float, step: dict[str, float]
               ) -> dict[str, Any]:
    """The loci's point for this plant and (16)'s own step response's figures."""
    j, i_v = model.vertical.inertia_kgm2, model.spindle_ratio_rad_per_m
    point = force_loop_point(tuning, j, i_v, w_true)
    t, progress, rate = predicted_force_step(tuning, j, i_v, w_true, model.sampling.period_s,
                                             step["duration_s"])
    span = step["to_n"] - step["from_n"]
    figures = force_step_figures(t, step["from_n"] + span * progress, span * rate,
                                 step["from_n"], step["to_n"], SETTLE_BAND)
    keys = ("stable", "pair_damping_ratio", "pair_natural_frequency_rad_s",
            "dominant_real_pole_rad_s", "max_real_part_rad_s")
    return {**{k: point[k] for k in keys}, **figures}


def _simulated(plant: RigConfig, model: RigModel, recipe: Any, step: dict[str, float],
               seed: int) -> dict[str, Any]:
    """The recipe on the plant, the controllers tuned from the model; the force step's
    figures from the plant's true force and speed (dF/dt = c/i_v w_v in contact)."""
    io = SimulatedRigIO(plant, seed)
    engine = Engine(io, model)
    engine.start(recipe)
    limit = int((TOUCHDOWN_TIMEOUT_S + step["hold_s"] + step["duration_s"] + 5.0)
                / engine.period_s)
    t, index, force, speed = [], [], [], []
    while engine.state is not EngineState.IDLE:
        row = engine.step()
        truth = io.truth()
        t.append(row[0])
        index.append(row[1])
        force.append(truth.normal_force_n)
        speed.append(truth.vertical_speed_rad_s)
        if engine.k > limit:
            engine.abort("the check's run took longer than its steps", status=RunStatus.FAILED)
    summary = engine.summary()
    force_a = np.asarray(force)
    in_step = np.asarray(index) == 2
    out: dict[str, Any] = {"status": str(summary["status"]), "reason": summary["reason"],
                           "settled": False, "peak_force_n": float(force_a.max()),
                           "overshoot_pct": None, "rise_time_90_s": None,
                           "settling_time_s": None, "speed_rebound_pct": None}
    if in_step.sum() > 1:
        ts = np.asarray(t)[in_step]
        c_over_iv = plant.effective_stiffness_n_per_m / plant.spindle_ratio_rad_per_m
        figures = force_step_figures(ts - ts[0], force_a[in_step],
                                     np.asarray(speed)[in_step] * c_over_iv,
                                     step["from_n"], step["to_n"], SETTLE_BAND)
        out.update(figures)
        out["settled"] = figures["settling_time_s"] is not None
    return out


def _order(cases: list[dict[str, Any]]) -> bool | None:
    """Whether, among the cases predicted stable that ran, each less damped pair rang more
    than the next better damped one: a larger overshoot or a larger rate rebound."""
    runs = [c for c in cases if c["predicted"]["stable"] and c["predicted"]["pair_damping_ratio"]
            is not None and c["simulated"]["overshoot_pct"] is not None
            and c["simulated"]["speed_rebound_pct"] is not None]
    if len(runs) < 2:
        return None
    runs.sort(key=lambda c: c["predicted"]["pair_damping_ratio"])
    keys = ("overshoot_pct", "speed_rebound_pct")
    return all(any(less["simulated"][k] > more["simulated"][k] for k in keys)
               for less, more in zip(runs, runs[1:], strict=False))
