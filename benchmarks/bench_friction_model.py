"""What a LuGre friction pair costs against the static one, measured in one run.

Two figures, each for both `friction_pair.dynamics.model` values on the reference rig:
- the plant alone: microseconds per 2 ms period of `SimulatedRig.advance` with the pad
  pressed at 200 N on a disk held sliding at 1 m/s (best of `--repeat` runs of 100 000
  periods);
- the engine: bench_headless's 60 s recipe run by the engine on the simulated rig.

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


if __name__ == "__main__":
    main()
