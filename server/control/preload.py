"""What the control processes' forkserver loads once (`ControlProcess.start`), so that each
control process forked from it starts in a fraction of a second instead of seconds: the loop's
modules (numpy, scipy, numba and the controller), the simulated rig's compiled kernels (numba
loads a kernel from its cache on its first call, about a second per process) by a few idle
periods of a throwaway engine, and scipy's code by one Stribeck analysis. The kernels are pure
functions: nothing run here reaches a control process's samples."""

from __future__ import annotations

from tribo.controller import stribeck
from tribo.controller.engine import Engine
from tribo.controller.model import RigModel
from tribo.controller.sim import SimulatedRigIO
from tribo.controller.sim.rig_file import load_rig
from tribo.server.control import loop  # noqa: F401  (the control process's own modules)

WARM_PERIODS = 5


def warm() -> None:
    """Run a throwaway engine for a few idle periods (every kernel of a period loaded) and
    the Stribeck analysis once (scipy's code paths), as `ControlLoop.run` does again in each
    control process (then at no cost)."""
    rig = load_rig(None)
    engine = Engine(SimulatedRigIO(rig, 0), RigModel.build(rig))
    for _ in range(WARM_PERIODS):
        engine.step()
    stribeck.warm_up()


warm()
