"""Run a recipe on the simulated rig as fast as the CPU allows (or on the rig behind a
bridge, paced), streaming to files.

Writes DIR/trace.csv (every period), DIR/summary.json (with the run's test section, when
given), DIR/profile.csv when a profile was recorded, DIR/stribeck.csv when a Stribeck curve
was (`server.headless.folder.RUN_FILES`). The engine's rows are only kept during the run (a
list append, the cheapest thing Python does with a tuple); a block at a time they are
packed into doubles and formatted (`server.results.csv_writer`), outside the control
period, and the memory stays flat however long the recipe runs.
"""

from __future__ import annotations

import gc
import json
import struct
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from itertools import starmap
from pathlib import Path

import numpy as np

from tribo.controller.engine import Engine
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import RigModel
from tribo.controller.recipe import Recipe
from tribo.controller.rig_io import RigIO
from tribo.controller.run_summary import RunSummary
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.trace import TRACE_COLUMNS
from tribo.server.control.pace import Pacer
from tribo.server.results.csv_writer import HEADER, format_rows, stribeck_lines
from tribo.server.values.json_ready import json_ready

BLOCK_ROWS = 5000  # rows formatted and written at a time (10 s at 2 ms)
MAX_RUN_S = 7 * 86400.0  # a runaway guard far beyond any valid recipe
_ROW = struct.Struct(f"<{len(TRACE_COLUMNS)}d")


def run_to_completion(engine: Engine, recipe: Recipe,
                      on_row: Callable[[tuple], None] | None = None,
                      on_block: Callable[[], None] | None = None,
                      pacer: Pacer | None = None) -> None:
    """Drive the engine through one run; `on_row(row)` sees every trace row, `on_block()`
    is called after every BLOCK_ROWS rows and once at the end; `pacer` (None: as fast as
    the CPU allows) holds each period to its deadline, for a rig that moves in real time."""
    engine.start(recipe)
    limit = int(MAX_RUN_S / engine.period_s)
    step = engine.step
    if pacer is not None:
        unpaced, wait = step, pacer.wait

        def step() -> tuple:
            wait()
            return unpaced()

    idle = EngineState.IDLE
    while engine.state is not idle:
        # the guard is checked after the period that crosses it, and then after every
        # period of the safe stop, as if after every period
        for _ in range(max(1, min(BLOCK_ROWS, limit + 1 - engine.k))):
            row = step()
            if on_row is not None:
                on_row(row)
            if engine.state is idle:
                break
        if engine.k > limit:
            engine.abort("run exceeded the runaway guard", status=RunStatus.FAILED)
        if on_block is not None:
            on_block()


class _TraceFile:
    """Rows kept as they come, written as CSV a block at a time."""

    def __init__(self, path: Path) -> None:
        self.f = open(path, "wb")  # noqa: SIM115 - closed in close()
        self.f.write(HEADER.encode())
        self.rows: list[tuple] = []
        self.add = self.rows.append

    def flush(self) -> None:
        if self.rows:
            packed = b"".join(starmap(_ROW.pack, self.rows))
            block = np.frombuffer(packed, dtype=np.float64).reshape(len(self.rows), -1)
            self.f.write(format_rows(block))
            self.rows.clear()

    def close(self) -> None:
        self.flush()
        self.f.close()


@contextmanager
def _collector_paused() -> Iterator[None]:
    """The cyclic garbage collector off for the block, as it was after it. A run leaves
    about a hundred objects in reference cycles however long it lasts, and the collector
    would walk numba's and scipy's 130 000 objects dozens of times meanwhile (30 ms of
    the 70 s example's 0.95 s)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def write_run(recipe: Recipe, rig: RigConfig, seed: int, out_dir: Path,
              model: RigModel | None = None, io: RigIO | None = None,
              pace: float | None = None, test: dict | None = None) -> RunSummary:
    """Run headless on the simulated rig of `rig` (or on `io`, e.g. a bridge's: its
    link counters go into the summary as `io`), tuned from `model` (None: the rig's
    nominal model), paced at `pace` times real time (None: unpaced), and write the run's
    files; returns the summary. `test`: the run's test section (`TestMetadata.stored()`),
    kept in the summary as `test` (None: none given)."""
    with _collector_paused():
        # the engine before the folder: nothing is written if it fails
        engine = Engine(io or SimulatedRigIO(rig, seed), model or RigModel.build(rig))
        out_dir.mkdir(parents=True, exist_ok=True)
        trace = _TraceFile(out_dir / "trace.csv")
        try:
            run_to_completion(engine, recipe, trace.add, trace.flush,
                              None if pace is None else Pacer(engine.period_s, pace))
        finally:
            trace.close()
    summary = engine.summary()
    summary["recipe"] = recipe.name
    summary["seed"] = seed
    summary["test"] = test
    # what ran, as a stored run keeps it: `tribo report DIR` states the recipe and the rig
    summary["recipe_snapshot"] = recipe.model_dump(mode="json")
    summary["rig"] = rig.model_dump(mode="json")
    link_stats = getattr(engine.io, "link_stats", None)
    if link_stats is not None:
        summary["io"] = link_stats()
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
            f.writelines(stribeck_lines(curve.as_dict()))
    (out_dir / "summary.json").write_text(json.dumps(json_ready(summary), indent=2) + "\n")
    return summary
