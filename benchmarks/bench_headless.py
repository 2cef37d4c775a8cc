"""Headless speed: a 60 s recipe on the simulated rig, with and without the trace written.

Prints simulated seconds per wall second for the engine alone and for the full headless run
(`tribo run`: engine + trace.csv + summary), and their ratio. Target (issue 2): the full
run at least 100x real time on one core. The numba kernels are compiled (or loaded from
the cache) by a warm-up run first, as they would be in any process that has run once.

    .venv/bin/python benchmarks/bench_headless.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from controller.engine import Engine
from controller.recipe import load_rig, validate_recipe
from server.headless import run_to_completion, write_run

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


def main() -> None:
    rig = load_rig(None)
    recipe = validate_recipe(RECIPE, rig)
    with tempfile.TemporaryDirectory() as tmp:
        write_run(validate_recipe({"name": "warm-up", "steps": [
            {"type": "touchdown", "force_n": 100}]}, rig), rig, 0, Path(tmp))

        engine = Engine(rig)
        t0 = time.perf_counter()
        run_to_completion(engine, recipe)
        engine_wall = time.perf_counter() - t0
        sim_s = engine.k * engine.period_s

        t0 = time.perf_counter()
        summary = write_run(recipe, rig, 0, Path(tmp))
        full_wall = time.perf_counter() - t0
        trace_mb = (Path(tmp) / "trace.csv").stat().st_size / 1e6
    assert summary["status"] == "completed", summary["reason"]
    print(f"simulated {sim_s:.1f} s ({engine.k} periods of 2 ms)")
    print(f"engine only        : {engine_wall:6.2f} s wall, {sim_s / engine_wall:6.0f}x real time,"
          f" {engine_wall / engine.k * 1e6:.1f} us/period")
    print(f"headless with trace: {full_wall:6.2f} s wall, {sim_s / full_wall:6.0f}x real time "
          f"(trace.csv {trace_mb:.1f} MB)")
    print(f"ratio full/engine  : {full_wall / engine_wall:.2f}")
    print(f"target 100x real time with the trace written: "
          f"{'met' if sim_s / full_wall >= 100 else 'NOT met'}")


if __name__ == "__main__":
    main()
