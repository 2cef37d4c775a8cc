"""The loop's rig backend and its sessions (server.control.rig_session.RigSession): which
session each command opens, a lost link tried again while idle, the simulated faults of
the next run. On the simulated backend, and on `StubBackend`, a backend of a kind the loop
has never heard of (a link the test cuts and restores, a rig that never moves)."""

from __future__ import annotations

import pytest

from tribo.controller.rig_backend import (
    OPEN_TIMEOUT_S,
    BackendError,
    Capability,
    FaultInjection,
    lacking,
)
from tribo.controller.rig_io import Measurement
from tribo.controller.sim import SimulatedBackend
from tribo.controller.sim.rig_file import RigConfig, load_rig
from tribo.server.control.messages import CommandRefused, RefusalCause
from tribo.server.control.rig_session import (
    LINK_PROBE_TIMEOUT_S,
    LINK_RETRY_S,
    SESSION_TIMEOUT_S,
    RigSession,
)

RIG = load_rig(None)
S = 1_000_000_000  # ns


class StubBackend:
    """A rig backend with a link (`up`: whether a session opens), whose rig never moves (its
    load cell flickers in its last digit);
    every session asked is kept in `sessions` as (rig, seed, timeout_s)."""

    kind = "stub"
    description = "a stub rig"
    capabilities = frozenset({Capability.LINK, Capability.REAL_TIME})

    def __init__(self) -> None:
        self.up = True
        self.sessions: list[tuple[RigConfig | None, int | None, float]] = []
        self.period_s = RIG.sampling.period_s
        self.enabled = True
        self.answering = True
        self.writes = 0
        self._faults: tuple[str, ...] = ()

    def open(self, rig: RigConfig | None = None, seed: int | None = None, *,
             timeout_s: float = OPEN_TIMEOUT_S) -> None:
        self.sessions.append((rig, seed, timeout_s))
        if not self.up:
            self._faults = ("stub: no answer",)
            raise BackendError("stub: no answer")
        self._faults = ()

    def cut(self) -> None:
        """The link goes down: a fault, and no session opens until `up` again."""
        self.up = False
        self._faults = ("stub: no answer",)

    def read(self) -> Measurement:
        flicker = 1e-3 * (self.writes % 2)  # a live amplifier's last digit: not frozen
        return Measurement(normal_force_n=0.2 + flicker, tangential_force_n=flicker)

    def write(self, vertical_torque_nm: float, disk_torque_nm: float) -> None:
        self.writes += 1

    def enable(self) -> None:
        self.enabled = True

    def disable(self, vertical: bool = True, disk: bool = True) -> None:
        self.enabled = False

    def faults(self) -> tuple[str, ...]:
        return self._faults

    unmeasured = None

    def link_stats(self) -> dict[str, object]:
        return {"backend": self.kind, "answering": self.answering,
                "faults": list(self._faults), "writes": self.writes}

    def fault_injection(self) -> FaultInjection:
        raise lacking(self, Capability.FAULT_INJECTION)

    def truth(self) -> dict[str, float | bool]:
        raise lacking(self, Capability.TRUTH)

    def close(self) -> None:
        pass


def test_the_idle_session_opens_at_once_and_a_run_asks_for_its_seed():
    stub = StubBackend()
    session = RigSession(stub, RIG)
    assert stub.sessions == [(RIG, None, OPEN_TIMEOUT_S)]
    stub.disable()
    assert session.open_run(RIG, 42) is None
    assert stub.sessions[-1] == (RIG, 42, SESSION_TIMEOUT_S) and stub.enabled


def test_a_session_that_fails_says_why_and_keeps_the_last_rig():
    stub = StubBackend()
    session = RigSession(stub, RIG)
    other = load_rig({"disk": {"track_radius_m": 0.03}})
    stub.cut()
    assert session.open_idle(other) == "stub: no answer"
    assert session.rig == RIG
    stub.disable()
    assert session.open_run(other, 1) == "stub: no answer"
    assert not stub.enabled  # a run that did not start switches nothing on


def test_a_lost_link_is_tried_again_while_idle_once_every_retry_interval():
    stub = StubBackend()
    session = RigSession(stub, RIG)
    assert not session.retry(5 * S)  # the link is up: nothing to try
    stub.cut()
    assert session.link_down()
    assert not session.retry(int(5.5 * S))  # down: tried, no answer
    assert not session.retry(int(5.5 * S + LINK_RETRY_S * S) - 1)  # not again yet
    stub.up = True
    assert session.retry(int(5.5 * S + LINK_RETRY_S * S))  # a second later: back
    assert [s[2] for s in stub.sessions[1:]] == [LINK_PROBE_TIMEOUT_S] * 2
    assert not session.link_down() and not session.retry(20 * S)
    assert len(stub.sessions) == 3


def test_a_backend_without_a_link_is_never_reopened_for_its_faults():
    backend = SimulatedBackend(RIG, 0)
    session = RigSession(backend, RIG)
    backend.fault_injection().inject({"type": "drive_fault", "at_s": 0.0})
    backend.write(0.0, 0.0)
    assert backend.faults() == ("vertical drive fault",)
    assert not session.link_down() and not session.retry(10 * S)
    assert backend.faults() == ("vertical drive fault",)  # the same session: not replaced


def test_faults_added_while_idle_are_the_next_runs_sessions():
    backend = SimulatedBackend(RIG, 0)
    session = RigSession(backend, RIG)
    data = session.change_faults(({"type": "drive_fault", "at_s": 0.5},), False, False)
    assert data == {"t_s": 0.0, "faults": [{"type": "drive_fault", "at_s": 0.5,
                                            "duration_s": None, "drive": "vertical",
                                            "state": "pending", "scope": "next_run"}]}
    assert backend.rig_io.rig.faults == []  # not the idle rig's
    rig = load_rig({"faults": [{"type": "disk_jam", "at_s": 60.0}]})
    assert session.open_run(rig, 3) is None
    assert [(f.type, f.at_s) for f in backend.rig_io.rig.faults] == [("disk_jam", 60.0),
                                                                   ("drive_fault", 0.5)]
    assert session.next_faults == []
    assert session.fault_list(True)["faults"][1] == {
        "type": "drive_fault", "at_s": 0.5, "duration_s": None, "drive": "vertical",
        "state": "pending", "scope": "run"}


def test_faults_and_the_recovery_are_refused_on_a_backend_that_takes_none():
    session = RigSession(StubBackend(), RIG)
    with pytest.raises(CommandRefused) as refused:
        session.change_faults((), True, False)
    assert refused.value.cause is RefusalCause.INVALID
    assert refused.value.message == "the stub backend (a stub rig) has no fault injection"
    with pytest.raises(CommandRefused) as refused:
        session.recover(0)
    assert refused.value.cause is RefusalCause.INVALID
    assert "this console's rig I/O is a stub rig: bring the rig" in refused.value.message


def test_the_recovery_ends_every_fault_and_restarts_the_simulated_rig():
    backend = SimulatedBackend(RIG, 4)
    session = RigSession(backend, RIG)
    assert session.open_run(load_rig({"faults": [{"type": "drive_fault", "at_s": 0.0}]}),
                            1) is None
    session.change_faults(({"type": "disk_jam", "at_s": 0.0},), False, True)
    backend.write(0.0, 0.0)
    cleared = session.recover(4)
    assert sorted(f["type"] for f in cleared) == ["disk_jam", "drive_fault"]
    assert backend.faults() == () and backend.fault_injection().fault_states() == []
    assert backend.fault_injection().t_s == 0.0  # a new plant
    assert session.rig.faults == []
