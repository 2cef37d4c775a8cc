"""A run's end as the run driver reports it (server.control.run_driver): the link's
statistics where the backend has a link, the plant's truth where it declares one; the loop
never asks which backend it holds, so one it has never heard of runs as well."""

from __future__ import annotations

from tests.server.control.test_rig_session import RIG, StubBackend
from tribo.controller.lifecycle import RunStatus
from tribo.controller.model import RigModel
from tribo.server.control.commands import StartRun
from tribo.server.control.messages import RunEnded
from tribo.server.control.rig_session import RigSession

SHORT = {"name": "hold", "steps": [{"type": "hold", "duration_s": 0.1}]}  # 50 periods
MAX_PERIODS = 1000


def _run(loop) -> RunEnded:
    loop._handle(StartRun(1, SHORT, {}, 0))
    for _ in range(MAX_PERIODS):
        ended = [m for m in loop.sent if isinstance(m, RunEnded)]
        if ended:
            return ended[0]
        loop._period()
    raise AssertionError("the run never ended")


def test_a_simulated_run_ends_with_the_truth_and_no_link(loop):
    ended = _run(loop)
    assert ended.status is RunStatus.COMPLETED
    assert "io" not in ended.summary
    assert ended.truth["in_contact"] is False and ended.truth["disk_speed_rad_s"] == 0.0


def test_a_run_on_a_backend_with_a_link_ends_with_its_stats_and_no_truth(loop):
    stub = StubBackend()
    loop.session = RigSession(stub, RIG)
    loop._idle_engine(RigModel.build(RIG))
    ended = _run(loop)
    assert ended.status is RunStatus.COMPLETED
    assert ended.truth == {}
    assert stub.sessions[-1][1] == 0  # the run's session, with its seed
    # the writes of the run's periods (its hold and its safe stop), as the backend counted
    assert ended.summary["io"] == {"backend": "stub", "answering": True, "faults": [],
                                   "writes": stub.writes}
    assert stub.writes == ended.summary["samples"]
