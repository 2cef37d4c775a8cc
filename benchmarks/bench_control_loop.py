"""Control loop timing: the control process paced in real time for N seconds, a run going
on (touchdown, then the disk at 330 rpm), a reader draining the sample ring at 20 Hz.

Prints the period p50/p99/max (ms), missed deadlines, whether SCHED_FIFO was active, and
the rows the reader lost (0 expected). The control process reports its statistics over
the last 5000 periods (10 s) about once a second; p99 is given for the whole run (the
worst and the median of those windows) and max over the whole run.

    .venv/bin/python benchmarks/bench_control_loop.py [--seconds 60] [--idle] [--pace realtime]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np

from tribo.server.control.commands import Abort, StartRun
from tribo.server.control.messages import Refused, RunStarted, Timing
from tribo.server.control.pace import parse_pace
from tribo.server.control.process import ControlProcess
from tribo.server.control.ring import SampleRing

READER_HZ = 20.0


def take(messages: list, timings: list[dict], others: list) -> None:
    """The control process's messages: Timing reports (as dicts) apart from the rest."""
    for msg in messages:
        if isinstance(msg, Timing):
            timings.append(dataclasses.asdict(msg))
        else:
            others.append(msg)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="measured wall time, s")
    parser.add_argument("--pace", default="realtime", help="realtime or a speed-up factor")
    parser.add_argument("--idle", action="store_true", help="no run: the idle rig only")
    args = parser.parse_args()
    factor = parse_pace(args.pace)
    if factor is None:
        parser.error("the benchmark measures a paced loop: realtime or a factor")

    ring = SampleRing()
    handle = ControlProcess(ring.name, {}, args.pace)
    t_spawn = time.monotonic()
    handle.start()
    try:
        if not handle.wait_ready(60):
            print("the control process did not come up")
            return 1
        print(f"control process pid {handle.pid} ready in {time.monotonic() - t_spawn:.2f} s")
        if not args.idle:
            recipe = {"name": "bench", "steps": [
                {"type": "touchdown", "force_n": 100},
                {"type": "disk_speed", "rpm": 330, "duration_s": args.seconds + 60.0}]}
            handle.send(StartRun(1, recipe, {}, 0))
        timings: list[dict] = []
        others: list[dict] = []
        seq = ring.count
        first_seq = seq
        read = lost = gaps = 0
        t0 = time.monotonic()
        tick = 1.0 / READER_HZ
        next_tick = t0 + tick
        while True:
            now = time.monotonic()
            if now < next_tick:
                time.sleep(next_tick - now)
            next_tick += tick
            rows, next_seq, dropped = ring.read_since(seq)
            if len(rows) and not np.array_equal(
                    rows[:, 0], np.arange(next_seq - len(rows), next_seq, dtype=float)):
                gaps += 1
            read += len(rows)
            lost += dropped
            seq = next_seq
            take(handle.poll_messages(), timings, others)
            if time.monotonic() - t0 >= args.seconds:
                break
        wall = time.monotonic() - t0
        if not args.idle:
            handle.send(Abort(1, "benchmark over"))
    finally:
        handle.stop()
        take(handle.poll_messages(), timings, others)
        ring.close()
        ring.unlink()

    errors = [m for m in others if isinstance(m, Refused)]
    started = [m for m in others if isinstance(m, RunStarted)]
    if not timings:
        print("no timing message arrived")
        return 1
    full = [t for t in timings if t["window"] >= 5000] or timings
    last = timings[-1]
    p99s = [t["p99_ms"] for t in full]
    expected_rows = wall * 500.0 * factor
    print(f"pace {args.pace}, {wall:.1f} s wall, "
          f"{'idle rig' if args.idle else 'run active' if started else 'run NOT started'}")
    print(f"periods            : {last['periods']} "
          f"(reader got {read} rows, {expected_rows:.0f} expected at 500 Hz)")
    print(f"period p50         : {statistics.median(t['p50_ms'] for t in full):.4f} ms")
    print(f"period p99         : worst 10 s window {max(p99s):.4f} ms, "
          f"median window {statistics.median(p99s):.4f} ms")
    print(f"period max         : {max(t['max_ms'] for t in timings):.4f} ms")
    print(f"work p99 / max     : {max(t['work_p99_ms'] for t in full):.4f} ms / "
          f"{max(t['work_max_ms'] for t in timings):.4f} ms")
    print(f"missed deadlines   : {last['missed']} (skipped periods {last['skipped']})")
    print(f"SCHED_FIFO         : {'active' if last['fifo'] else 'not active'} "
          f"(cpu {last['cpu']})")
    print(f"rows lost by reader: {lost} (seq gaps {gaps}); "
          f"messages dropped {last['dropped_messages']}")
    for e in errors:
        print(f"refused: {e.command}: {e.message}")
    return 0 if lost == 0 and gaps == 0 and not errors and seq - first_seq == read else 1


if __name__ == "__main__":
    raise SystemExit(main())
