"""The control loop over a bridge, in this process (`ControlLoop` on a bridge the test's
thread answers at once): what a latch reset and a refused rig change do to the link."""

from __future__ import annotations

import pytest

from tribo.controller.engine import Engine
from tribo.controller.model import RigModel
from tribo.controller.sim.rig_file import load_rig
from tribo.server.bridge import BridgeError, UdpRigIO
from tribo.server.control.commands import ResetLatch
from tribo.server.control.messages import EMERGENCY_STOP, RefusalCause, Refused, Reply
from tribo.server.control.rig_session import RigSession

LONG_TIMEOUT_S = 10.0  # the thread answers at once: a reply is never waited for this long
DISK_TORQUE_NM = 0.3  # above the disk's Coulomb friction (0.1 N m): it spins up


def _spin_the_disk(io: UdpRigIO, periods: int = 300) -> None:
    for _ in range(periods):
        io.write(0.0, DISK_TORQUE_NM)
        io.read()
    assert io.missed_replies == 0


def _link_down_and_back(loop, io: UdpRigIO, auto_bridge) -> None:
    """The loop on `io` (a new session of it); the link goes down (a handshake not
    answered), the engine trips on it and the emergency stop latches; then the bridge
    answers again."""
    loop.session = RigSession(io, auto_bridge.rig)
    loop.engine = Engine(io, RigModel.build(auto_bridge.rig))
    auto_bridge.drop = True
    with pytest.raises(BridgeError):
        io.handshake(None, 0.2)
    loop._period()
    assert loop.engine.io_fault is not None and not io.enabled
    loop.latch = EMERGENCY_STOP
    auto_bridge.drop = False


def test_a_latch_reset_over_a_link_back_up_judges_a_measured_speed(loop, auto_bridge):
    """The link is down while the disk turns; the reset's new session must not take the
    welcome's speed (0: no count difference yet) for a stopped disk."""
    rig = auto_bridge.rig
    io = UdpRigIO("127.0.0.1", auto_bridge.port, rig, reply_timeout_s=LONG_TIMEOUT_S)
    _spin_the_disk(io)
    _link_down_and_back(loop, io, auto_bridge)
    loop._handle(ResetLatch(7))
    answers = [m for m in loop.sent if isinstance(m, Refused | Reply)]
    assert len(answers) == 1 and isinstance(answers[0], Refused), answers
    assert answers[0].cause is RefusalCause.UNSAFE
    assert "the disk still turns" in answers[0].message
    assert loop.latch == EMERGENCY_STOP
    assert io.faults() == () and io.replies >= 1  # the link is back, the speed measured
    assert abs(auto_bridge.bridge.io.truth().disk_speed_rad_s) > 1.0  # it does turn
    io.close()


def test_a_latch_reset_over_a_link_back_up_with_the_rig_at_rest(loop, auto_bridge):
    rig = auto_bridge.rig
    io = UdpRigIO("127.0.0.1", auto_bridge.port, rig, reply_timeout_s=LONG_TIMEOUT_S)
    _link_down_and_back(loop, io, auto_bridge)
    loop._handle(ResetLatch(8))
    answers = [m for m in loop.sent if isinstance(m, Refused | Reply)]
    assert answers == [Reply("ResetLatch", 8)]
    assert loop.latch is None and not io.enabled  # the drives stay off until a run
    io.close()


def test_a_rig_the_bridge_refuses_is_not_kept_for_the_next_handshake(auto_bridge):
    """A handshake with a rig the bridge does not match fails; the next one, without a
    rig, checks the rig of the last handshake that succeeded, not the refused one."""
    io = UdpRigIO("127.0.0.1", auto_bridge.port, auto_bridge.rig)
    other = load_rig({"vertical": {"encoder_counts_per_rev": 40960}})
    with pytest.raises(BridgeError, match="does not match the rig file"):
        io.handshake(None, 2.0, rig=other)
    io.handshake(None, 2.0)
    assert io.faults() == () and io.sessions == 2
    io.close()
