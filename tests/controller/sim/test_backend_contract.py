"""The simulated backend (controller.sim.rig.SimulatedBackend) keeps the rig backend
contract (tests/controller/backend_contract.py), and a new simulated rig each session."""

from __future__ import annotations

import pytest

from tests.controller.backend_contract import RIG, BackendContract, drive, readings
from tribo.controller.rig_backend import BackendClosed, Capability
from tribo.controller.sim import SimulatedBackend
from tribo.controller.sim.rig_file import load_rig


class TestSimulatedBackend(BackendContract):
    @pytest.fixture
    def make_backend(self):
        return lambda: SimulatedBackend(RIG, 0)


def test_it_declares_the_simulations_capabilities_and_a_perfect_link():
    backend = SimulatedBackend(RIG, 0)
    assert backend.capabilities == {Capability.RESET, Capability.FAULT_INJECTION,
                                    Capability.TRUTH}
    backend.open()
    assert backend.link_stats() == {"backend": "sim", "answering": True, "faults": []}


def test_a_session_without_a_seed_is_seeded_by_the_backends_own():
    backend = SimulatedBackend(RIG, 9)
    backend.open(RIG, 9)
    seeded = [readings(backend.read()), *drive(backend, 20)]
    backend.open()  # the last rig file, the backend's seed: a new plant all the same
    assert [readings(backend.read()), *drive(backend, 20)] == seeded


def test_a_rig_files_faults_are_its_sessions():
    backend = SimulatedBackend(RIG, 0)
    backend.open(load_rig({"faults": [{"type": "drive_fault", "at_s": 0.0}]}))
    assert backend.faults() == ("vertical drive fault",)
    backend.open(RIG)  # the next session's rig file has none
    assert backend.faults() == () and backend.fault_injection().fault_states() == []


def test_nothing_is_read_before_the_first_session():
    backend = SimulatedBackend(RIG, 0)
    with pytest.raises(BackendClosed, match="no session yet"):
        backend.read()
