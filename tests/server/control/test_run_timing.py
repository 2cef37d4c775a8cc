"""Each run keeps the loop's timing over it (`summary.loop_timing`): the deadlines missed,
the periods skipped and its periods' p50, p99 and worst, so a run on a starved machine
says so in its own record rather than only on the Rig tab while it runs."""

from __future__ import annotations

import os
import signal
import time

import pytest

from tests.server.control.test_process import LONG, PERIOD_S, control_session
from tribo.server.control.commands import Abort, StartRun
from tribo.server.control.loop import CATCH_UP_PERIODS
from tribo.server.control.messages import RunEnded, RunStarted
from tribo.server.control.timing import RUN_TIMING_BIN_MS, RunTiming

STALL_S = 0.4
"""How long the test holds the control process stopped (SIGSTOP): 200 periods at 2 ms,
well past CATCH_UP_PERIODS (the loop then re-anchors and counts them skipped) and well
under the heartbeat's 3 s."""


def test_the_figures_of_a_known_set_of_periods():
    timing = RunTiming(0.002, True, missed=7, skipped=100)
    for _ in range(990):
        timing.add(2.0)
    for _ in range(9):
        timing.add(50.0)
    timing.add(346.0)  # the tester's worst period: kept exactly
    got = timing.as_dict(missed=7 + 11, skipped=100 + 173)
    assert got["periods_timed"] == 1000 and got["paced"] is True and got["period_ms"] == 2.0
    assert (got["missed_deadlines"], got["skipped_periods"]) == (11, 173)  # this run's only
    # to the histogram's bin, never under the period: its upper edge
    assert 2.0 < got["p50_period_ms"] <= 2.0 + RUN_TIMING_BIN_MS
    assert 2.0 < got["p99_period_ms"] <= 2.0 + RUN_TIMING_BIN_MS  # the 990th of 1000
    timing.add(50.0)  # the 991st of 1001: now the p99
    assert 50.0 < timing.as_dict(0, 0)["p99_period_ms"] <= 50.0 + RUN_TIMING_BIN_MS
    assert got["worst_period_ms"] == 346.0


def test_an_empty_run_has_no_period_figures():
    got = RunTiming(0.002, False, 0, 0).as_dict(0, 0)
    assert got["periods_timed"] == 0 and got["paced"] is False
    assert got["p99_period_ms"] is None and got["worst_period_ms"] is None


def test_a_stalled_run_keeps_its_missed_deadlines_skipped_periods_and_worst_period():
    with control_session("realtime") as s:
        s.handle.send(StartRun(1, LONG, {}, 0))
        s.wait_type(RunStarted)
        s.wait_step(1, 1)  # touched down, the disk turning
        os.kill(s.handle.pid, signal.SIGSTOP)  # a machine that starves the loop
        try:
            time.sleep(STALL_S)
        finally:
            os.kill(s.handle.pid, signal.SIGCONT)
        s.handle.send(Abort(1))
        ended = s.wait_type(RunEnded, run_id=1)
    timing = ended.summary["loop_timing"]
    assert timing["paced"] is True and timing["period_ms"] == pytest.approx(PERIOD_S * 1e3)
    # every period of the run was timed: one period length per row
    assert timing["periods_timed"] == ended.summary["samples"]
    assert timing["worst_period_ms"] >= STALL_S * 1e3
    assert timing["missed_deadlines"] >= 1
    # the stall's periods are skipped (re-anchored), not stepped in a burst afterwards
    assert timing["skipped_periods"] >= STALL_S / PERIOD_S - 2 * CATCH_UP_PERIODS
    assert PERIOD_S * 1e3 - 0.1 <= timing["p50_period_ms"] <= timing["p99_period_ms"] <= (
        timing["worst_period_ms"])
