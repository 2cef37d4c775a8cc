"""Run a recipe on the simulated rig as fast as the CPU allows, streaming to files.

Writes DIR/trace.csv (every period), DIR/summary.json, DIR/profile.csv when a profile was
recorded, DIR/stribeck.csv when a Stribeck curve was. The engine's rows are only collected
during the run; they are formatted a block at a time (`server.api.csv_writer`), outside
the control period, and the memory stays flat however long the recipe runs.
"""

from __future__ import annotations

import json
from array import array
from collections.abc import Callable
from pathlib import Path

import numpy as np

from controller.config import RigConfig
from controller.engine import Engine
from controller.lifecycle import EngineState, RunStatus
from controller.recipe import Recipe
from controller.trace import TRACE_COLUMNS
from server.api.csv_writer import HEADER, format_rows, stribeck_lines
from server.json_ready import json_ready

BLOCK_ROWS = 5000  # rows formatted and written at a time (10 s at 2 ms)
MAX_RUN_S = 7 * 86400.0  # a runaway guard far beyond any valid recipe


def run_to_completion(engine: Engine, recipe: Recipe,
                      on_row: Callable[[tuple], None] | None = None) -> None:
    """Drive the engine through one run; `on_row(row)` sees every trace row."""
    engine.start(recipe)
    limit = int(MAX_RUN_S / engine.period_s)
    step = engine.step
    idle = EngineState.IDLE
    while engine.state is not idle:
        row = step()
        if on_row is not None:
            on_row(row)
        if engine.k > limit:
            engine.abort("run exceeded the runaway guard", status=RunStatus.FAILED)


class _TraceFile:
    """Rows collected flat as floats, written as CSV a block at a time."""

    def __init__(self, path: Path) -> None:
        self.f = open(path, "wb")  # noqa: SIM115 - closed in close()
        self.f.write(HEADER.encode())
        self.values = array("d")
        self.width = len(TRACE_COLUMNS)
        self.limit = BLOCK_ROWS * self.width

    def add(self, row: tuple) -> None:
        values = self.values
        values.extend(row)
        if len(values) >= self.limit:
            self.flush()

    def flush(self) -> None:
        if self.values:
            block = np.frombuffer(self.values, dtype=np.float64).reshape(-1, self.width)
            self.f.write(format_rows(block))
            del block
            self.values = array("d")

    def close(self) -> None:
        self.flush()
        self.f.close()


def write_run(recipe: Recipe, rig: RigConfig, seed: int, out_dir: Path) -> dict:
    """Run headless and write the run's files; returns the summary."""
    engine = Engine(rig, seed=seed)  # before the folder: nothing is written if it fails
    out_dir.mkdir(parents=True, exist_ok=True)
    trace = _TraceFile(out_dir / "trace.csv")
    try:
        run_to_completion(engine, recipe, trace.add)
    finally:
        trace.close()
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
            f.writelines(stribeck_lines(list(curve.sliding_speed_m_s),
                                        list(curve.friction_coefficient)))
    (out_dir / "summary.json").write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    return summary
