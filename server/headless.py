"""Run a recipe on the simulated rig as fast as the CPU allows, streaming to files.

Writes DIR/trace.csv (every period), DIR/summary.json, DIR/profile.csv when a profile was
recorded, DIR/stribeck.csv when a Stribeck curve was. Rows are written in blocks, so the
memory stays flat however long the recipe runs.
"""

from __future__ import annotations

import json
from pathlib import Path

from controller.config import RigConfig
from controller.engine import TRACE_COLUMNS, Engine
from controller.recipe import Recipe
from server.json_ready import json_ready

# Fixed decimals per column: 2 ms time steps exactly, forces to 1 mN, position to 1 nm.
ROW_FORMAT = ",".join(
    ["%.3f", "%d", "%.3f", "%.3f", "%.3f", "%.5f", "%.4f", "%.4f", "%.4f", "%.3f", "%.6f",
     "%.3f", "%.5f", "%.5f"]
) + "\n"
assert ROW_FORMAT.count("%") == len(TRACE_COLUMNS)
BLOCK_ROWS = 500
MAX_RUN_S = 7 * 86400.0  # a runaway guard far beyond any valid recipe


def run_to_completion(engine: Engine, recipe: Recipe, on_row=None) -> None:
    """Drive the engine through one run; `on_row(row)` sees every trace row."""
    engine.start(recipe)
    limit = int(MAX_RUN_S / engine.period_s)
    step = engine.step
    while engine.state != "idle":
        row = step()
        if on_row is not None:
            on_row(row)
        if engine.k > limit:
            engine.abort("run exceeded the runaway guard", status="failed")


def write_run(recipe: Recipe, rig: RigConfig, seed: int, out_dir: Path) -> dict:
    """Run headless and write the run's files; returns the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    engine = Engine(rig, seed=seed)
    with open(out_dir / "trace.csv", "w", newline="") as f:
        f.write(",".join(TRACE_COLUMNS) + "\n")
        block: list[str] = []
        fmt = ROW_FORMAT

        def on_row(row: tuple) -> None:
            block.append(fmt % row)
            if len(block) >= BLOCK_ROWS:
                f.write("".join(block))
                block.clear()

        run_to_completion(engine, recipe, on_row)
        f.write("".join(block))
    summary = engine.summary()
    summary["recipe"] = recipe.name
    summary["seed"] = seed
    profile = engine.ctx.profile
    if profile is not None:
        with open(out_dir / "profile.csv", "w") as f:
            f.write("disk_angle_deg,vertical_angle_rad,surface_height_um\n")
            for a, v, z in zip(profile.disk_angle_deg, profile.vertical_angle_rad,
                               profile.surface_height_um, strict=True):
                f.write(f"{a:.3f},{v:.9f},{z:.4f}\n")
    if engine.ctx.stribeck:
        curve = engine.ctx.stribeck[-1]
        with open(out_dir / "stribeck.csv", "w") as f:
            f.write("sliding_speed_m_s,friction_coefficient\n")
            for v, mu in zip(curve.sliding_speed_m_s, curve.friction_coefficient, strict=True):
                f.write(f"{v:.6f},{mu:.6f}\n")
    (out_dir / "summary.json").write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    return summary
