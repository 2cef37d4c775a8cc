"""The simulated tribometer: one backend of the rig I/O seam (`controller.rig_io`).

- `plant`, `drive`, `surface`: the vertical spindle axis, the disk drive, the contact and
  the disk's surface, integrated by compiled kernels;
- `sensors`: encoders that count and a load cell with noise and ranges;
- `rig`: `SimulatedRigIO`, the plant and its sensors behind the seam, with the hidden
  truth reachable only through its simulation-only `truth()`; and `SimulatedBackend`,
  the simulated rig as a rig backend (`controller.rig_backend`): a new one each session.

Nothing of the control system imports this package: the engine is handed a `RigIO`.
"""

from tribo.controller.sim.rig import SimulatedBackend, SimulatedRigIO

__all__ = ["SimulatedBackend", "SimulatedRigIO"]
