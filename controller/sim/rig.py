"""The simulated rig behind the I/O seam: the plant and its sensors as a `RigIO`
(`SimulatedRigIO`), and as a rig backend (`SimulatedBackend`: a new simulated rig for each
session, `controller.rig_backend`).

`read()` gives the readings the sensors took after the last `write()`; `write()` holds the
torque commands for one period, advancing the plant and taking the next readings in one
compiled call. Its hidden truth (`truth()`, `plant`) is for tests only: the control system
sees nothing but `read()`.

The rig develops the faults of its rig file (`rig.faults`) and those `inject`ed, by its
own clock (`t_s`: periods written times the period), through `controller.sim.
fault_injection`. Without a fault pending or active a period takes the plain path: one
flag, the same test a rig without faults has always made for its enable.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from tribo.controller.faults import Fault
from tribo.controller.rig_backend import OPEN_TIMEOUT_S, BackendClosed, Capability
from tribo.controller.rig_io import Measurement
from tribo.controller.sim.fault_injection import FaultInjector, validated
from tribo.controller.sim.plant import PlantTruth, SimulatedRig
from tribo.controller.sim.rig_file import RigConfig
from tribo.controller.sim.sensors import SensorSuite


class SimulatedRigIO:
    """A `RigIO` over the simulated plant of `rig`, its sensor noise seeded by `seed`."""

    def __init__(self, rig: RigConfig, seed: int = 0) -> None:
        self.rig = rig
        self.plant = SimulatedRig(rig)
        self.sensors = SensorSuite(rig, seed)
        self._period_s = rig.sampling.period_s
        self._vertical_on = self._disk_on = True
        self._enabled = True  # both drives on
        self._injector: FaultInjector | None = None
        self._fault_names: tuple[str, ...] = ()
        self._plain = True  # both drives on, no fault pending or active
        self._next = self.sensors.sample(self.plant)
        if rig.faults:
            inj = self._injector = FaultInjector(rig, self.plant, self.sensors, 0, self._next)
            for fault in rig.faults:
                inj.add(fault, now=True)
            if inj.next_event <= 0:
                inj.events(self._next)
            self._next = inj.alter(self._next, (0.0, 0.0, 0.0))  # counted from zero
            self._settle()

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def enabled(self) -> bool:
        """Both drives on."""
        return self._enabled

    def read(self) -> Measurement:
        return self.sensors.publish(self._next)

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None:
        if self._plain:
            self._next = self.sensors.advance_and_sample(self.plant, vertical_torque_nm,
                                                         disk_torque_nm)
            return
        if not self._vertical_on:  # a disabled power stage makes no torque
            vertical_torque_nm = 0.0
        if not self._disk_on:
            disk_torque_nm = 0.0
        inj = self._injector
        if inj is None or not inj.busy:
            self._next = self.sensors.advance_and_sample(self.plant, vertical_torque_nm,
                                                         disk_torque_nm)
            return
        self._next = inj.write(vertical_torque_nm, disk_torque_nm,
                               (self._vertical_on, self._disk_on))
        if not inj.busy or inj.names is not self._fault_names:  # a fault began or ended
            self._settle()

    def enable(self) -> None:
        self._vertical_on = self._disk_on = True
        self._settle()

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        """Switch off the named drives' power stages; `enable()` switches both on."""
        if vertical:
            self._vertical_on = False
        if disk:
            self._disk_on = False
        self._settle()

    def faults(self) -> tuple[str, ...]:
        return self._fault_names

    def _settle(self) -> None:
        """The flags the next period is taken by, after a change of drives or faults."""
        self._enabled = self._vertical_on and self._disk_on
        inj = self._injector
        busy = inj is not None and inj.busy
        self._fault_names = inj.names if busy else ()
        self._plain = self._enabled and not busy

    # --- simulation only ------------------------------------------------------------
    def truth(self) -> PlantTruth:
        """The plant's hidden state (tests): never for the controllers."""
        return self.plant.truth()

    def disabled_drives(self) -> tuple[bool, bool]:
        """(vertical off, disk off): which power stages `disable` switched off."""
        return not self._vertical_on, not self._disk_on

    @property
    def t_s(self) -> float:
        """The rig's run time: periods written times the period, s."""
        return self.plant.periods * self._period_s

    @property
    def counts(self) -> tuple[int, int, int]:
        """The encoders' counts of the current readings (vertical motor, disk motor, disk),
        as the faulted encoders give them: what a bridge sends."""
        return self.sensors.counts

    @property
    def answering(self) -> bool:
        """False while an io_timeout is active (the readings are stale; a bridge sends no
        reply then)."""
        inj = self._injector
        return inj is None or inj.stale is None

    def inject(self, fault: Fault | dict[str, Any]) -> Fault:
        """Add a fault (a model, or a dict validated as one: pydantic's ValidationError
        otherwise). An `at_s` already reached begins at the next period. Returns the
        fault's model."""
        model = validated(fault)
        inj = self._injector
        if inj is None:
            inj = self._injector = FaultInjector(self.rig, self.plant, self.sensors,
                                                 self.plant.periods, self._next)
        elif not inj.busy:  # the plain path ran meanwhile: catch up with the rig's clock
            inj.k = self.plant.periods
            inj.published = inj.true = self._next
        inj.add(model, now=False)
        self._settle()
        return model

    def clear_faults(self) -> None:
        """Every fault ends now: readings back to the sensors' own, torques and the
        plant's parameters restored, nothing reported."""
        inj = self._injector
        if inj is None:
            return
        if inj.busy:
            inj.clear()
            self._next = inj.published
        self._settle()

    def fault_states(self) -> list[dict]:
        """Each fault's fields with its "state": "pending", "active" or "ended"."""
        return [] if self._injector is None else self._injector.states()


class _NoSession:
    """In place of a session's rig while there is none: any use raises BackendClosed."""

    def __init__(self, why: str) -> None:
        self.why = why

    def __getattr__(self, name: str) -> Any:
        raise BackendClosed(self.why)


class SimulatedBackend:
    """The simulated rig as a `RigBackend` (`controller.rig_backend`), configured for `rig`.

    A simulation has no plant that goes on between sessions: each `open` builds a new
    `SimulatedRigIO` of the session's rig file (its `faults` included, timed from the
    session's start), its noise seeded by the session's `seed`, or by `seed` given here
    when the session names none. A session cannot fail, and its link is perfect."""

    kind = "sim"
    description = "the in-process simulated rig"
    capabilities = frozenset({Capability.RESET, Capability.FAULT_INJECTION, Capability.TRUTH})
    unmeasured = None  # a simulated rig's readings are measured from its first period

    def __init__(self, rig: RigConfig, seed: int = 0) -> None:
        self.rig = rig  # the rig file of the last session (before the first: this one)
        self.seed = seed
        self.rig_io: SimulatedRigIO | _NoSession = _NoSession(
            "the simulated rig has no session yet: open one first")
        self._closed = False

    def open(self, rig: RigConfig | None = None, seed: int | None = None, *,
             timeout_s: float = OPEN_TIMEOUT_S) -> None:
        """A new simulated rig of `rig` (None: the last session's rig file), seeded by
        `seed` (None: the backend's own); `timeout_s` is not needed (nothing to wait
        for)."""
        if self._closed:
            raise BackendClosed("the simulated backend is closed: it opens no session")
        if rig is not None:
            self.rig = rig
        self.rig_io = SimulatedRigIO(self.rig, self.seed if seed is None else seed)

    def close(self) -> None:
        self._closed = True
        self.rig_io = _NoSession("the simulated backend is closed")

    # --- RigIO: the session's simulated rig -----------------------------------------
    @property
    def period_s(self) -> float:
        """The sampling period of the rig file (of the last session)."""
        return self.rig.sampling.period_s

    @property
    def enabled(self) -> bool:
        """Both drives on."""
        return self.rig_io.enabled

    def read(self) -> Measurement:
        return self.rig_io.read()

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None:
        self.rig_io.write(vertical_torque_nm, disk_torque_nm)

    def enable(self) -> None:
        self.rig_io.enable()

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        """Switch off the named drives' power stages; `enable()` switches both on."""
        self.rig_io.disable(vertical, disk)

    def faults(self) -> tuple[str, ...]:
        return self.rig_io.faults()

    @property
    def answering(self) -> bool:
        """False while an io_timeout is active (the readings are stale)."""
        return self.rig_io.answering

    # --- what else it declares --------------------------------------------------------
    def link_stats(self) -> dict[str, object]:
        """A perfect link: answering but while an io_timeout is simulated."""
        io = self.rig_io
        return {"backend": self.kind, "answering": bool(io.answering),
                "faults": list(io.faults())}

    def fault_injection(self) -> SimulatedRigIO:
        """The session's simulated rig: it takes faults while it runs."""
        io = self.rig_io
        if isinstance(io, _NoSession):
            raise BackendClosed(io.why)
        return io

    def truth(self) -> dict[str, float | bool]:
        """The session's plant's hidden state (`PlantTruth`'s fields)."""
        return dataclasses.asdict(self.rig_io.truth())
