"""The rig I/O seam: the control system reaches the rig only through a `RigIO`.

The controllers, the steps, the tuning and the sequencer never import the simulation (an
import check, on the source and at run time), and the engine runs on any `RigIO`.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from tribo.controller.engine import Engine
from tribo.controller.lifecycle import EngineState, RunStatus
from tribo.controller.model import RigModel
from tribo.controller.recipe import validate_recipe
from tribo.controller.rig_io import Measurement, RigIO
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig

ROOT = Path(__file__).resolve().parents[2]
CONTROLLER = ROOT / "controller"


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def test_nothing_of_the_control_system_imports_the_simulation():
    outside = [p for p in CONTROLLER.rglob("*.py") if CONTROLLER / "sim" not in p.parents]
    names = {p.relative_to(CONTROLLER).as_posix() for p in outside}
    assert names >= {"engine.py", "steps/base.py", "steps/registry.py", "tuning.py",
                     "vertical_control.py", "disk_control.py"}
    for path in outside:
        leaks = {m for m in imported_modules(path) if m.startswith("tribo.controller.sim")}
        assert not leaks, f"{path.name} imports {leaks}"


def test_the_engine_loads_without_the_simulation():
    code = ("import sys, tribo.controller.engine, tribo.controller.steps.registry, "
            "tribo.controller.tuning, tribo.controller.recipe, tribo.controller.tunability, "
            "tribo.controller.rig_facts, tribo.controller.model\n"
            "print(sorted(m for m in sys.modules if m.startswith('tribo.controller.sim')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True).stdout.strip()
    assert out == "[]"


class StillRig:
    """A rig that never moves: readings fixed but for the load cell's flicker in its last
    digit (a live amplifier's), commands recorded (a RigIO of our own)."""

    answering = True

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.enabled = True
        self.writes: list[tuple[float, float]] = []

    def read(self) -> Measurement:
        flicker = 1e-3 * (len(self.writes) % 2)
        return Measurement(normal_force_n=0.2 + flicker, tangential_force_n=flicker)

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None:
        self.writes.append((vertical_torque_nm, disk_torque_nm))

    def enable(self) -> None:
        self.enabled = True

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        self.enabled = False

    def faults(self) -> tuple[str, ...]:
        return ()


def test_the_engine_runs_on_any_rig_io_and_writes_once_a_period():
    rig = load_rig(None)
    io = StillRig(rig.sampling.period_s)
    assert isinstance(io, RigIO) and isinstance(SimulatedRigIO(rig), RigIO)
    engine = Engine(io, RigModel.build(rig))
    # slow enough that the speed loop stays under its torque limit (at 30 rpm it reaches it
    # within 0.03 s, and a disk that does not turn under it trips disk_stall)
    engine.start(validate_recipe({"name": "spin", "steps": [
        {"type": "disk_speed", "rpm": 3, "duration_s": 0.1}]}, rig))
    rows = []
    while engine.state is not EngineState.IDLE and len(rows) < 10_000:
        rows.append(engine.step())
    assert engine.status is RunStatus.COMPLETED  # the disk step is timed: 50 periods
    assert len(io.writes) == len(rows) == engine.k
    disk_torques = [d for _, d in io.writes[:50]]
    assert max(disk_torques) > 0.0  # the speed loop pushes a disk that does not turn
    # the rows are the readings it was given
    assert [row[2] for row in rows[:4]] == [0.2, 0.201, 0.2, 0.201]
