"""The simulated rig: what the control system's seam (`controller.rig_io`) reads and writes.

- `plant`: the drives, the spindle's compliance, the specimen's contact and friction, and
  the disk's surface, integrated by compiled kernels;
- `sensors`: encoders that count and a load cell with noise and ranges;
- `rig`: `SimulatedRigIO`, the plant and its sensors behind the seam, with the hidden
  truth reachable only through its simulation-only `truth()`; and `SimulatedBackend`,
  the simulated rig as a rig backend (`controller.rig_backend`): a new one each session;
- `truth`: what only the simulation knows of its rig, and `rig_file`: the rig file, its
  hardware facts and that truth in one document, and when it is accepted.

Nothing of the control system imports this package: the engine is handed a `RigIO`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SimulatedBackend", "SimulatedRigIO"]


def __getattr__(name: str) -> Any:
    """`SimulatedRigIO` and `SimulatedBackend` on first use: a rig file is loaded without
    the compiled kernels."""
    if name in __all__:
        # lazy: the kernels' numba takes a second to import; loading a rig file needs none
        from tribo.controller.sim import rig

        return getattr(rig, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
