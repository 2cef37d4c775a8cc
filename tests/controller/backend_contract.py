"""The rig backend contract (`controller.rig_backend.RigBackend`): what every backend
promises the control loop, as tests each backend's own module inherits.

A backend's tests subclass `BackendContract` (a `Test...` class) and give the fixture
`make_backend`: a callable that returns a new backend configured for the reference rig
(`RIG`), not yet open. The simulated backend's are in tests/controller/sim/, the UDP
bridge's (against `tribo plant` in a process of its own) in tests/server/bridge/; a new
backend adds one such module. The numbers are the reference rig's: a disk torque of
DISK_TORQUE_NM, above the disk's Coulomb friction (0.1 N m), spins it up to about 3.3 rad/s
in PERIODS periods.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Iterator

import pytest

from tribo.controller.rig_backend import (
    BackendClosed,
    Capability,
    CapabilityError,
    RigBackend,
)
from tribo.controller.rig_io import Measurement
from tribo.controller.sim.rig_file import load_rig

RIG = load_rig(None)
DISK_TORQUE_NM = 0.3
PERIODS = 200  # 0.4 s at 2 ms


def readings(m: Measurement) -> tuple[float, ...]:
    return dataclasses.astuple(m)


def drive(backend: RigBackend, periods: int, disk_torque_nm: float = DISK_TORQUE_NM
          ) -> list[tuple[float, ...]]:
    """`periods` periods of a constant disk torque: each one's readings."""
    out = []
    for _ in range(periods):
        backend.write(0.0, disk_torque_nm)
        out.append(readings(backend.read()))
    return out


class BackendContract:
    """The promises; `make_backend` is the subclass's fixture."""

    @pytest.fixture
    def backend(self, make_backend: Callable[[], RigBackend]) -> Iterator[RigBackend]:
        backend = make_backend()
        yield backend
        backend.close()

    def test_it_says_what_it_is_and_what_it_can_do(self, backend):
        assert backend.kind and backend.description
        backend.open(RIG, 1)
        assert isinstance(backend, RigBackend)  # (its properties are read: once open)
        assert backend.capabilities <= set(Capability)
        assert backend.period_s == RIG.sampling.period_s

    def test_a_read_after_open_gives_the_rig_at_rest(self, backend):
        backend.open(RIG, 1)
        m = backend.read()
        assert isinstance(m, Measurement)
        assert backend.faults() == () and backend.answering and backend.enabled
        # the reference rig at rest: the specimen lifted, nothing turning; the load cell
        # reads its noise about zero (its range is 2000 N)
        assert abs(m.normal_force_n) < 5.0 and abs(m.tangential_force_n) < 5.0
        assert (m.disk_speed_rad_s, m.vertical_speed_rad_s) == (0.0, 0.0)
        assert math.isfinite(m.disk_angle_rad) and math.isfinite(m.vertical_angle_rad)

    def test_writes_advance_the_rig(self, backend):
        backend.open(RIG, 1)
        last = drive(backend, PERIODS)[-1]
        m = Measurement(*last)
        assert 2.0 < m.disk_speed_rad_s < 5.0  # about 3.3 rad/s
        assert 0.3 < m.disk_angle_rad < 1.0  # about 0.65 rad
        assert backend.unmeasured is None  # a period of the session was measured

    def test_a_disabled_drive_makes_no_torque_until_enabled(self, backend):
        backend.open(RIG, 1)
        backend.disable()
        assert not backend.enabled
        m = Measurement(*drive(backend, 100)[-1])
        assert (m.disk_speed_rad_s, m.disk_angle_rad) == (0.0, 0.0)
        backend.enable()
        assert backend.enabled
        assert Measurement(*drive(backend, 100)[-1]).disk_speed_rad_s > 1.0

    def test_the_same_seed_gives_the_same_readings(self, backend):
        backend.open(RIG, 5)
        if Capability.RESET not in backend.capabilities:
            pytest.skip(f"{backend.description} does not restart its rig: no such promise")
        first = [readings(backend.read()), *drive(backend, 50)]
        backend.open(RIG, 5)  # a new session: the rig from its initial state again
        again = [readings(backend.read()), *drive(backend, 50)]
        assert again == first  # bit for bit
        backend.open(RIG, 6)
        other = [readings(backend.read()), *drive(backend, 50)]
        assert [r[0] for r in other] != [r[0] for r in first]  # the load cell's noise

    def test_its_link_stats(self, backend):
        backend.open(RIG, 1)
        drive(backend, 20)
        stats = backend.link_stats()
        json.dumps(stats)  # JSON-ready
        assert stats["backend"] == backend.kind
        assert stats["answering"] is True and stats["faults"] == []
        if Capability.LINK in backend.capabilities:  # the session's own counters
            assert (stats["requests"], stats["replies"], stats["missed_replies"]) == (20, 20, 0)

    def test_fault_injection_is_served_where_declared_and_refused_elsewhere(self, backend):
        backend.open(RIG, 1)
        if Capability.FAULT_INJECTION not in backend.capabilities:
            with pytest.raises(CapabilityError, match="fault injection"):
                backend.fault_injection()
            return
        injection = backend.fault_injection()
        injection.inject({"type": "drive_fault", "at_s": 0.0})
        drive(backend, 1)
        assert backend.faults() == ("vertical drive fault",)
        assert [f["state"] for f in injection.fault_states()] == ["active"]
        assert injection.t_s == pytest.approx(RIG.sampling.period_s)
        injection.clear_faults()
        assert backend.faults() == ()
        assert [f["state"] for f in injection.fault_states()] == ["ended"]

    def test_the_truth_is_served_where_declared_and_refused_elsewhere(self, backend):
        backend.open(RIG, 1)
        if Capability.TRUTH not in backend.capabilities:
            with pytest.raises(CapabilityError, match="hidden state"):
                backend.truth()
            return
        m = Measurement(*drive(backend, PERIODS)[-1])
        truth = backend.truth()
        json.dumps(truth)
        assert truth["in_contact"] is False
        # the encoders' speed lags the truth by half a period: close, not equal
        assert truth["disk_speed_rad_s"] == pytest.approx(m.disk_speed_rad_s, abs=0.05)

    def test_close_is_idempotent_and_final(self, backend):
        backend.open(RIG, 1)
        drive(backend, 2)
        backend.close()
        backend.close()  # again: nothing
        with pytest.raises(BackendClosed):
            backend.read()
        with pytest.raises(BackendClosed):
            backend.write(0.0, 0.0)
        with pytest.raises(BackendClosed):
            backend.open(RIG, 1)
