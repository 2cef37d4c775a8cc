"""The simulated rig behind the I/O seam: the plant and its sensors as a `RigIO`.

`read()` gives the readings the sensors took after the last `write()`; `write()` holds the
torque commands for one period, advancing the plant and taking the next readings in one
compiled call. Its hidden truth (`truth()`, `plant`) is for tests and the 3D view only: the
control system sees nothing but `read()`.
"""

from __future__ import annotations

from controller.config import RigConfig
from controller.rig_io import Measurement
from controller.sim.plant import PlantTruth, SimulatedRig
from controller.sim.sensors import SensorSuite


class SimulatedRigIO:
    """A `RigIO` over the simulated plant of `rig`, its sensor noise seeded by `seed`."""

    def __init__(self, rig: RigConfig, seed: int = 0) -> None:
        self.rig = rig
        self.plant = SimulatedRig(rig)
        self.sensors = SensorSuite(rig, seed)
        self._period_s = rig.sampling.period_s
        self._enabled = True
        self._next = self.sensors.sample(self.plant)

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def enabled(self) -> bool:
        return self._enabled

    def read(self) -> Measurement:
        return self.sensors.publish(self._next)

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None:
        if not self._enabled:  # a disabled power stage makes no torque
            vertical_torque_nm = disk_torque_nm = 0.0
        self._next = self.sensors.advance_and_sample(self.plant, vertical_torque_nm,
                                                     disk_torque_nm)

    def enable(self) -> None:
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False

    def faults(self) -> tuple[str, ...]:
        return ()

    # --- simulation only ------------------------------------------------------------
    def truth(self) -> PlantTruth:
        """The plant's hidden state (tests, the 3D view): never for the controllers."""
        return self.plant.truth()
