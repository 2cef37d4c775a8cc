"""Headless speed in one process: the engine alone, and the full headless run with the trace.

A 60 s recipe (touchdown, profile, 20 s at 330 rpm with the feedforward, a Stribeck
recording, lift-off) is run `--repeat` times each way after a warm-up run (the numba
kernels compiled or loaded, as in any process that has run once). Prints simulated seconds
per wall second and microseconds per 2 ms period for the engine alone and for `write_run`
(engine + trace.csv + summary, what `tribo run` does after its start-up), best and median,
their ratio, and the CPU time of the best run. The whole-process figures, start-up
included, are benchmarks/bench_cli.py's.

Target (issue 4): the whole `tribo run` of a one-hour recipe at >= 400x real time, about
5 us per period all included; the run here must leave room for the start-up.

    .venv/bin/python benchmarks/bench_headless.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from tribo.controller.engine import Engine
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig
from tribo.server.headless.run import run_to_completion, write_run

RECIPE = {
    "name": "bench-60s",
    "controller": {"feedforward": True},
    "steps": [
        {"type": "touchdown", "force_n": 200},
        {"type": "record_profile", "rpm": 6, "revolutions": 1},
        {"type": "disk_speed", "rpm": 330, "duration_s": 20},
        {"type": "harmonic_speed", "mean_rpm": 50, "amplitude_rpm": 48, "frequency_hz": 0.2,
         "periods": 5, "stribeck": True},
        {"type": "disk_speed", "rpm": 33, "duration_s": 4.2},
        {"type": "lift_off"},
    ],
}
TARGET_X = 400.0


def _timed(fn) -> tuple[float, float]:
    """(wall, cpu) seconds of fn()."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def _line(label: str, walls: list[float], cpus: list[float], sim_s: float, k: int) -> str:
    best, median = min(walls), statistics.median(walls)
    return (f"{label:20s}: best {best:6.2f} s wall, {sim_s / best:5.0f}x real time, "
            f"{best / k * 1e6:5.2f} us/period | median {sim_s / median:5.0f}x | "
            f"cpu {min(cpus) / k * 1e6:5.2f} us/period")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of each kind")
    args = parser.parse_args()
    rig = load_rig(None)
    recipe = validate_recipe(RECIPE, rig)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        write_run(validate_recipe({"name": "warm-up", "steps": [
            {"type": "touchdown", "force_n": 100}]}, rig), rig, 0, out)
        engines: list[Engine] = []

        def engine_only() -> None:
            engines.append(Engine(SimulatedRigIO(rig), RigModel.build(rig)))
            run_to_completion(engines[-1], recipe)

        engine_runs = [_timed(engine_only) for _ in range(args.repeat)]
        full_runs = [_timed(lambda: write_run(recipe, rig, 0, out)) for _ in range(args.repeat)]
        trace_mb = (out / "trace.csv").stat().st_size / 1e6
    k = engines[-1].k
    sim_s = k * engines[-1].period_s
    engine_walls, engine_cpus = zip(*engine_runs, strict=True)
    full_walls, full_cpus = zip(*full_runs, strict=True)
    print(f"simulated {sim_s:.1f} s ({k} periods of 2 ms), trace.csv {trace_mb:.1f} MB")
    print(_line("engine only", engine_walls, engine_cpus, sim_s, k))
    print(_line("headless with trace", full_walls, full_cpus, sim_s, k))
    print(f"ratio full/engine   : {min(full_walls) / min(engine_walls):.2f} (best runs)")
    best_x = sim_s / min(full_walls)
    print(f"headless with trace at >= {TARGET_X:.0f}x real time (start-up excluded): "
          f"{'met' if best_x >= TARGET_X else 'NOT met'} ({best_x:.0f}x best)")


if __name__ == "__main__":
    main()
