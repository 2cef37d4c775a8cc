"""What the interlock checks cost: the control loop's work per period with the checks and
with them replaced by a stub, in one process, interleaved blocks, with and without faults.

The loop here is the control process's own (`ControlLoop`, no process of its own): each
period is `_period` (engine step: rig I/O, interlocks, sequencer, controllers; the ring
write; the events), the command poll, the watchdog and the outgoing flush, as in
`ControlLoop.run`. Two ways: "unpaced", period after period as fast as it goes (everything
in the caches: the smallest work, the largest share for the checks), and "paced" at the
rig's period of 2 ms, sleeping to each deadline as the real-time loop does (its work then
starts from cold caches, as the control process's does). "with faults": the simulated rig
has a fault active all along that trips nothing (a light disk jam the speed loop overcomes)
and one pending, so the fault injector works every period too.

Prints the work per period (median of the blocks' means) and what the checks add (median
of adjacent blocks' differences), and its share of the work (target < 5 %). The real-time
loop's period p99 is `bench_control_loop.py`'s.

    .venv/bin/python benchmarks/bench_interlocks.py [--periods 100000] [--blocks 200]
        [--paced-seconds 30]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from multiprocessing import Pipe

from tribo.controller.lifecycle import EngineState
from tribo.server.control.commands import StartRun
from tribo.server.control.loop import ControlLoop
from tribo.server.control.ring import SampleRing

RECIPE = {"name": "bench", "steps": [
    {"type": "touchdown", "force_n": 200.0},
    {"type": "disk_speed", "rpm": 300.0, "duration_s": 3000.0}]}
FAULTS = [{"type": "disk_jam", "at_s": 0.0, "torque_nm": 0.5},
          {"type": "drive_fault", "at_s": 900000.0}]
WARM_UP_PERIODS = 2000
PERIOD_NS = 2_000_000


def _no_trip(*args) -> None:
    return None


def measure(faults: list[dict], periods: int, blocks: int, paced: bool) -> tuple[float, float]:
    """The work per period with the checks (us, median of the blocks' means), and what the
    checks add to it (median of the differences of adjacent blocks with and without)."""
    cmd_r, cmd_w = Pipe(duplex=False)
    msg_r, msg_w = Pipe(duplex=False)
    with SampleRing() as ring:
        loop = ControlLoop(ring.name, {"faults": faults}, "fast", 0, cmd_r, msg_w,
                           os.getpid())
        loop._send = lambda msg: None  # the messages are not what is measured
        loop._handle(StartRun(1, RECIPE, {"faults": faults}, 0))
        engine = loop.engine
        perf = time.perf_counter_ns

        def block(n: int, paced: bool = paced) -> float:
            """The mean work of n periods, us (paced: each started at its deadline)."""
            work = 0
            deadline = perf()
            for _ in range(n):
                if paced:
                    deadline += PERIOD_NS
                    remaining = deadline - perf()
                    if remaining > 200_000:
                        time.sleep((remaining - 200_000) * 1e-9)
                    while perf() < deadline:
                        pass
                start = perf()
                loop._period()
                loop._poll_commands()
                loop._watchdog(start)
                loop.out.flush()  # no reader holds the ring: it is overwritten, never full
                work += perf() - start
            return work / n / 1e3

        block(WARM_UP_PERIODS, paced=False)  # past the touchdown and the disk's spin-up
        real = engine.monitor.check
        with_checks, differences = [], []
        n = max(1, periods // blocks)
        for _ in range(blocks):  # adjacent pairs: a load on the host shifts both alike
            engine.monitor.check = real
            engine.monitor.reset()  # its history is as old as the stub's block
            checked = block(n)
            engine.monitor.check = _no_trip
            stub = block(n)
            with_checks.append(checked)
            differences.append(checked - stub)
        engine.monitor.check = real
        assert engine.state is EngineState.RUNNING and engine.trip is None, engine.reason
        loop.ring.close()
    for conn in (cmd_r, cmd_w, msg_r, msg_w):
        conn.close()
    return statistics.median(with_checks), statistics.median(differences)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=int, default=100000)
    parser.add_argument("--blocks", type=int, default=200)
    parser.add_argument("--paced-seconds", type=float, default=30.0)
    args = parser.parse_args()
    paced_periods = round(args.paced_seconds / 2 / (PERIOD_NS * 1e-9))  # per case, both
    for paced, periods in ((False, args.periods), (True, paced_periods)):
        for label, faults in (("no faults", []), ("with faults", FAULTS)):
            checked, cost = measure(faults, periods, args.blocks, paced)
            mode = "paced 2 ms" if paced else "unpaced"
            print(f"{mode:10s} {label:11s}: work per period {checked:6.2f} us with the "
                  f"interlock checks, of which the checks {cost:5.2f} us = "
                  f"{cost / checked * 100.0:4.1f} % (target < 5 %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
