"""The simulated tribometer: one backend of the rig I/O seam (`controller.rig_io`).

- `plant`, `drive`, `surface`: the vertical spindle axis, the disk drive, the contact and
  the disk's surface, integrated by compiled kernels;
- `sensors`: encoders that count and a load cell with noise and ranges;
- `rig`: `SimulatedRigIO`, the plant and its sensors behind the seam, with the hidden
  truth reachable only through its simulation-only `truth()`;
- `truth`: what only the simulation knows of its rig, and `rig_file`: the rig file, its
  hardware facts and that truth in one document, and when it is accepted.

Nothing of the control system imports this package: the engine is handed a `RigIO`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SimulatedRigIO"]


def __getattr__(name: str) -> Any:
    """`SimulatedRigIO` on first use: a rig file is loaded without the compiled kernels."""
    if name == "SimulatedRigIO":
        # lazy: the kernels' numba takes a second to import; loading a rig file needs none
        from tribo.controller.sim.rig import SimulatedRigIO

        return SimulatedRigIO
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
