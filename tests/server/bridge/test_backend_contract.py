"""The UDP bridge's backend (server.bridge.rig_io.UdpRigIO) keeps the rig backend contract
(tests/controller/backend_contract.py) against `tribo plant` in a process of its own, and
what a link adds to it: a session that cannot be opened leaves the link down."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator

import pytest

from tests.controller.backend_contract import RIG, BackendContract
from tests.server.bridge.conftest import PlantProcess
from tribo.controller.rig_backend import BackendError, Capability
from tribo.server.bridge.rig_io import UdpRigIO

REPLY_TIMEOUT_S = 5.0
"""The plant answers within a period; a machine this loaded must not turn a slow reply into
a miss (a miss repeats old readings, and the same seed would not give the same ones)."""


@pytest.fixture(scope="module")
def module_plant() -> Iterator[PlantProcess]:
    """One `tribo plant` for the module (each test opens sessions of its own, reset)."""
    plant = PlantProcess("--seed", "7")
    yield plant
    plant.stop()


class TestUdpBackend(BackendContract):
    @pytest.fixture
    def make_backend(self, module_plant):
        return lambda: UdpRigIO(module_plant.host, module_plant.port, RIG, connect=False,
                                reply_timeout_s=REPLY_TIMEOUT_S)


def test_a_simulated_bridge_declares_a_link_real_time_and_a_reset(module_plant):
    backend = UdpRigIO(module_plant.host, module_plant.port, RIG, connect=False)
    try:
        assert backend.capabilities == {Capability.LINK, Capability.REAL_TIME}  # no welcome
        backend.open(RIG, 1)
        assert backend.capabilities == {Capability.LINK, Capability.REAL_TIME,
                                        Capability.RESET}
    finally:
        backend.close()


def test_a_session_that_cannot_be_opened_leaves_the_link_down():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    backend = UdpRigIO("127.0.0.1", port, RIG, connect=False)
    try:
        with pytest.raises(BackendError, match="no answer to the handshake within 0.1 s"):
            backend.open(RIG, 1, timeout_s=0.1)
        assert backend.faults() == (f"bridge 127.0.0.1:{port}: no answer to the handshake "
                                    "within 0.1 s (is `tribo plant` or the rig's bridge "
                                    "running there?)",)
        backend.write(0.0, 0.3)  # nothing to send to: nothing sent
        assert backend.link_stats()["requests"] == 0
        assert all(math.isnan(x) for x in (backend.read().disk_angle_rad,
                                            backend.read().normal_force_n))
        assert backend.unmeasured is not None and not backend.answering
    finally:
        backend.close()
        silent.close()
