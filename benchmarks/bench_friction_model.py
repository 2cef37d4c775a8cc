"""What a LuGre friction pair costs against the static one, measured in one run.

Two figures, each for both `friction_pair.dynamics.model` values on the reference rig:
- the plant alone: microseconds per 2 ms period of `SimulatedRig.advance` with the pad
  pressed at 200 N on a disk held sliding at 1 m/s (best of `--repeat` runs of 100 000
  periods);
- the engine: bench_headless's 60 s recipe run by the engine on the simulated rig.
And what the dynamic-friction steps cost on the LuGre pair, per period of the engine
against a hold of the same length in the same run: a presliding step (its torque cascade),
a harmonic_force step with and without the learning feedforward (20 s each).

Target (issue 20): the LuGre plant costs at most 10 % of the period's budget at 400x real
time (5 us per period), so at most 0.5 us more than the static plant, and the engine's
ratio lugre/static stays near 1.

    .venv/bin/python benchmarks/bench_friction_model.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

from bench_headless import RECIPE

from tribo.controller.engine import Engine
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.plant import D_SPEED, V_ANGLE, V_TORQUE, SimulatedRig
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.server.headless.run import run_to_completion

PERIODS = 100_000
BUDGET_US = 2000.0 / 400.0  # one 2 ms period at 400x real time


def rig_of(model: str) -> RigConfig:
    return load_rig({"friction_pair": {"dynamics": {"model": model}}})


def plant_us(rig: RigConfig) -> float:
    """Wall microseconds per period of the plant alone, the pad sliding at 200 N."""
    plant = SimulatedRig(rig)
    i_v = rig.spindle_ratio_rad_per_m
    torque = 200.0 / i_v
    plant.state[V_ANGLE] = (rig.vertical.initial_gap_mm * 1e-3
                            + 200.0 / rig.effective_stiffness_n_per_m) * i_v
    plant.state[V_TORQUE] = torque
    advance, state = plant.advance, plant.state
    t0 = time.perf_counter()
    for _ in range(PERIODS):
        state[D_SPEED] = 30.0  # 95 rpm of the disk, held: the pad slides every period
        advance(torque, 3.0)
    return (time.perf_counter() - t0) / PERIODS * 1e6


def engine_s(rig: RigConfig) -> float:
    recipe = validate_recipe(RECIPE, rig)
    engine = Engine(SimulatedRigIO(rig), RigModel.build(rig))
    t0 = time.perf_counter()
    run_to_completion(engine, recipe)
    return time.perf_counter() - t0


STEP_RECIPES = {
    "hold (baseline)": ({"type": "hold", "duration_s": 20.0}, False),
    "presliding 1 um 1 Hz": ({"type": "presliding", "amplitude_um": 1, "frequency_hz": 1,
                              "cycles": 20}, False),
    "harmonic_force 5 Hz": ({"type": "harmonic_force", "force_n": 200, "amplitude_n": 50,
                             "frequency_hz": 5, "periods": 100, "rpm": 30}, False),
    "harmonic_force 5 Hz learning": ({"type": "harmonic_force", "force_n": 200,
                                      "amplitude_n": 50, "frequency_hz": 5, "periods": 100,
                                      "rpm": 30}, True),
}


def step_us(rig: RigConfig, step: dict, learning: bool) -> float:
    """Wall microseconds per period of a run of a touchdown and `step` (the touchdown's
    own periods, the same in every case, included)."""
    recipe = validate_recipe({"name": "bench", "controller": {"learning": learning},
                              "steps": [{"type": "touchdown", "force_n": 200}, step]}, rig)
    engine = Engine(SimulatedRigIO(rig), RigModel.build(rig))
    rows: list[int] = []
    t0 = time.perf_counter()
    run_to_completion(engine, recipe, lambda row: rows.append(0))
    return (time.perf_counter() - t0) / len(rows) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of each kind")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rigs = {model: rig_of(model) for model in ("static", "lugre")}
    for rig in rigs.values():  # warm-up: the kernels compiled or loaded
        plant_us(rig)
        engine_s(rig)
    # the two models alternate, so a drift of the machine's speed meets both alike
    plant_runs: dict[str, list[float]] = {m: [] for m in rigs}
    engine_runs: dict[str, list[float]] = {m: [] for m in rigs}
    for _ in range(args.repeat):
        for model, rig in rigs.items():
            plant_runs[model].append(plant_us(rig))
            engine_runs[model].append(engine_s(rig))
    plant = {m: min(runs) for m, runs in plant_runs.items()}
    engine = {m: min(runs) for m, runs in engine_runs.items()}
    for model in rigs:
        print(f"{model:6s}: plant {plant[model]:5.2f} us/period | engine 60 s recipe "
              f"{engine[model]:5.2f} s wall ({60.0 / engine[model]:4.0f}x real time)")
    extra = plant["lugre"] - plant["static"]
    print(f"lugre plant costs {extra:+.2f} us/period more than static: "
          f"{extra / BUDGET_US * 100:+.1f} % of the 5 us budget "
          f"({'within' if extra <= 0.1 * BUDGET_US else 'OVER'} the 10 % target)")
    print(f"engine ratio lugre/static: {engine['lugre'] / engine['static']:.3f}")
    lugre = rigs["lugre"]
    for step, learning in STEP_RECIPES.values():
        step_us(lugre, step, learning)  # warm-up
    steps = {name: min(step_us(lugre, step, learning) for _ in range(args.repeat))
             for name, (step, learning) in STEP_RECIPES.items()}
    base = steps["hold (baseline)"]
    for name, us in steps.items():
        print(f"{name:30s}: {us:5.2f} us/period, {us / base:.3f} of the hold's")


if __name__ == "__main__":
    main()
